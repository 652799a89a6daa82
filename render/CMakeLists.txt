# Ray traversal of the DAG and pictures of it. OpenImageIO stays inside
# render.cpp.
add_library(svodag_render
  render.cpp
  slab.cpp
  trace.cpp
)
add_library(svodag::render ALIAS svodag_render)
target_link_libraries(svodag_render
  PUBLIC svodag::core svodag::formats
  PRIVATE OpenImageIO::OpenImageIO Threads::Threads nlohmann_json::nlohmann_json)
