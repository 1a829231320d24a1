# CHOLMOD (SuiteSparse) for the NICP normal equations; no CMake package ships with it here.
find_path(CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse REQUIRED)
find_library(CHOLMOD_LIBRARY cholmod REQUIRED)
find_library(SUITESPARSE_CONFIG_LIBRARY suitesparseconfig REQUIRED)
find_package(OpenMP REQUIRED)

hs_add_library(hs_register
  SOURCES
    initial_alignment.cpp
    articulated_pose.cpp
    nonrigid_icp.cpp
    registration.cpp
  PUBLIC_DEPS hs_model hs_core
  PRIVATE_DEPS ${CHOLMOD_LIBRARY} ${SUITESPARSE_CONFIG_LIBRARY} OpenMP::OpenMP_CXX)
target_include_directories(hs_register SYSTEM PRIVATE ${CHOLMOD_INCLUDE_DIR})
