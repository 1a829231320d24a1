hs_add_test(register_spherical_test
  SOURCES
    spherical_parameterization_test.cpp
    spherical_correspondence_test.cpp
  DEPS hs_register_spherical hs_sim hs_core
  TIMEOUT 900)

# Figures for docs/REGISTRATION_SPHERICAL.md.
add_executable(spherical_tool spherical_tool.cpp)
target_link_libraries(spherical_tool PRIVATE hs_register_spherical hs_sim hs_core hs_warnings)
