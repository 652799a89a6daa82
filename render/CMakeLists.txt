# Ray traversal of the DAG and pictures of it.
add_library(svodag_render
  camera.cpp
  primary_rays.cpp
  render.cpp
  scene.cpp
  shading.cpp
  slab.cpp
  trace.cpp
)
add_library(svodag::render ALIAS svodag_render)
target_link_libraries(svodag_render
  PUBLIC svodag::core svodag::formats
  PRIVATE Threads::Threads nlohmann_json::nlohmann_json)
# render/lanes.h's four-lane templates return vectors from functions that
# are always inlined into avx2 ones: GCC's note on the vector ABI is moot.
target_compile_options(svodag_render PRIVATE -Wno-psabi)

# Pictures to files: OpenImageIO sits in a target of its own, so that only
# the commands that write images load it (svodag-render, svodag-serve;
# docs/memory.md).
add_library(svodag_image image_file.cpp)
add_library(svodag::image ALIAS svodag_image)
target_link_libraries(svodag_image
  PUBLIC svodag::render
  PRIVATE svodag::formats OpenImageIO::OpenImageIO)
