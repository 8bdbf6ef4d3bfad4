cmake_minimum_required(VERSION 3.25)
project(attractor VERSION 0.1.0 LANGUAGES C CXX
        DESCRIPTION "Stable motion policies (PC-GMM + LPV-DS) learned from demonstrations")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(ATTRACTOR_WERROR "Treat warnings in Attractor's own code as errors" ON)
option(ATTRACTOR_BUILD_TESTS "Build the tests" ON)
option(ATTRACTOR_BUILD_BENCHMARKS "Build the benchmark programs" ON)
option(ATTRACTOR_FUZZ "Build the libFuzzer targets (clang; see deploy/fuzz.sh)" OFF)
option(ATTRACTOR_BUILD_PYTHON "Build the Python package (pybind11) into BUILD/python" ON)
option(ATTRACTOR_BUILD_WEB "Build attractor-web, the browser console (cpp-httplib)" ON)

# A pytest suite: one ctest PREFIX.test_x per DIR/test_x.py, run by Python3_EXECUTABLE in DIR with
# the programs under test, the loopback DDS configuration and `env` (more NAME=VALUE entries).
function(attractor_add_pytests prefix dir env)
  file(GLOB tests CONFIGURE_DEPENDS ${dir}/test_*.py)
  foreach(test ${tests})
    get_filename_component(name ${test} NAME_WE)
    add_test(NAME ${prefix}.${name}
             COMMAND ${Python3_EXECUTABLE} -m pytest -q -rs -p no:cacheprovider ${test}
             WORKING_DIRECTORY ${dir})
    set_tests_properties(${prefix}.${name} PROPERTIES TIMEOUT 900 ENVIRONMENT
      "${env};ATTRACTORD=$<TARGET_FILE:attractord>;ATTRACTORCTL=$<TARGET_FILE:attractorctl>;CYCLONEDDS_URI=file://${PROJECT_SOURCE_DIR}/deploy/cyclonedds-loopback.xml;MPLBACKEND=Agg")
  endforeach()
endfunction()

# Warnings apply to our targets only, never to generated or third-party code.
function(attractor_set_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow
                         $<$<BOOL:${ATTRACTOR_WERROR}>:-Werror>)
endfunction()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
# Highway: the control-loop evaluator's SIMD kernels, compiled for each x86 target and chosen at
# run time (core/model/src/lpvds_simd.cpp).
find_package(hwy 1.0 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt)
pkg_check_modules(CAIRO REQUIRED IMPORTED_TARGET cairo)
find_package(Protobuf REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(nanoflann REQUIRED)
find_package(Threads REQUIRED)

# Before the subdirectories: the Python package's folder adds its pytest files as ctests.
if(ATTRACTOR_BUILD_TESTS)
  enable_testing()
endif()

add_subdirectory(idl)
add_subdirectory(dds)
add_subdirectory(core)
add_subdirectory(server)
add_subdirectory(client)
if(ATTRACTOR_BUILD_PYTHON)
  add_subdirectory(python)
endif()
# After python/: the console's browser tests use the Python suite's helpers.
if(ATTRACTOR_BUILD_WEB)
  add_subdirectory(web)
endif()

if(ATTRACTOR_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(ATTRACTOR_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
