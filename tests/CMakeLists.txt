# One test binary: the unit tests live beside the code they test.
add_executable(svodag_tests
  ${PROJECT_SOURCE_DIR}/core/dag_test.cpp
  ${PROJECT_SOURCE_DIR}/core/cpu_features_test.cpp
  ${PROJECT_SOURCE_DIR}/core/little_endian_test.cpp
  ${PROJECT_SOURCE_DIR}/core/morton_test.cpp
  ${PROJECT_SOURCE_DIR}/core/parallel_test.cpp
  ${PROJECT_SOURCE_DIR}/core/symmetry_test.cpp
  ${PROJECT_SOURCE_DIR}/core/reduce_test.cpp
  ${PROJECT_SOURCE_DIR}/core/voxel_set_test.cpp
  ${PROJECT_SOURCE_DIR}/formats/colour_rewrite_test.cpp
  ${PROJECT_SOURCE_DIR}/formats/compact_test.cpp
  ${PROJECT_SOURCE_DIR}/formats/compact_colour_test.cpp
  ${PROJECT_SOURCE_DIR}/formats/compact_file_test.cpp
  ${PROJECT_SOURCE_DIR}/formats/compact_walk_test.cpp
  ${PROJECT_SOURCE_DIR}/formats/encodings_test.cpp
  ${PROJECT_SOURCE_DIR}/formats/file_mapping_test.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/draco_test.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/colour_read_test.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/colour_attack_test.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/gltf_test.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/mesh_test.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/obj_test.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/off_test.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/ply_test.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/polygon_test.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/side_files_test.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/stl_test.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/triangle_stream_test.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/vertex_store_test.cpp
  ${PROJECT_SOURCE_DIR}/formats/svdag_test.cpp
  ${PROJECT_SOURCE_DIR}/formats/vdb_test.cpp
  ${PROJECT_SOURCE_DIR}/pipeline/vdb_colour_test.cpp
  ${PROJECT_SOURCE_DIR}/pipeline/vdb_hostile_test.cpp
  ${PROJECT_SOURCE_DIR}/pipeline/budget_test.cpp
  ${PROJECT_SOURCE_DIR}/pipeline/colour_build_test.cpp
  ${PROJECT_SOURCE_DIR}/pipeline/build_test.cpp
  ${PROJECT_SOURCE_DIR}/pipeline/compact_stage_test.cpp
  ${PROJECT_SOURCE_DIR}/pipeline/merge_test.cpp
  ${PROJECT_SOURCE_DIR}/pipeline/partition_test.cpp
  ${PROJECT_SOURCE_DIR}/pipeline/progress_test.cpp
  ${PROJECT_SOURCE_DIR}/pipeline/tiled_build_test.cpp
  ${PROJECT_SOURCE_DIR}/pipeline/octree_colours_test.cpp
  ${PROJECT_SOURCE_DIR}/pipeline/colour_file_test.cpp
  ${PROJECT_SOURCE_DIR}/pipeline/voxel_colour_test.cpp
  ${PROJECT_SOURCE_DIR}/pipeline/texture_test.cpp
  ${PROJECT_SOURCE_DIR}/pipeline/voxelize_test.cpp
  ${PROJECT_SOURCE_DIR}/pipeline/voxelize_hard_cases_test.cpp
  ${PROJECT_SOURCE_DIR}/render/lanes_test.cpp
  ${PROJECT_SOURCE_DIR}/pipeline/workdir_test.cpp
  ${PROJECT_SOURCE_DIR}/render/trace_test.cpp
  ${PROJECT_SOURCE_DIR}/render/compact_trace_test.cpp
  ${PROJECT_SOURCE_DIR}/render/render_test.cpp
  ${PROJECT_SOURCE_DIR}/render/colour_render_test.cpp
  ${PROJECT_SOURCE_DIR}/render/slab_test.cpp
  ${PROJECT_SOURCE_DIR}/apps/commands_test.cpp
  ${PROJECT_SOURCE_DIR}/service/archive_test.cpp
  ${PROJECT_SOURCE_DIR}/service/catalog_test.cpp
  ${PROJECT_SOURCE_DIR}/service/child_output_test.cpp
  ${PROJECT_SOURCE_DIR}/service/http_test.cpp
  ${PROJECT_SOURCE_DIR}/service/jobs_test.cpp
  ${PROJECT_SOURCE_DIR}/service/paths_test.cpp
  ${PROJECT_SOURCE_DIR}/service/server_test.cpp
  ${PROJECT_SOURCE_DIR}/service/viewer_test.cpp
)
find_package(SQLite3 REQUIRED)  # service/server_test.cpp holds the jobs database from outside
target_link_libraries(svodag_tests PRIVATE SQLite::SQLite3 svodag_commands svodag::service svodag::pipeline svodag::image svodag::render svodag::vdb svodag::formats nlohmann_json::nlohmann_json
  OpenImageIO::OpenImageIO ${XXHASH_LIBRARY} GTest::gtest_main
  OpenVDB::openvdb  # vdb_colour_test.cpp writes hostile grids
  draco::draco)  # draco_test.cpp encodes float colours, which draco_encoder cannot write
# lanes_test.cpp instantiates render/lanes.h for __m256d (see render/CMakeLists.txt).
set_source_files_properties(${PROJECT_SOURCE_DIR}/render/lanes_test.cpp PROPERTIES COMPILE_OPTIONS -Wno-psabi)
target_compile_definitions(svodag_tests PRIVATE SVODAG_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  SVODAG_TEXTURE_READER="$<TARGET_FILE:svodag_texture_reader>"
  SVODAG_CLI="$<TARGET_FILE:svodag>")  # service/jobs_test.cpp runs real builds
add_dependencies(svodag_tests svodag_texture_reader svodag)
include(GoogleTest)
gtest_discover_tests(svodag_tests DISCOVERY_TIMEOUT 60)

add_test(NAME layering
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/layering_test.sh ${PROJECT_SOURCE_DIR})
# tests/test_lib.sh, which every shell test below sources.
add_test(NAME test_lib
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/test_lib_test.sh $<TARGET_FILE:svodag-serve>)
add_test(NAME cli_end_to_end
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_test.sh $<TARGET_FILE:svodag> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
add_test(NAME cli_attack
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_attack_test.sh $<TARGET_FILE:svodag>)
add_test(NAME cluster_steps
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cluster_test.sh $<TARGET_FILE:svodag> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
add_test(NAME serve_end_to_end
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/serve_test.sh $<TARGET_FILE:svodag> $<TARGET_FILE:svodag-serve> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
add_test(NAME vdb_changed_while_read
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/vdb_changed_test.sh $<TARGET_FILE:svodag> ${PROJECT_SOURCE_DIR}/data/colour/lee-perry-smith/LeePerrySmith.ply)
add_test(NAME vdb_loop
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/vdb_loop_test.sh $<TARGET_FILE:svodag> ${PROJECT_SOURCE_DIR}/data/colour/lee-perry-smith/LeePerrySmith.ply)
add_test(NAME texture_channels
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/texture_channels_test.sh $<TARGET_FILE:svodag>)
add_test(NAME texture_install
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/texture_install_test.sh $<TARGET_FILE:svodag>)
add_test(NAME texture_cancel
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/texture_cancel_test.sh $<TARGET_FILE:svodag> $<TARGET_FILE:svodag-serve>)
# The signal schedules of the attackkill round (docs/robustness.md, "Attack kill").
add_test(NAME texture_kill_schedules
  COMMAND ${PROJECT_SOURCE_DIR}/bench/attack/kill/attack_kill.sh $<TARGET_FILE:svodag> $<TARGET_FILE:svodag-serve>)
add_test(NAME file_changed_while_read
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/file_changed_test.sh $<TARGET_FILE:svodag> $<TARGET_FILE:svodag-serve> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
add_test(NAME serve_preview
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/serve_preview_test.sh $<TARGET_FILE:svodag> $<TARGET_FILE:svodag-serve> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
add_test(NAME serve_http
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/serve_http_test.sh $<TARGET_FILE:svodag> $<TARGET_FILE:svodag-serve> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
add_test(NAME openapi_conformance
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/openapi_test.sh $<TARGET_FILE:svodag-serve> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
set_tests_properties(openapi_conformance PROPERTIES SKIP_RETURN_CODE 77)
add_test(NAME serve_files
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/serve_files_test.sh $<TARGET_FILE:svodag> $<TARGET_FILE:svodag-serve> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
add_test(NAME serve_validation
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/serve_validation_test.sh $<TARGET_FILE:svodag> $<TARGET_FILE:svodag-serve> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
add_test(NAME serve_validation_attack
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/serve_validation_attack_test.sh $<TARGET_FILE:svodag> $<TARGET_FILE:svodag-serve> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
add_test(NAME serve_hostile_dags
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/serve_hostile_dag_test.sh $<TARGET_FILE:svodag> $<TARGET_FILE:svodag-serve>
          ${PROJECT_SOURCE_DIR}/tests/corpus/svdag)
# A tiny valid DAG with voxels everywhere, for serve_attack.
add_executable(make_lattice_dag support/make_lattice_dag.cpp)
target_link_libraries(make_lattice_dag PRIVATE svodag::formats)
add_test(NAME serve_attack
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/serve_attack_test.sh $<TARGET_FILE:svodag> $<TARGET_FILE:svodag-serve> ${PROJECT_SOURCE_DIR}/data/bunny.ply
          $<TARGET_FILE:make_lattice_dag>)
add_test(NAME serve_disk_full
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/serve_disk_full_test.sh $<TARGET_FILE:svodag> $<TARGET_FILE:svodag-serve> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
set_tests_properties(serve_disk_full PROPERTIES SKIP_RETURN_CODE 77)
add_test(NAME serve_colour
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/serve_colour_test.sh $<TARGET_FILE:svodag> $<TARGET_FILE:svodag-serve> ${PROJECT_SOURCE_DIR}/data/colour)
add_test(NAME serve_io
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/serve_io_test.sh $<TARGET_FILE:svodag> $<TARGET_FILE:svodag-serve> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
add_test(NAME serve_attacksvc
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/serve_attacksvc_test.sh $<TARGET_FILE:svodag> $<TARGET_FILE:svodag-serve> ${PROJECT_SOURCE_DIR}/data)
add_test(NAME journal_repair
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/journal_repair_test.sh $<TARGET_FILE:svodag> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
add_test(NAME enospc
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/enospc_test.sh $<TARGET_FILE:svodag> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
add_test(NAME resume_after_kill
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/resume_test.sh $<TARGET_FILE:svodag> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
add_test(NAME colour_resume_after_kill
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/colour_resume_test.sh $<TARGET_FILE:svodag> ${PROJECT_SOURCE_DIR}/data/colour/lee-perry-smith)
add_test(NAME side_file_swap
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/side_file_swap_test.sh $<TARGET_FILE:svodag> ${PROJECT_SOURCE_DIR}/data/colour/lee-perry-smith)
add_test(NAME compact_build
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/compact_build_test.sh $<TARGET_FILE:svodag> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
add_test(NAME compact_spill
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/compact_spill_test.sh $<TARGET_FILE:svodag> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
add_test(NAME cancel_resumes
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cancel_test.sh $<TARGET_FILE:svodag> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
add_test(NAME build_limits
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/limits_test.sh $<TARGET_FILE:svodag> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
add_test(NAME disk_full_resume
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/disk_full_test.sh $<TARGET_FILE:svodag> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
set_tests_properties(disk_full_resume PROPERTIES SKIP_RETURN_CODE 77)
add_test(NAME readme_commands
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/readme_commands_test.sh ${PROJECT_SOURCE_DIR})
add_test(NAME memory_bar
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/memory_test.sh $<TARGET_FILE:svodag> ${PROJECT_SOURCE_DIR}/data/bunny.ply $<TARGET_FILE:svodag-serve>)
add_test(NAME colour_merge_resume
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/colour_merge_resume_test.sh $<TARGET_FILE:svodag> ${PROJECT_SOURCE_DIR}/data/colour/lee-perry-smith)
add_test(NAME colour_memory_bar
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/colour_memory_test.sh $<TARGET_FILE:svodag> ${PROJECT_SOURCE_DIR}/data/colour/lee-perry-smith)
add_test(NAME gltf_memory_bar
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/gltf_memory_test.sh $<TARGET_FILE:svodag> ${PROJECT_SOURCE_DIR}/bench/gltf/make_sphere_glb.py)
add_test(NAME deploy_files
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/deploy_test.sh $<TARGET_FILE:svodag-serve>)
add_test(NAME slurm_array_build
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/slurm_test.sh $<TARGET_FILE:svodag> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
set_tests_properties(slurm_array_build PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900)
if(SVODAG_PYTHON)
  # The Python package (python/tests), on the module built in build/python.
  add_test(NAME python_package
    COMMAND ${SVODAG_PYTHON_INTERPRETER} -m pytest -q -p no:cacheprovider ${PROJECT_SOURCE_DIR}/python/tests)
  set_tests_properties(python_package PROPERTIES ENVIRONMENT
    "PYTHONPATH=${PROJECT_BINARY_DIR}/python;SVODAG_SOURCE_DIR=${PROJECT_SOURCE_DIR};SVODAG_CLI=$<TARGET_FILE:svodag>;SVODAG_SERVE=$<TARGET_FILE:svodag-serve>;SVODAG_REFERENCE=$<TARGET_FILE:svodag_python_reference>")
endif()
add_subdirectory(fuzz)
add_test(NAME serve_viewer
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/view_test.sh $<TARGET_FILE:svodag> $<TARGET_FILE:svodag-serve> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
set_tests_properties(serve_viewer PROPERTIES SKIP_RETURN_CODE 77)
add_test(NAME format_check
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/format_check.sh ${PROJECT_SOURCE_DIR})
add_test(NAME colour_file
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/colour_file_test.sh $<TARGET_FILE:svodag> ${PROJECT_SOURCE_DIR}/tests/corpus/svdag)
add_test(NAME compact_cli
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/compact_cli_test.sh $<TARGET_FILE:svodag> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
add_test(NAME compact_serve
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/compact_serve_test.sh $<TARGET_FILE:svodag> $<TARGET_FILE:svodag-serve> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
add_test(NAME compact_render
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/compact_render_test.sh $<TARGET_FILE:svodag> ${PROJECT_SOURCE_DIR}/data/bunny.ply)
