# Reconstruction (issue 6): capture set + calibration -> COLMAP sparse points
# -> CPU dense stereo -> fused points -> PCL cleaning and meshing.
find_package(SQLite3 REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc calib3d)
find_package(PCL 1.13 REQUIRED COMPONENTS common kdtree search filters surface)
find_package(CGAL REQUIRED)

hs_add_library(hs_reconstruct
  SOURCES
    colmap_database.cpp
    colmap_model.cpp
    colmap_runner.cpp
    dense_stereo.cpp
    mesh_repair.cpp
    reconstruction.cpp
    rest_removal.cpp
    rig_drift.cpp
    scan_accuracy.cpp
    sparse_reconstruction.cpp
    surface_meshing.cpp
    wrist_cut.cpp
  PUBLIC_DEPS hs_capture hs_core opencv_core
  PRIVATE_DEPS SQLite::SQLite3 opencv_imgproc opencv_imgcodecs opencv_calib3d CGAL::CGAL ${PCL_LIBRARIES})
# PCL exports include dirs and definitions rather than targets.
target_include_directories(hs_reconstruct SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(hs_reconstruct PRIVATE ${PCL_DEFINITIONS})
