cmake_minimum_required(VERSION 3.18)

# The one version number lives in pyproject.toml; scikit-build-core passes it in,
# a plain CMake build (for the C++ tests) reads it from there.
if(DEFINED SKBUILD_PROJECT_VERSION)
  set(SURFALIGN_VERSION "${SKBUILD_PROJECT_VERSION}")
else()
  file(STRINGS "${CMAKE_CURRENT_SOURCE_DIR}/pyproject.toml" _version_line
       REGEX "^version = \"[0-9.]+\"")
  string(REGEX MATCH "[0-9]+\\.[0-9]+\\.[0-9]+" SURFALIGN_VERSION "${_version_line}")
endif()
project(surfalign VERSION ${SURFALIGN_VERSION} LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(SURFALIGN_TESTS "Build the GoogleTest suites" OFF)
if(SKBUILD)
  set(_python_default ON)
else()
  set(_python_default OFF)
endif()
option(SURFALIGN_PYTHON "Build the nanobind module" ${_python_default})
# Sanitizers for the engine and everything linked to it (tests, surfalign-engine), e.g.
# "address,undefined" or "thread"; set on the engine target, never in global flags.
set(SURFALIGN_SANITIZE "" CACHE STRING "-fsanitize= list for the engine, its tests and CLI")

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")

# System libraries only (Debian 12 packages); a missing one stops here with its name.
macro(surfalign_require pkg debian)
  find_package(${pkg} ${ARGN} QUIET)
  if(NOT ${pkg}_FOUND)
    message(FATAL_ERROR "${pkg} not found: install package ${debian}")
  endif()
endmacro()
surfalign_require(Eigen3 libeigen3-dev 3.3 NO_MODULE)
surfalign_require(OpenMesh libopenmesh-dev)
surfalign_require(embree libembree-dev 3)
surfalign_require(METIS libmetis-dev)
find_package(Threads REQUIRED)

add_subdirectory(engine)

if(SURFALIGN_PYTHON)
  add_subdirectory(bindings)
endif()

if(SURFALIGN_TESTS)
  enable_testing()
  add_subdirectory(tests/cpp)
endif()
