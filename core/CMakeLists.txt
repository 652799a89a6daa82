add_library(svodag_core
  child_limits.cpp
  crash_point.cpp
  error.cpp
  interrupter.cpp
  machine_memory.cpp
  dag.cpp
  octree_index.cpp
  reduce.cpp
  svo.cpp
  symmetry.cpp
  voxel_set.cpp
)
add_library(svodag::core ALIAS svodag_core)
target_include_directories(svodag_core PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(svodag_core PUBLIC SVODAG_VERSION="${PROJECT_VERSION}")
# xxHash proposes candidates to the reduction's node table (reduce.cpp).
target_link_libraries(svodag_core PRIVATE ${XXHASH_LIBRARY})
