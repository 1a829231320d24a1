find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)

hs_add_library(hs_model
  SOURCES
    hand_template.cpp
    # skeleton and posture correction
    skeleton.cpp
    laplacian.cpp
    bbw.cpp
    skinning.cpp
    posture_correction.cpp
    hand_measurements.cpp
    # statistical shape models
    ssm.cpp
    kpca.cpp
    ica.cpp
    mean_shape.cpp
    model_file.cpp
    ssm_fit.cpp
    ssm_evaluation.cpp
    plot.cpp
  PUBLIC_DEPS hs_core
  PRIVATE_DEPS opencv_core opencv_imgproc opencv_imgcodecs)
target_include_directories(hs_model SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
