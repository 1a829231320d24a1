# The station's web server and UI (issue 7).
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)

hs_add_library(hs_web
  SOURCES job_queue.cpp server.cpp
  PUBLIC_DEPS hs_catalogue hs_core Threads::Threads
  PRIVATE_DEPS PkgConfig::HTTPLIB)
# Where `handstation serve` finds the UI unless --ui says otherwise.
target_compile_definitions(hs_web PUBLIC HS_WEB_STATIC_DIR="${CMAKE_CURRENT_SOURCE_DIR}/static")
