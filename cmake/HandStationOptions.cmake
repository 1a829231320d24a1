# Shared compile settings for every HandStation target.
add_library(hs_warnings INTERFACE)
target_compile_options(hs_warnings INTERFACE -Wall -Wextra -Wno-unused-parameter)

if(HS_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# hs_add_library(name SOURCES ... DEPS ...): a static library for one folder.
function(hs_add_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(${name} STATIC ${ARG_SOURCES})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE hs_warnings ${ARG_PRIVATE_DEPS})
endfunction()

# hs_add_test(name SOURCES ... DEPS ... [SHARED_FIXTURE_SUITES suite...]): one GoogleTest
# binary registered with CTest, one CTest test per test case. A suite listed in
# SHARED_FIXTURE_SUITES runs as a single CTest test instead, so that its expensive
# SetUpTestSuite runs once rather than once per test case.
# COST (seconds, optional): a scheduling weight for every test of the binary, so that CTest
# starts binaries of long tests first on a clean build (no timing history yet).
# TEMPLATE: the tests read the template hand that the CTest fixture test_data.template builds
# once per CTest run (tests/CMakeLists.txt), instead of building it in each test process.
function(hs_add_test name)
  cmake_parse_arguments(ARG "TEMPLATE" "TIMEOUT;COST" "SOURCES;DEPS;SHARED_FIXTURE_SUITES" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gtest_main hs_warnings)
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 600)
  endif()
  set(filter "*")
  if(ARG_SHARED_FIXTURE_SUITES)
    list(TRANSFORM ARG_SHARED_FIXTURE_SUITES APPEND ".*" OUTPUT_VARIABLE suites)
    list(JOIN suites ":" suites)
    set(filter "-${suites}")
    foreach(suite IN LISTS ARG_SHARED_FIXTURE_SUITES)
      add_test(NAME ${suite}.all COMMAND ${name} --gtest_filter=${suite}.*)
      set_tests_properties(${suite}.all PROPERTIES TIMEOUT ${ARG_TIMEOUT})
      if(ARG_TEMPLATE)
        set_tests_properties(${suite}.all PROPERTIES FIXTURES_REQUIRED hs_template ENVIRONMENT HS_TEST_TEMPLATE=${HS_TEST_TEMPLATE_DIR})
      endif()
    endforeach()
  endif()
  if(NOT ARG_COST)
    set(ARG_COST 0)
  endif()
  set(template_properties)
  if(ARG_TEMPLATE)
    set(template_properties FIXTURES_REQUIRED hs_template ENVIRONMENT HS_TEST_TEMPLATE=${HS_TEST_TEMPLATE_DIR})
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 TEST_FILTER ${filter}
                       PROPERTIES TIMEOUT ${ARG_TIMEOUT} COST ${ARG_COST} ${template_properties})
endfunction()
