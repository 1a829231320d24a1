# Reconstruction (issue 6): capture set + calibration -> COLMAP sparse points
# -> CPU dense stereo -> fused points -> PCL cleaning and meshing.
find_package(SQLite3 REQUIRED)

hs_add_library(hs_reconstruct
  SOURCES
    colmap_database.cpp
    colmap_model.cpp
    colmap_runner.cpp
    sparse_reconstruction.cpp
  PUBLIC_DEPS hs_core
  PRIVATE_DEPS SQLite::SQLite3)
