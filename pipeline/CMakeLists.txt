add_library(svodag_pipeline
  build.cpp
  exact_predicates.cpp
  reduce.cpp
  voxelize.cpp
)
add_library(svodag::pipeline ALIAS svodag_pipeline)
target_link_libraries(svodag_pipeline PUBLIC svodag::formats PRIVATE CGAL::CGAL ${XXHASH_LIBRARY} nlohmann_json::nlohmann_json)
