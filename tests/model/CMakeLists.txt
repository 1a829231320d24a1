# model_test: one GoogleTest binary for model/. Sources grouped by area (one per line, easy to merge).
find_package(OpenCV REQUIRED COMPONENTS core imgcodecs)
set(HS_MODEL_TEST_SOURCES
  # skeleton and posture correction
  synthetic_hand.cpp
  skeleton_test.cpp
  bbw_test.cpp
  posture_correction_test.cpp
  posture_sim_test.cpp
  hand_measurements_test.cpp
  # statistical shape models
  ssm_test.cpp
  mean_shape_test.cpp
  ssm_fit_test.cpp
  model_file_test.cpp
  ssm_evaluation_test.cpp
)
hs_add_test(model_test TEMPLATE SOURCES ${HS_MODEL_TEST_SOURCES} DEPS hs_model hs_sim opencv_core opencv_imgcodecs)
target_include_directories(model_test SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

# Independent cross-check of PCA / KPCA / FastICA compactness against scikit-learn.
find_program(HS_SYSTEM_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT HS_SYSTEM_PYTHON3)
  find_program(HS_SYSTEM_PYTHON3 python3)
endif()
if(HS_SYSTEM_PYTHON3)
  add_executable(ssm_export_tool ssm_export_tool.cpp)
  target_link_libraries(ssm_export_tool PRIVATE hs_model hs_warnings)
  add_test(NAME model_sklearn_crosscheck
           COMMAND ${HS_SYSTEM_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/sklearn_crosscheck.py
                   --tool $<TARGET_FILE:ssm_export_tool> --work ${CMAKE_CURRENT_BINARY_DIR}/sklearn_crosscheck)
  set_tests_properties(model_sklearn_crosscheck PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
endif()
