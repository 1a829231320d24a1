# The station's web server and UI (issue 7).
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
find_package(OpenSSL REQUIRED)  # the HTTPS server's context (Debian's httplib is built with OpenSSL)

hs_add_library(hs_web
  SOURCES job_queue.cpp leftovers.cpp login_throttle.cpp mesh_files.cpp server.cpp  # mesh_files.cpp before server.cpp: see mesh_files.h
  PUBLIC_DEPS hs_catalogue hs_core Threads::Threads
  PRIVATE_DEPS PkgConfig::HTTPLIB OpenSSL::SSL OpenSSL::Crypto)
# Where `handstation serve` finds the UI unless --ui says otherwise.
target_compile_definitions(hs_web PUBLIC HS_WEB_STATIC_DIR="${CMAKE_CURRENT_SOURCE_DIR}/static")

# Browser libraries of the UI (three.js for the 3D viewer): pinned in
# web/package-lock.json and installed with `npm ci` into the build folder, never
# committed. The server serves them under /vendor/; without them the viewer says so.
set(HS_WEB_VENDOR_DIR "${CMAKE_BINARY_DIR}/web_vendor/node_modules")
target_compile_definitions(hs_web PUBLIC HS_WEB_VENDOR_DIR="${HS_WEB_VENDOR_DIR}")
option(HS_WEB_VENDOR "Install the UI's npm packages (three.js) with npm ci at build time" ON)
find_program(HS_NPM npm)
if(HS_WEB_VENDOR AND HS_NPM)
  add_custom_command(
    OUTPUT ${HS_WEB_VENDOR_DIR}/three/package.json
    COMMAND ${CMAKE_COMMAND} -E make_directory ${CMAKE_BINARY_DIR}/web_vendor
    COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/package.json ${CMAKE_CURRENT_SOURCE_DIR}/package-lock.json
            ${CMAKE_BINARY_DIR}/web_vendor/
    COMMAND ${HS_NPM} ci --no-audit --no-fund --loglevel=error
    COMMAND ${CMAKE_COMMAND} -E touch ${HS_WEB_VENDOR_DIR}/three/package.json
    WORKING_DIRECTORY ${CMAKE_BINARY_DIR}/web_vendor
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/package.json ${CMAKE_CURRENT_SOURCE_DIR}/package-lock.json
    COMMENT "npm ci: three.js for the station UI"
    VERBATIM)
  add_custom_target(web_vendor ALL DEPENDS ${HS_WEB_VENDOR_DIR}/three/package.json)
else()
  message(STATUS "web_vendor: npm not found or HS_WEB_VENDOR=OFF: the 3D viewer will say three.js is missing")
endif()
