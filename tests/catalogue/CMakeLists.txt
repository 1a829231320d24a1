hs_add_test(catalogue_test
  SOURCES catalogue_test.cpp crash_test.cpp
  DEPS hs_catalogue
  TIMEOUT 120)
