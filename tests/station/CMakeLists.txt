hs_add_test(station_test TEMPLATE
  SOURCES
    scan_session_test.cpp
    model_rebuild_test.cpp
    sim_preview_test.cpp
    left_hand_commands_test.cpp
  DEPS hs_station
  TIMEOUT 900
  COST 135)  # the chain test takes 130 to 250 s; the others are short
target_compile_definitions(station_test PRIVATE HS_HANDSTATION_EXE="$<TARGET_FILE:handstation>"
                                                HS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(station_test handstation)

# `handstation serve` SIGKILLed at seven points of the real model rebuild and at three of the
# capture stage, and once during an imported scan's registration, restarted and resumed over HTTP
# (tests/station/serve_kill_test.cpp). Measured: 7 to 29 s (rebuild), 6 to 10 s (capture) and 21 s
# (import) at load 2 to 5, 86 s and 50 s (rebuild, capture) at load 6 to 8;
# TIMEOUT for a heavily loaded machine.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
find_package(OpenSSL REQUIRED)
hs_add_test(station_serve_kill_test
  SOURCES serve_kill_test.cpp
  DEPS hs_station PkgConfig::HTTPLIB OpenSSL::SSL OpenSSL::Crypto
  TIMEOUT 300
  COST 20)
target_compile_definitions(station_serve_kill_test PRIVATE HS_HANDSTATION_EXE="$<TARGET_FILE:handstation>"
                                                          HS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(station_serve_kill_test handstation)

# One `handstation serve` per data folder, with the real processes (tests/station/serve_lock_test.sh): a few seconds.
add_test(NAME station_serve_lock_test
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/serve_lock_test.sh $<TARGET_FILE:handstation> ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(station_serve_lock_test PROPERTIES TIMEOUT 120)
