# The template hand, built once per CTest run by the real command (6 s) into the station's
# built-in data folder, and read by every test process that declares TEMPLATE (CTest runs each
# test case in its own process, so a per-process build cost 6 s a test case).
set(HS_TEST_TEMPLATE_DIR ${CMAKE_BINARY_DIR}/data/template)
add_test(NAME test_data.template COMMAND handstation sim template --out ${HS_TEST_TEMPLATE_DIR})
set_tests_properties(test_data.template PROPERTIES FIXTURES_SETUP hs_template COST 10000)

add_subdirectory(core)
add_subdirectory(capture)
add_subdirectory(model)
add_subdirectory(reconstruct)
add_subdirectory(register)
add_subdirectory(sim)
add_subdirectory(station)
add_subdirectory(catalogue)
add_subdirectory(web)
