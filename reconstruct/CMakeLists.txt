# Reconstruction (issue 6): capture set + calibration -> COLMAP sparse points
# -> CPU dense stereo -> fused points -> PCL cleaning and meshing.
find_package(SQLite3 REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc calib3d)

hs_add_library(hs_reconstruct
  SOURCES
    colmap_database.cpp
    colmap_model.cpp
    colmap_runner.cpp
    dense_stereo.cpp
    sparse_reconstruction.cpp
  PUBLIC_DEPS hs_core opencv_core
  PRIVATE_DEPS SQLite::SQLite3 opencv_imgproc opencv_calib3d)
