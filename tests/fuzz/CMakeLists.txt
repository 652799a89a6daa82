# The readers under hostile input:
#   svdag_corpus_rejected  every tests/corpus/svdag/bad-* file is rejected with a
#                          svodag::Error naming the file and carrying the message
#                          fragment EXPECTED.tsv gives for it, every valid-* accepted
#   fuzz_svdag_reader      libFuzzer + ASan + UBSan on parseSvdag for
#                          $SVODAG_FUZZ_SECONDS (default 60) from that corpus
#   fuzz_mesh_readers      the same on the PLY, OBJ, STL, OFF, Draco and glTF
#                          readers, from tests/corpus/mesh
# Remake the .svdag corpus with: ninja -C build remake_svdag_corpus
# Remake the mesh corpus with:   tests/fuzz/make_mesh_corpus.py tests/corpus/mesh

set(SVODAG_SVDAG_CORPUS ${PROJECT_SOURCE_DIR}/tests/corpus/svdag)

add_executable(svdag_check_corpus check_corpus.cpp)
target_link_libraries(svdag_check_corpus PRIVATE svodag::formats)
add_test(NAME svdag_corpus_rejected COMMAND svdag_check_corpus ${SVODAG_SVDAG_CORPUS})

# The generator of the corpus; not run by the build or the tests.
add_executable(svdag_make_corpus make_corpus.cpp)
target_link_libraries(svdag_make_corpus PRIVATE svodag::pipeline svodag::formats ${XXHASH_LIBRARY})
add_custom_target(remake_svdag_corpus
  COMMAND svdag_make_corpus ${SVODAG_SVDAG_CORPUS}
  COMMENT "Rewriting the .svdag seed corpus in ${SVODAG_SVDAG_CORPUS}"
  VERBATIM)

# The project is built with GCC; libFuzzer needs clang, so the fuzz binary is
# compiled here from the reader's own sources, outside the GCC targets.
find_program(SVODAG_CLANGXX NAMES clang++ clang++-14 clang++-15 clang++-16 clang++-17 clang++-18)
if(NOT SVODAG_CLANGXX)
  message(STATUS "svodag: clang++ not found, skipping the fuzzer targets and tests "
                 "(deploy/install-deps.sh installs clang and libclang-rt-14-dev)")
  return()
endif()

set(fuzz_sources
  ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_svdag_reader.cpp
  ${PROJECT_SOURCE_DIR}/formats/svdag.cpp
  ${PROJECT_SOURCE_DIR}/formats/colour_attribute.cpp
  ${PROJECT_SOURCE_DIR}/formats/svdag_prefix.cpp
  ${PROJECT_SOURCE_DIR}/formats/compact.cpp
  ${PROJECT_SOURCE_DIR}/formats/file_io.cpp
  ${PROJECT_SOURCE_DIR}/formats/file_mapping.cpp
  ${PROJECT_SOURCE_DIR}/core/crash_point.cpp
  ${PROJECT_SOURCE_DIR}/core/dag.cpp
  ${PROJECT_SOURCE_DIR}/core/symmetry.cpp
  ${PROJECT_SOURCE_DIR}/core/voxel_set.cpp
)
set(fuzz_headers
  ${PROJECT_SOURCE_DIR}/formats/svdag.h
  ${PROJECT_SOURCE_DIR}/formats/svdag_layout.h
  ${PROJECT_SOURCE_DIR}/formats/colour_attribute.h
  ${PROJECT_SOURCE_DIR}/formats/mesh/surface_colour.h
  ${PROJECT_SOURCE_DIR}/formats/svdag_prefix.h
  ${PROJECT_SOURCE_DIR}/formats/compact.h
  ${PROJECT_SOURCE_DIR}/formats/compact_walk.h
  ${PROJECT_SOURCE_DIR}/core/symmetry.h
  ${PROJECT_SOURCE_DIR}/formats/file_io.h
  ${PROJECT_SOURCE_DIR}/formats/file_mapping.h
  ${PROJECT_SOURCE_DIR}/core/crash_point.h
  ${PROJECT_SOURCE_DIR}/core/dag.h
  ${PROJECT_SOURCE_DIR}/core/error.h
  ${PROJECT_SOURCE_DIR}/core/morton.h
  ${PROJECT_SOURCE_DIR}/core/voxel_set.h
  ${PROJECT_SOURCE_DIR}/core/world.h
)
set(fuzz_binary ${CMAKE_CURRENT_BINARY_DIR}/fuzz_svdag_reader)
add_custom_command(
  OUTPUT ${fuzz_binary}
  COMMAND ${SVODAG_CLANGXX} -std=c++20 -O1 -g
          -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
          -I${PROJECT_SOURCE_DIR} -DSVODAG_VERSION="${PROJECT_VERSION}"
          ${fuzz_sources} ${XXHASH_LIBRARY} -o ${fuzz_binary}
  DEPENDS ${fuzz_sources} ${fuzz_headers}
  COMMENT "Building the .svdag reader fuzzer with ${SVODAG_CLANGXX}"
  VERBATIM)
add_custom_target(svdag_fuzzer ALL DEPENDS ${fuzz_binary})

add_test(NAME fuzz_svdag_reader
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run_fuzz.sh ${fuzz_binary} ${SVODAG_SVDAG_CORPUS} ${CMAKE_CURRENT_BINARY_DIR}/fuzz-artifacts)
# The run lasts $SVODAG_FUZZ_SECONDS (read when the test runs); this bound only
# catches a fuzzer that does not stop.
set_tests_properties(fuzz_svdag_reader PROPERTIES TIMEOUT 3600 LABELS fuzz)

# The mesh readers, read from memory (openMeshStream) as each of the
# formats. libdraco is linked as Debian builds it (not instrumented); the
# readers' own code, tinygltf's included, is.
set(SVODAG_MESH_CORPUS ${PROJECT_SOURCE_DIR}/tests/corpus/mesh)
set(mesh_fuzz_sources
  ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_mesh_readers.cpp
  ${PROJECT_SOURCE_DIR}/formats/file_io.cpp
  ${PROJECT_SOURCE_DIR}/formats/file_mapping.cpp
  ${PROJECT_SOURCE_DIR}/core/crash_point.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/draco.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/gltf.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/indexed_mesh.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/mapped_file.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/mtl.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/obj.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/off.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/ply.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/polygon.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/side_files.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/stl.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/surface_colour.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/text_scan.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/triangle_stream.cpp
  ${PROJECT_SOURCE_DIR}/formats/mesh/vertex_store.cpp
)
set(mesh_fuzz_headers
  ${PROJECT_SOURCE_DIR}/core/error.h
  ${PROJECT_SOURCE_DIR}/formats/file_io.h
  ${PROJECT_SOURCE_DIR}/formats/file_mapping.h
  ${PROJECT_SOURCE_DIR}/core/crash_point.h
  ${PROJECT_SOURCE_DIR}/formats/mesh/indexed_mesh.h
  ${PROJECT_SOURCE_DIR}/formats/mesh/mtl.h
  ${PROJECT_SOURCE_DIR}/formats/mesh/surface_colour.h
  ${PROJECT_SOURCE_DIR}/formats/mesh/mapped_file.h
  ${PROJECT_SOURCE_DIR}/formats/mesh/mesh.h
  ${PROJECT_SOURCE_DIR}/formats/mesh/polygon.h
  ${PROJECT_SOURCE_DIR}/formats/mesh/readers.h
  ${PROJECT_SOURCE_DIR}/formats/mesh/side_files.h
  ${PROJECT_SOURCE_DIR}/formats/mesh/text_scan.h
  ${PROJECT_SOURCE_DIR}/formats/mesh/triangle_stream.h
  ${PROJECT_SOURCE_DIR}/formats/mesh/vertex_store.h
)
set(mesh_fuzz_binary ${CMAKE_CURRENT_BINARY_DIR}/fuzz_mesh_readers)
add_custom_command(
  OUTPUT ${mesh_fuzz_binary}
  COMMAND ${SVODAG_CLANGXX} -std=c++20 -O1 -g
          -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
          -I${PROJECT_SOURCE_DIR} -I/usr/include/stb
          ${mesh_fuzz_sources} ${XXHASH_LIBRARY} -ldraco ${STB_LIBRARY} -o ${mesh_fuzz_binary}
  DEPENDS ${mesh_fuzz_sources} ${mesh_fuzz_headers}
  COMMENT "Building the mesh reader fuzzer with ${SVODAG_CLANGXX}"
  VERBATIM)
add_custom_target(mesh_fuzzer ALL DEPENDS ${mesh_fuzz_binary})

add_test(NAME fuzz_mesh_readers
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run_fuzz.sh ${mesh_fuzz_binary} ${SVODAG_MESH_CORPUS}
          ${CMAKE_CURRENT_BINARY_DIR}/fuzz-artifacts-mesh -dict=${CMAKE_CURRENT_SOURCE_DIR}/mesh.dict)
set_tests_properties(fuzz_mesh_readers PROPERTIES TIMEOUT 3600 LABELS fuzz)
