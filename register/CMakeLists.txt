# Spherical correspondence (issue 4): CHOLMOD for the flow's repeated solves, Spectra for the
# Laplace-Beltrami eigenpairs of the heat kernel signatures.
find_path(HS_CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse REQUIRED)
find_library(HS_CHOLMOD_LIBRARY cholmod REQUIRED)
find_path(HS_SPECTRA_INCLUDE_DIR Spectra/SymGEigsShiftSolver.h REQUIRED)
hs_add_library(hs_register_spherical
  SOURCES
    spherical_parameterization.cpp
    spherical_correspondence.cpp
  PUBLIC_DEPS hs_model hs_core
  PRIVATE_DEPS ${HS_CHOLMOD_LIBRARY})
target_include_directories(hs_register_spherical SYSTEM PRIVATE ${HS_CHOLMOD_INCLUDE_DIR} ${HS_SPECTRA_INCLUDE_DIR})
