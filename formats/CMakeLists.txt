# The .svdag container, the seed's encodings and the mesh readers. Their
# third-party libraries stay out of the public headers: xxHash and
# nlohmann-json are used in .cpp files, Draco in mesh/draco.cpp only; OpenVDB
# is in svodag_vdb below. The fuzz target compiles the .svdag reader's own
# sources with clang (tests/fuzz/CMakeLists.txt).
add_library(svodag_formats
  colour_attribute.cpp
  compact.cpp
  compact_walk.cpp
  encodings.cpp
  file_io.cpp
  file_mapping.cpp
  mesh/draco.cpp
  mesh/gltf.cpp
  mesh/indexed_mesh.cpp
  mesh/mapped_file.cpp
  mesh/mesh.cpp
  mesh/mtl.cpp
  mesh/obj.cpp
  mesh/off.cpp
  mesh/ply.cpp
  mesh/polygon.cpp
  mesh/side_files.cpp
  mesh/stl.cpp
  mesh/surface_colour.cpp
  mesh/text_scan.cpp
  mesh/triangle_stream.cpp
  mesh/vertex_store.cpp
  svdag.cpp
  svdag_prefix.cpp
)
add_library(svodag::formats ALIAS svodag_formats)
target_link_libraries(svodag_formats
  PUBLIC svodag::core
  PRIVATE ${XXHASH_LIBRARY} nlohmann_json::nlohmann_json draco::draco ${STB_LIBRARY})
# tinygltf is compiled into mesh/gltf.cpp; stb_image decodes its images.
set_source_files_properties(mesh/gltf.cpp PROPERTIES INCLUDE_DIRECTORIES /usr/include/stb)

# OpenVDB interop and the seed's comparison (which measures an OpenVDB grid):
# a target of its own, so that only the commands that use OpenVDB load it and
# its hundreds of shared libraries (svodag-vdb; docs/memory.md).
add_library(svodag_vdb
  stats.cpp
  vdb.cpp
)
add_library(svodag::vdb ALIAS svodag_vdb)
target_link_libraries(svodag_vdb
  PUBLIC svodag::formats
  PRIVATE OpenVDB::openvdb nlohmann_json::nlohmann_json)

# The texture reader, a module that `svodag build` dlopens from its own folder
# only for a textured mesh (docs/colour.md): OpenImageIO stays out of svodag.
add_library(svodag_texture_reader MODULE texture_reader.cpp)
target_include_directories(svodag_texture_reader PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(svodag_texture_reader PRIVATE OpenImageIO::OpenImageIO)
set_target_properties(svodag_texture_reader PROPERTIES PREFIX "lib" LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/apps)
# It runs in a process of its own, bounded in memory and CPU time, started by readTextures
# from beside the module (core/child_limits.h): a decoder's crash or loop is the image's error.
add_executable(svodag-texture-reader texture_reader_main.cpp)
target_include_directories(svodag-texture-reader PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(svodag-texture-reader PRIVATE svodag::core ${CMAKE_DL_LIBS})
set_target_properties(svodag-texture-reader PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/apps)
add_dependencies(svodag_texture_reader svodag-texture-reader)
