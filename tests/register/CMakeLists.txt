hs_add_test(register_test TEMPLATE
  SOURCES
    registration_test.cpp
    registration_dev_test.cpp
    forearm_knee_test.cpp
    triangle_tree_test.cpp
  DEPS hs_register hs_sim hs_model hs_core
  TIMEOUT 900
  COST 40)  # 15 to 80 s a test

hs_add_test(register_spherical_test TEMPLATE
  SOURCES
    spherical_parameterization_test.cpp
    spherical_correspondence_test.cpp
  DEPS hs_register hs_sim hs_core
  TIMEOUT 900
  SHARED_FIXTURE_SUITES SphericalCorrespondence)  # its three tests share the template's sphere (7 s)

# Figures for docs/REGISTRATION_SPHERICAL.md.
add_executable(spherical_tool spherical_tool.cpp)
target_link_libraries(spherical_tool PRIVATE hs_register hs_sim hs_core hs_warnings)

# The external hands (../shared/external-hands/, beside the repository), the digits found on
# scans and the registration's self-check.
add_library(hs_external_hands STATIC external_hands.cpp)
target_link_libraries(hs_external_hands PUBLIC hs_core hs_model PRIVATE hs_warnings)
target_compile_definitions(hs_external_hands PRIVATE HS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
hs_add_test(register_check_test TEMPLATE
  SOURCES scan_digits_test.cpp registration_check_test.cpp external_registration_test.cpp
  DEPS hs_register hs_sim hs_external_hands hs_core
  TIMEOUT 900
  COST 60)
