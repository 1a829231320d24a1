# The station catalogue (issue 7): SQLite (WAL) + libsodium for accounts.
find_package(SQLite3 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(SODIUM REQUIRED IMPORTED_TARGET libsodium)

hs_add_library(hs_catalogue
  SOURCES catalogue.cpp
  PUBLIC_DEPS hs_core SQLite::SQLite3 PkgConfig::SODIUM nlohmann_json::nlohmann_json)
