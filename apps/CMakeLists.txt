# The command line is one program in three executables: svodag parses every
# command, runs the light ones (build, plan, tile, merge, info, verify,
# convert) and runs svodag-vdb (stats, export, import: OpenVDB) or
# svodag-render (render: OpenImageIO) in its place for the others, so that
# a build never loads those libraries and what they bring (docs/memory.md).
add_library(svodag_commands STATIC commands.cpp)
target_link_libraries(svodag_commands PUBLIC svodag::core svodag::formats CLI11::CLI11)

add_executable(svodag svodag.cpp)
target_link_libraries(svodag PRIVATE svodag_commands svodag::pipeline svodag::formats CLI11::CLI11 nlohmann_json::nlohmann_json)

add_executable(svodag-vdb svodag_vdb.cpp)
target_link_libraries(svodag-vdb PRIVATE svodag_commands svodag::vdb svodag::pipeline svodag::formats)

add_executable(svodag-render svodag_render.cpp)
target_link_libraries(svodag-render PRIVATE svodag_commands svodag::image svodag::render svodag::formats)

# `ninja -C build svodag` builds every command svodag offers.
add_dependencies(svodag svodag-vdb svodag-render svodag_texture_reader)

add_executable(svodag-serve svodag_serve.cpp)
target_link_libraries(svodag-serve PRIVATE svodag_commands svodag::service svodag::pipeline CLI11::CLI11)
include(GNUInstallDirs)
# It runs svodag-render for previews and svodag for builds, and serves the
# viewer's files (service/CMakeLists.txt).
add_dependencies(svodag-serve svodag-render svodag svodag_viewer_files)
target_compile_definitions(svodag-serve PRIVATE SVODAG_DATADIR="${CMAKE_INSTALL_DATADIR}")
