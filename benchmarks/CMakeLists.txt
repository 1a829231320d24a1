find_package(benchmark REQUIRED)
# Benchmarks are added by each module: hs_add_benchmark(name SOURCES ... DEPS ...).
function(hs_add_benchmark name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} benchmark::benchmark hs_warnings)
endfunction()

hs_add_benchmark(sim_bench SOURCES sim_bench.cpp DEPS hs_sim)
hs_add_benchmark(model_posture_bench
  SOURCES model_posture_bench.cpp ${PROJECT_SOURCE_DIR}/tests/model/synthetic_hand.cpp
  DEPS hs_model hs_sim)
hs_add_benchmark(model_ssm_bench SOURCES model_ssm_bench.cpp DEPS hs_model)
hs_add_benchmark(core_bench SOURCES core_bench.cpp DEPS hs_core)
hs_add_benchmark(capture_bench SOURCES capture_bench.cpp DEPS hs_capture)
target_compile_definitions(capture_bench PRIVATE HS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
hs_add_benchmark(rig_render_bench SOURCES rig_render_bench.cpp DEPS hs_sim hs_capture)
target_compile_definitions(rig_render_bench PRIVATE HS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
hs_add_benchmark(calibration_bench SOURCES calibration_bench.cpp DEPS hs_capture_calibration hs_sim_board)
target_compile_definitions(calibration_bench PRIVATE HS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
hs_add_benchmark(register_bench SOURCES register_bench.cpp DEPS hs_register hs_sim)
find_package(CLI11 REQUIRED)
hs_add_benchmark(register_external_bench
  SOURCES register_external_bench.cpp
  DEPS hs_register hs_sim hs_external_hands hs_model hs_core CLI11::CLI11)
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
hs_add_benchmark(web_bench SOURCES web_bench.cpp DEPS hs_web hs_capture hs_station PkgConfig::HTTPLIB)
target_compile_definitions(web_bench PRIVATE HS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
hs_add_benchmark(durable_bench SOURCES durable_bench.cpp DEPS hs_catalogue)
