hs_add_test(station_test
  SOURCES
    scan_session_test.cpp
    scan_kill_test.cpp
    model_rebuild_test.cpp
    sim_preview_test.cpp
  DEPS hs_station
  TIMEOUT 900
  COST 135)  # the two chain tests take 130 to 140 s; the others are short
target_compile_definitions(station_test PRIVATE HS_HANDSTATION_EXE="$<TARGET_FILE:handstation>"
                                                HS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(station_test handstation)
