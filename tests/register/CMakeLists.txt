hs_add_test(register_test
  SOURCES
    registration_test.cpp
    registration_dev_test.cpp
  DEPS hs_register hs_sim hs_model hs_core
  TIMEOUT 900)
