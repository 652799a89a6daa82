cmake_minimum_required(VERSION 3.25)
project(svodag VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "" FORCE)
endif()
set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O2 -g1")
add_compile_options(-Wall -Wextra -Wno-unused-parameter)
# A binary names only the shared libraries it uses: a library linked for one
# command's sake is not loaded by the others (docs/memory.md).
add_link_options(LINKER:--as-needed)
# Every target built with AddressSanitizer and UndefinedBehaviorSanitizer
# (docs/robustness.md, "Sanitizers"); off, the build is as without it.
option(SVODAG_SANITIZE "build every target with -fsanitize=address,undefined" OFF)
if(SVODAG_SANITIZE)
  set(svodag_sanitize_flags -fsanitize=address,undefined -fno-omit-frame-pointer
                            -fno-sanitize-recover=undefined)
  add_compile_options(${svodag_sanitize_flags})
  add_link_options(${svodag_sanitize_flags})
endif()

# Debian's OpenVDB ships its Find module outside CMake's default search path.
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)

find_package(Threads REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(OpenVDB REQUIRED COMPONENTS openvdb)
find_package(GTest REQUIRED)
find_package(draco REQUIRED)
find_path(TINYGLTF_INCLUDE_DIR tiny_gltf.h REQUIRED)
find_library(STB_LIBRARY stb REQUIRED)
find_package(CGAL REQUIRED)
find_package(OpenImageIO REQUIRED)
find_library(XXHASH_LIBRARY xxhash REQUIRED)

# Folders in dependency order: each one only uses the ones above it.
add_subdirectory(core)        # svodag::core     voxel coordinates, voxel sets, the DAG in memory
add_subdirectory(formats)     # svodag::formats  bytes on disk: meshes, .svdag, SVO encodings, OpenVDB
add_subdirectory(pipeline)    # svodag::pipeline voxelize, octree, reduce, build driver
add_subdirectory(render)      # svodag::render   ray traversal of the DAG, pictures
add_subdirectory(service)     # svodag::service  svodag-serve: HTTP, the DAG catalogue, build jobs
add_subdirectory(apps)        # the svodag command line and svodag-serve
option(SVODAG_PYTHON "build the Python module (python/) with the rest, for its tests" ON)
if(SVODAG_PYTHON)
  add_subdirectory(python)    # svodag._svodag  numpy arrays of a .svdag, rays (docs/python.md)
endif()

enable_testing()
add_subdirectory(tests)
add_subdirectory(bench)
