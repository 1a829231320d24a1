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
