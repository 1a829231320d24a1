hs_add_test(sim_test TEMPLATE
  SOURCES
    population_test.cpp
    template_test.cpp
    subject_test.cpp
    posture_test.cpp
  DEPS hs_sim hs_core
  TIMEOUT 900)

# The rig renderer in its own binary: sim_test already takes minutes.
hs_add_test(rig_render_test
  SOURCES rig_renderer_test.cpp
  DEPS hs_sim hs_capture hs_core
  TIMEOUT 300)
