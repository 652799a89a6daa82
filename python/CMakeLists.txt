# The Python package's native module, svodag._svodag. Two ways in:
# - from the project's CMakeLists (option SVODAG_PYTHON): built with the
#   rest, into build/python/svodag beside a copy of the package's .py files,
#   for the tests (tests/CMakeLists.txt) and `PYTHONPATH=build/python`;
# - as the top-level project of `pip install ./python` (scikit-build-core,
#   pyproject.toml): it adds the project below it, builds the libraries the
#   module uses and the svodag command (which svodag.build runs), and
#   installs them into the package.
if(CMAKE_CURRENT_SOURCE_DIR STREQUAL CMAKE_SOURCE_DIR)
  cmake_minimum_required(VERSION 3.25)
  project(svodag_python LANGUAGES CXX)
  set(SVODAG_PYTHON OFF CACHE BOOL "" FORCE)  # this directory is added here, not again from below
  # The libraries are shared (FindOpenVDB sets BUILD_SHARED_LIBS): the
  # package holds them beside the module, which finds them there.
  set(CMAKE_INSTALL_RPATH "$ORIGIN")
  add_subdirectory(${CMAKE_CURRENT_SOURCE_DIR}/.. svodag EXCLUDE_FROM_ALL)
  set(standalone ON)
else()
  set(standalone OFF)
endif()

# The Debian interpreter by default: the one deploy/install-deps.sh gives
# numpy and pytest (pip's build passes its own).
if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
# pip's build takes pybind11 from PyPI (pyproject.toml): the numpy pip
# installs is 2, which pybind11 reads correctly only from 2.12. The tree's
# build may use Debian's 2.10 with Debian's numpy 1.
if(standalone)
  find_package(pybind11 2.12 CONFIG REQUIRED)
else()
  find_package(pybind11 2.10 CONFIG REQUIRED)
endif()
set(SVODAG_PYTHON_INTERPRETER ${Python_EXECUTABLE} CACHE INTERNAL "the interpreter the module is built for (tests/)")

pybind11_add_module(_svodag src/module.cpp src/level_reader.cpp src/cells.cpp)
target_link_libraries(_svodag PRIVATE svodag::render svodag::formats ${XXHASH_LIBRARY})
target_compile_features(_svodag PRIVATE cxx_std_20)  # the project's standard, in either way in

if(standalone)
  install(TARGETS _svodag LIBRARY DESTINATION svodag)
  # Every shared library of the folders the module and svodag link, found
  # by type, so that a library added there later is installed too.
  foreach(folder core formats pipeline render)
    get_property(targets DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/../${folder} PROPERTY BUILDSYSTEM_TARGETS)
    foreach(target ${targets})
      get_target_property(type ${target} TYPE)
      if(type STREQUAL "SHARED_LIBRARY")
        install(TARGETS ${target} LIBRARY DESTINATION svodag)
      endif()
    endforeach()
  endforeach()
  # svodag and what it runs from its own folder, found as the targets it
  # depends on (apps/CMakeLists.txt, formats/CMakeLists.txt), so that one
  # added there later is installed too: svodag-vdb (stats, export, import),
  # svodag-render (render), the texture reader's module and process (a
  # coloured build, pipeline/texture.cpp). Without svodag-vdb and
  # svodag-render the package's svodag refused those commands ("cannot
  # run it"), and python/tests that compare with `svodag stats` failed.
  set(runs svodag)
  set(installed "")
  while(runs)
    list(POP_FRONT runs target)
    if(target IN_LIST installed)
      continue()
    endif()
    list(APPEND installed ${target})
    get_target_property(type ${target} TYPE)
    set_target_properties(${target} PROPERTIES INSTALL_RPATH "$ORIGIN/..")  # the libraries above
    if(type STREQUAL "EXECUTABLE")
      install(TARGETS ${target} RUNTIME DESTINATION svodag/bin)
    elseif(type STREQUAL "MODULE_LIBRARY")
      install(TARGETS ${target} LIBRARY DESTINATION svodag/bin)
    endif()
    get_target_property(depends ${target} MANUALLY_ADDED_DEPENDENCIES)
    if(depends)
      list(APPEND runs ${depends})
    endif()
  endwhile()
  return()
endif()

# In the build tree: the package as Python imports it, module and sources.
set(package_dir ${CMAKE_CURRENT_BINARY_DIR}/svodag)
set_target_properties(_svodag PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${package_dir})
file(GLOB package_files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/svodag/*)
add_custom_target(svodag_python ALL
  COMMAND ${CMAKE_COMMAND} -E copy_if_different ${package_files} ${package_dir}
  DEPENDS _svodag
  COMMENT "the svodag package into ${package_dir}")

# The C++ side of the tests and the figures: what the module does, done by
# the library directly (rays by the tracer, voxels by decodeDag).
add_executable(svodag_python_reference tests/reference.cpp)
target_compile_features(svodag_python_reference PRIVATE cxx_std_20)
target_link_libraries(svodag_python_reference PRIVATE svodag::render svodag::formats)
