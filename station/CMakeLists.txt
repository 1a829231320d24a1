find_package(CLI11 REQUIRED)

hs_add_library(hs_station
  SOURCES
    commands_sim.cpp
    commands_sim_capture.cpp
    sim_capture.cpp
    sim_preview.cpp
    model_bundle.cpp
    model_rebuild.cpp
    stage_outputs.cpp
    template_hand.cpp
    sim_evaluation.cpp
    scan_session.cpp
    session_report.cpp
    data_paths.cpp
    commands_model_posture.cpp
    commands_model_ssm.cpp
    commands_model_chain.cpp
    commands_model_register.cpp
    commands_capture.cpp
    commands_mesh.cpp
    commands_reconstruct.cpp
    commands_calibration.cpp
    commands_serve.cpp
    commands_scan.cpp
  PUBLIC_DEPS hs_reconstruct hs_register hs_web hs_catalogue hs_sim hs_sim_board hs_capture_calibration hs_model
              hs_capture_backends hs_core CLI11::CLI11)

add_executable(handstation main.cpp)
target_link_libraries(handstation PRIVATE hs_station hs_warnings)
set_target_properties(handstation PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
