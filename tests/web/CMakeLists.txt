find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
find_package(OpenSSL REQUIRED)
hs_add_test(web_test
  # leftovers_test.cpp after server_test.cpp: in a unity build Eigen must come before httplib.h (server_test.cpp).
  SOURCES job_queue_test.cpp server_test.cpp leftovers_test.cpp
  DEPS hs_web PkgConfig::HTTPLIB OpenSSL::SSL OpenSSL::Crypto
  TIMEOUT 120)

# The browser tests: real headless Chromium (Debian's) driven by playwright-core from
# npm against `handstation serve`. Exit code 77 (skip) without node/chromium.
set(browser_dir ${CMAKE_CURRENT_SOURCE_DIR}/browser)
add_test(NAME web_browser_test
  COMMAND ${browser_dir}/run.sh ui_test.js $<TARGET_FILE:handstation> ${CMAKE_CURRENT_BINARY_DIR}/browser)
# COST: CTest starts the longest tests first (a clean build has no timing history), so that
# no long test is left running alone on one core at the end (seconds measured on a clean clone).
set_tests_properties(web_browser_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 240 COST 130 FIXTURES_REQUIRED hs_template)
# The registration gate from the browser: an imported hand stopped by the self-check, viewed and accepted.
add_test(NAME web_browser_registration_test
  COMMAND ${browser_dir}/run.sh registration_test.js $<TARGET_FILE:handstation> ${CMAKE_CURRENT_BINARY_DIR}/browser)
set_tests_properties(web_browser_registration_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300 COST 60)
# No Chromium outlives a SIGKILLed browser test (a few seconds).
add_test(NAME web_browser_kill_test
  COMMAND ${browser_dir}/run.sh kill_test.js $<TARGET_FILE:handstation> ${CMAKE_CURRENT_BINARY_DIR}/browser)
set_tests_properties(web_browser_kill_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120)
# The whole scan chain from the browser, on the simulated 50-camera rig.
add_test(NAME web_browser_chain_test
  COMMAND ${browser_dir}/run.sh chain_test.js $<TARGET_FILE:handstation> ${CMAKE_CURRENT_BINARY_DIR}/browser
          ${PROJECT_SOURCE_DIR}/config/rigs/sim-50.yaml)
# TIMEOUT above the test's own limits (600 s to the retake verdict, 900 s to the report), so
# that a slow chain fails with the test's message; COST: 301 s on a clean clone.
set_tests_properties(web_browser_chain_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 1700 COST 300
                     FIXTURES_REQUIRED hs_template)  # the station builds its model from the built-in template
