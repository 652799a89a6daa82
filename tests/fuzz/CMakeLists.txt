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

# A fuzzer: each source compiled on its own with the sanitizers (what it
# includes found by clang's depfile, so no header list goes stale), then
# linked with LIBS.
function(svodag_fuzzer target binary)
  cmake_parse_arguments(PARSE_ARGV 2 FUZZ "" "" "SOURCES;FLAGS;LIBS")
  set(flags -std=c++20 -O1 -g -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all
            -fno-omit-frame-pointer -I${PROJECT_SOURCE_DIR} -DSVODAG_VERSION="${PROJECT_VERSION}"
            ${FUZZ_FLAGS})
  set(objects)
  foreach(source ${FUZZ_SOURCES})
    file(RELATIVE_PATH name ${PROJECT_SOURCE_DIR} ${source})
    string(REPLACE "/" "_" name "${name}")
    set(object ${CMAKE_CURRENT_BINARY_DIR}/${target}.dir/${name}.o)
    add_custom_command(
      OUTPUT ${object}
      COMMAND ${SVODAG_CLANGXX} ${flags} -MD -MF ${object}.d -c ${source} -o ${object}
      DEPENDS ${source}
      DEPFILE ${object}.d
      COMMENT "Compiling ${name} for ${target} with ${SVODAG_CLANGXX}"
      VERBATIM)
    list(APPEND objects ${object})
  endforeach()
  add_custom_command(
    OUTPUT ${binary}
    COMMAND ${SVODAG_CLANGXX} -fsanitize=fuzzer,address,undefined ${objects} ${FUZZ_LIBS} -o ${binary}
    DEPENDS ${objects}
    COMMENT "Linking ${target}"
    VERBATIM)
  add_custom_target(${target} ALL DEPENDS ${binary})
endfunction()

# The .svdag reader and what it calls.
set(fuzz_binary ${CMAKE_CURRENT_BINARY_DIR}/fuzz_svdag_reader)
svodag_fuzzer(svdag_fuzzer ${fuzz_binary}
  SOURCES
    ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_svdag_reader.cpp
    ${PROJECT_SOURCE_DIR}/formats/svdag.cpp
    ${PROJECT_SOURCE_DIR}/formats/colour_attribute.cpp
    ${PROJECT_SOURCE_DIR}/formats/svdag_prefix.cpp
    ${PROJECT_SOURCE_DIR}/formats/compact.cpp
    ${PROJECT_SOURCE_DIR}/formats/compact_walk.cpp
    ${PROJECT_SOURCE_DIR}/formats/file_io.cpp
    ${PROJECT_SOURCE_DIR}/formats/file_mapping.cpp
    ${PROJECT_SOURCE_DIR}/core/crash_point.cpp
    ${PROJECT_SOURCE_DIR}/core/error.cpp
    ${PROJECT_SOURCE_DIR}/core/dag.cpp
    ${PROJECT_SOURCE_DIR}/core/machine_memory.cpp
    ${PROJECT_SOURCE_DIR}/core/symmetry.cpp
    ${PROJECT_SOURCE_DIR}/core/voxel_set.cpp
  LIBS ${XXHASH_LIBRARY})

add_test(NAME fuzz_svdag_reader
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run_fuzz.sh ${fuzz_binary} ${SVODAG_SVDAG_CORPUS} ${CMAKE_CURRENT_BINARY_DIR}/fuzz-artifacts)
# The run lasts $SVODAG_FUZZ_SECONDS (read when the test runs); this bound only
# catches a fuzzer that does not stop.
set_tests_properties(fuzz_svdag_reader PROPERTIES TIMEOUT 3600 LABELS fuzz)

# The mesh readers, read from memory (openMeshStream) as each of the
# formats. libdraco is linked as Debian builds it (not instrumented); the
# readers' own code, tinygltf's included, is.
set(SVODAG_MESH_CORPUS ${PROJECT_SOURCE_DIR}/tests/corpus/mesh)
# Every mesh/ source of svodag_formats, so a reader's new file is fuzzed
# (and links) without a list here.
get_target_property(formats_sources svodag_formats SOURCES)
list(FILTER formats_sources INCLUDE REGEX "^mesh/.*\\.cpp$")
list(TRANSFORM formats_sources PREPEND ${PROJECT_SOURCE_DIR}/formats/)
set(mesh_fuzz_binary ${CMAKE_CURRENT_BINARY_DIR}/fuzz_mesh_readers)
svodag_fuzzer(mesh_fuzzer ${mesh_fuzz_binary}
  SOURCES
    ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_mesh_readers.cpp
    ${formats_sources}
    ${PROJECT_SOURCE_DIR}/formats/file_io.cpp
    ${PROJECT_SOURCE_DIR}/formats/file_mapping.cpp
    ${PROJECT_SOURCE_DIR}/core/crash_point.cpp
    ${PROJECT_SOURCE_DIR}/core/error.cpp
  FLAGS -I/usr/include/stb
  LIBS ${XXHASH_LIBRARY} -ldraco ${STB_LIBRARY})

add_test(NAME fuzz_mesh_readers
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run_fuzz.sh ${mesh_fuzz_binary} ${SVODAG_MESH_CORPUS}
          ${CMAKE_CURRENT_BINARY_DIR}/fuzz-artifacts-mesh -dict=${CMAKE_CURRENT_SOURCE_DIR}/mesh.dict)
set_tests_properties(fuzz_mesh_readers PROPERTIES TIMEOUT 3600 LABELS fuzz)
