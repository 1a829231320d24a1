hs_add_test(station_test TEMPLATE
  SOURCES
    scan_session_test.cpp
    model_rebuild_test.cpp
    sim_preview_test.cpp
  DEPS hs_station
  TIMEOUT 900
  COST 135)  # the chain test takes 130 to 250 s; the others are short
target_compile_definitions(station_test PRIVATE HS_HANDSTATION_EXE="$<TARGET_FILE:handstation>"
                                                HS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(station_test handstation)
