# svodag-serve's library: names checked (paths), the DAGs under the root
# (catalog), build jobs in SQLite run as child builds (jobs), HTTP (server,
# libmicrohttpd only in server.cpp). Previews are rendered by svodag-render in
# a child process: the server never loads OpenImageIO.
find_package(PkgConfig REQUIRED)
pkg_check_modules(MICROHTTPD REQUIRED IMPORTED_TARGET libmicrohttpd)
find_package(SQLite3 REQUIRED)

add_library(svodag_service
  failure.cpp
  http.cpp
  paths.cpp
  child_output.cpp
  catalog.cpp
  jobs.cpp
  server.cpp
)
add_library(svodag::service ALIAS svodag_service)
target_link_libraries(svodag_service
  PUBLIC svodag::formats
  PRIVATE PkgConfig::MICROHTTPD SQLite::SQLite3 nlohmann_json::nlohmann_json Threads::Threads)
