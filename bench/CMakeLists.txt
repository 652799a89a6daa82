# Benchmarks print tables; their results are kept in docs/ (see each run.sh).
add_executable(voxelize_bench voxelize/voxelize_bench.cpp)
target_link_libraries(voxelize_bench PRIVATE svodag::pipeline svodag::formats OpenVDB::openvdb)

add_executable(accuracy_bench accuracy/accuracy_bench.cpp)
target_link_libraries(accuracy_bench PRIVATE svodag::pipeline svodag::formats nlohmann_json::nlohmann_json)
# Voxelization with and without colour (docs/colour.md, "Cost").
add_executable(colour_time colour/colour_time.cpp)
target_link_libraries(colour_time PRIVATE svodag::pipeline svodag::formats)
# The colour attribute's bytes and error (docs/colour.md, "In the file").
add_executable(colour_file colour/colour_file.cpp)
target_include_directories(colour_file PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(colour_file PRIVATE svodag::pipeline svodag::formats)
add_subdirectory(scale)  # subdivide: the mesh generator of bench/scale/run.sh

# Ray tracing against Embree (triangles) and OpenVDB (voxels): bench/trace/run.sh.
find_package(embree 3 REQUIRED)
add_executable(trace_bench trace/trace_bench.cpp trace/embree_peer.cpp trace/vdb_peer.cpp)
target_link_libraries(trace_bench PRIVATE svodag::image svodag::render svodag::pipeline svodag::formats embree OpenVDB::openvdb Threads::Threads)

# The compact encoding against SymVox: bench/compact/run.sh.
add_executable(compact_bench compact/compact_bench.cpp)
target_link_libraries(compact_bench PRIVATE svodag::formats nlohmann_json::nlohmann_json)
# SymVox's .ssvdag bytes modelled from a file of the 8 reflections, out of core.
add_executable(ssvdag_model compact/ssvdag_model.cpp)
target_link_libraries(ssvdag_model PRIVATE svodag::formats)

# The compact encodings traced in place against the plain DAG: docs/compact.md.
add_executable(compact_trace_bench compact/compact_trace_bench.cpp)
target_link_libraries(compact_trace_bench PRIVATE svodag::render svodag::pipeline svodag::formats Threads::Threads)

# Frames with and without colours, one thread (docs/tracing.md).
add_executable(colour_frames trace/colour_frames.cpp)
target_include_directories(colour_frames PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(colour_frames PRIVATE svodag::render svodag::formats)

# The build's compact stage alone, its CPU seconds (docs/compact.md, "Building out of core").
add_executable(stage_time compact/stage_time.cpp)
target_link_libraries(stage_time PRIVATE svodag::pipeline svodag::formats)
