# reconstruct_test: COLMAP I/O and steps, dense stereo, meshing (issue 6).
hs_add_library(hs_reconstruct_test_scene
  SOURCES synthetic_scene.cpp
  PUBLIC_DEPS hs_capture hs_core opencv_core)
hs_add_test(reconstruct_test
  SOURCES colmap_test.cpp dense_stereo_test.cpp surface_meshing_test.cpp reconstruction_calibration_test.cpp rig_drift_test.cpp
    rest_removal_test.cpp
  DEPS hs_reconstruct hs_reconstruct_test_scene hs_capture_calibration hs_sim opencv_imgcodecs
  TIMEOUT 900)
target_compile_definitions(reconstruct_test PRIVATE HS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# COLMAP dies with the station (a stand-in binary, fake_colmap.sh): about a second.
hs_add_test(colmap_kill_test
  SOURCES colmap_kill_test.cpp
  DEPS hs_reconstruct
  TIMEOUT 120)
target_compile_definitions(colmap_kill_test PRIVATE HS_FAKE_COLMAP="${CMAKE_CURRENT_SOURCE_DIR}/fake_colmap.sh")

# End to end on the simulated 50-camera rig (renderer -> capture set -> scan).
hs_add_test(reconstruct_sim_test TEMPLATE
  SOURCES reconstruction_test.cpp
  DEPS hs_reconstruct hs_sim
  TIMEOUT 1200
  COST 90)  # three end-to-end reconstructions on the simulated rig, 28 to 92 s each
target_compile_definitions(reconstruct_sim_test PRIVATE HS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
