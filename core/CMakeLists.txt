find_package(CGAL REQUIRED)
find_package(OpenMP REQUIRED)

# CGAL stays in four translation units: mesh_io.cpp (readers), mesh_remesh.cpp, mesh_decimate.cpp (edge collapse)
# and surface_distance.cpp (AABB tree).
hs_add_library(hs_core
  SOURCES
    camera_model.cpp
    child_process.cpp
    durable.cpp
    error.cpp
    file_lock.cpp
    file_util.cpp
    mesh.cpp
    mesh_io.cpp
    mesh_decimate.cpp
    mesh_measures.cpp
    mesh_remesh.cpp
    surface_distance.cpp
    transform.cpp
  PUBLIC_DEPS Eigen3::Eigen nlohmann_json::nlohmann_json OpenMP::OpenMP_CXX
  PRIVATE_DEPS CGAL::CGAL)
if(HS_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "HS_FUZZ needs clang: configure with -DCMAKE_CXX_COMPILER=clang++")
  endif()
  # Coverage instrumentation for the libFuzzer targets (tests/core/fuzz).
  target_compile_options(hs_core PRIVATE -fsanitize=fuzzer-no-link)
endif()
