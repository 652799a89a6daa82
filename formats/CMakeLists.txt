# The .svdag container and the seed's encodings: light, no third-party headers
# beyond xxhash and nlohmann-json (the fuzz target compiles these with clang).
add_library(svodag_formats
  encodings.cpp
  file_io.cpp
  mesh/mesh.cpp
  stats.cpp
  svdag.cpp
  vdb.cpp
)
add_library(svodag::formats ALIAS svodag_formats)
target_link_libraries(svodag_formats
  PUBLIC svodag::core
  PRIVATE OpenVDB::openvdb ${XXHASH_LIBRARY} nlohmann_json::nlohmann_json)
