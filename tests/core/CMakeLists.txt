hs_add_test(core_test
  SOURCES
    transform_test.cpp
    file_util_test.cpp
    durable_test.cpp
    mesh_io_test.cpp
    mesh_decimate_test.cpp
    mesh_measures_test.cpp
    surface_distance_test.cpp
  DEPS hs_core)

# Child processes that die with the station and the folder locks: real processes, seconds at most.
hs_add_test(core_process_test
  SOURCES process_test.cpp
  DEPS hs_core
  TIMEOUT 120)

if(HS_FUZZ)
  # cmake -S . -B build-fuzz -G Ninja -DHS_FUZZ=ON -DHS_SANITIZE=ON -DCMAKE_CXX_COMPILER=clang++
  # tests/core/fuzz/make_seeds.py /tmp/corpus && build-fuzz/tests/core/mesh_reader_fuzz -max_total_time=300 -max_len=4096 /tmp/corpus
  add_executable(mesh_reader_fuzz fuzz/mesh_reader_fuzz.cpp)
  target_compile_options(mesh_reader_fuzz PRIVATE -fsanitize=fuzzer)
  target_link_options(mesh_reader_fuzz PRIVATE -fsanitize=fuzzer)
  target_link_libraries(mesh_reader_fuzz PRIVATE hs_core hs_warnings)
endif()
