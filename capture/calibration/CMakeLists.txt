find_package(OpenCV REQUIRED COMPONENTS core imgproc calib3d aruco)
find_package(Ceres REQUIRED)

hs_add_library(hs_capture_calibration
  SOURCES
    board.cpp
    detection.cpp
    rig_calibration.cpp
    calibration_file.cpp
    drift_check.cpp
  PUBLIC_DEPS hs_capture opencv_core
  PRIVATE_DEPS opencv_imgproc opencv_calib3d opencv_aruco Ceres::ceres)
