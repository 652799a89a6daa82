add_library(svodag_pipeline
  build.cpp
  reduce.cpp
  voxelize.cpp
)
add_library(svodag::pipeline ALIAS svodag_pipeline)
target_link_libraries(svodag_pipeline PUBLIC svodag::formats PRIVATE ${XXHASH_LIBRARY} nlohmann_json::nlohmann_json)
