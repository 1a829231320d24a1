# Registration (issue 4): the template onto a scan. Non-rigid ICP family
# (initial alignment, articulated pose, optimal-step NICP) and the spherical
# (Lee & Kazhdan) family. CHOLMOD for the repeated sparse solves (no CMake
# package ships with SuiteSparse here), Spectra for the Laplace-Beltrami
# eigenpairs of the heat kernel signatures.
find_path(CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse REQUIRED)
find_library(CHOLMOD_LIBRARY cholmod REQUIRED)
find_library(SUITESPARSE_CONFIG_LIBRARY suitesparseconfig REQUIRED)
find_path(SPECTRA_INCLUDE_DIR Spectra/SymGEigsShiftSolver.h REQUIRED)
find_package(OpenMP REQUIRED)

hs_add_library(hs_register
  SOURCES
    initial_alignment.cpp
    articulated_pose.cpp
    forearm_knee.cpp
    shape_prior.cpp
    nonrigid_icp.cpp
    registration.cpp
    registration_check.cpp
    scan_digits.cpp
    spherical_parameterization.cpp
    spherical_correspondence.cpp
    spherical_flow.cpp
    triangle_tree.cpp
  PUBLIC_DEPS hs_model hs_core
  PRIVATE_DEPS ${CHOLMOD_LIBRARY} ${SUITESPARSE_CONFIG_LIBRARY} OpenMP::OpenMP_CXX)
target_include_directories(hs_register SYSTEM PRIVATE ${CHOLMOD_INCLUDE_DIR} ${SPECTRA_INCLUDE_DIR})
