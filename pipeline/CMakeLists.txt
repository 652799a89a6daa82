# CGAL sits in a target of its own: it compiles with -frounding-math, which
# must not slow down the rest of the pipeline.
add_library(svodag_exact STATIC exact_predicates.cpp)
set_target_properties(svodag_exact PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_include_directories(svodag_exact PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(svodag_exact PRIVATE CGAL::CGAL)

add_library(svodag_pipeline
  brick_map.cpp
  budget.cpp
  build.cpp
  build_checks.cpp
  cell_colours.cpp
  cluster.cpp
  colour_merge.cpp
  compact_stage.cpp
  merge.cpp
  metadata.cpp
  octree_colours.cpp
  partition.cpp
  progress.cpp
  resume.cpp
  stages.cpp
  texture.cpp
  tile.cpp
  vdb_import.cpp
  voxel_colour.cpp
  voxelize.cpp
  workdir.cpp
)
add_library(svodag::pipeline ALIAS svodag_pipeline)
target_link_libraries(svodag_pipeline
  PUBLIC svodag::formats
  PRIVATE svodag_exact Threads::Threads ${CMAKE_DL_LIBS} ${XXHASH_LIBRARY} nlohmann_json::nlohmann_json)
