# capture_test: the camera interface, sim backend, rig, capture sets, quality gate.
hs_add_test(capture_test
  SOURCES camera_test.cpp camera_model_test.cpp rig_test.cpp capture_set_test.cpp quality_gate_test.cpp rig_preview_test.cpp
          trigger_line_test.cpp
  DEPS hs_capture hs_capture_backends opencv_calib3d)
target_compile_definitions(capture_test PRIVATE HS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# One test binary per SDK backend target, built only when the backend is.
if(TARGET hs_capture_v4l2)
  hs_add_test(capture_v4l2_test SOURCES v4l2_test.cpp DEPS hs_capture_v4l2)
endif()
if(TARGET hs_capture_aravis)
  # Not hs_add_test: the fake GigE Vision camera binds the GVCP port on
  # 127.0.0.1, so these tests must not run concurrently (RESOURCE_LOCK).
  add_executable(capture_aravis_test aravis_test.cpp)
  target_link_libraries(capture_aravis_test PRIVATE hs_capture_aravis PkgConfig::ARAVIS
                        GTest::gtest GTest::gtest_main hs_warnings)
  gtest_discover_tests(capture_aravis_test DISCOVERY_TIMEOUT 60
                       PROPERTIES TIMEOUT 120 RESOURCE_LOCK aravis_fake_gv_camera)
endif()
if(TARGET hs_capture_libcamera)
  hs_add_test(capture_libcamera_test SOURCES libcamera_test.cpp DEPS hs_capture_libcamera)
endif()

# capture_calibration_test: boards, detection, rig calibration on the simulated
# rig (sim board renderer), calibration files, drift check, OpenCV sample images.
hs_add_test(capture_calibration_test
  SOURCES calibration_test.cpp
  DEPS hs_capture_calibration hs_sim_board opencv_imgcodecs opencv_aruco opencv_calib3d
  SHARED_FIXTURE_SUITES SimRigCalibration)
target_compile_definitions(capture_calibration_test PRIVATE HS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
