# svodag-serve's library: names checked (paths), the DAGs under the root
# (catalog), build jobs in SQLite run as child builds (jobs), HTTP (server,
# libmicrohttpd only in server.cpp). Previews are rendered by svodag-render in
# a child process: the server never loads OpenImageIO.
find_package(PkgConfig REQUIRED)
pkg_check_modules(MICROHTTPD REQUIRED IMPORTED_TARGET libmicrohttpd)
find_package(SQLite3 REQUIRED)
find_package(LibArchive REQUIRED)  # uploaded archives of a mesh and its side files (archive.cpp)

add_library(svodag_service
  archive.cpp
  failure.cpp
  http.cpp
  paths.cpp
  child_output.cpp
  catalog.cpp
  jobs.cpp
  server.cpp
  viewer.cpp
)
add_library(svodag::service ALIAS svodag_service)
target_link_libraries(svodag_service
  PUBLIC svodag::formats
  PRIVATE PkgConfig::MICROHTTPD SQLite::SQLite3 LibArchive::LibArchive nlohmann_json::nlohmann_json Threads::Threads)

# The browser viewer's files (service/web, service/viewer.h): copied to
# share/svodag/web of the build tree, the place an install puts them, since
# svodag-serve looks for them in share/svodag/web beside its own folder
# (build/apps -> build/share, PREFIX/bin -> PREFIX/share).
include(GNUInstallDirs)
file(GLOB viewer_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/web/*)
set(viewer_outputs)
foreach(source ${viewer_sources})
  get_filename_component(name ${source} NAME)
  set(output ${PROJECT_BINARY_DIR}/${CMAKE_INSTALL_DATADIR}/svodag/web/${name})
  add_custom_command(OUTPUT ${output} COMMAND ${CMAKE_COMMAND} -E copy ${source} ${output} DEPENDS ${source} VERBATIM)
  list(APPEND viewer_outputs ${output})
endforeach()
add_custom_target(svodag_viewer_files ALL DEPENDS ${viewer_outputs})
install(DIRECTORY web/ DESTINATION ${CMAKE_INSTALL_DATADIR}/svodag/web)
