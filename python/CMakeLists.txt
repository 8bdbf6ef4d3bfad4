# The Python package `attractor`: the C++ libraries bound with pybind11 (python/src, the
# extension module attractor._attractor) and a thin Python layer (python/attractor: re-exports,
# matplotlib drawing, the subscription iterator). Built into BUILD/python/attractor so that
# PYTHONPATH=BUILD/python python3 -c "import attractor" works; `cmake --install` puts it into
# ATTRACTOR_PYTHON_INSTALL_DIR (default: Debian's interpreter's site-packages for the prefix).
#
# The interpreter is Debian's (/usr/bin/python3, whose numpy, matplotlib and pytest apt
# installs), unless Python3_EXECUTABLE is given.
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "The Python interpreter the package is built for")
endif()
find_package(Python3 3.9 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
find_package(pybind11 2.6 CONFIG REQUIRED)

file(GLOB ATTRACTOR_PYTHON_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
# NO_EXTRAS: no link-time optimisation (slow, and GCC 12 warns falsely under it).
pybind11_add_module(attractor_python MODULE NO_EXTRAS ${ATTRACTOR_PYTHON_SOURCES})
set_target_properties(attractor_python PROPERTIES
  OUTPUT_NAME _attractor
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/attractor)
target_link_libraries(attractor_python PRIVATE attractor::core attractor::client
                      nlohmann_json::nlohmann_json spdlog::spdlog)
target_compile_definitions(attractor_python PRIVATE ATTRACTOR_VERSION="${PROJECT_VERSION}")
attractor_set_warnings(attractor_python)

# The pure-Python files beside the extension module, copied at build time.
file(GLOB ATTRACTOR_PYTHON_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/attractor/*.py)
set(ATTRACTOR_PYTHON_COPIES "")
foreach(file ${ATTRACTOR_PYTHON_FILES})
  get_filename_component(name ${file} NAME)
  set(copy ${CMAKE_CURRENT_BINARY_DIR}/attractor/${name})
  add_custom_command(OUTPUT ${copy} COMMAND ${CMAKE_COMMAND} -E copy_if_different ${file} ${copy}
                     DEPENDS ${file} COMMENT "python: attractor/${name}")
  list(APPEND ATTRACTOR_PYTHON_COPIES ${copy})
endforeach()
add_custom_target(attractor_python_files ALL DEPENDS ${ATTRACTOR_PYTHON_COPIES})
add_dependencies(attractor_python attractor_python_files)

# Debian's site-packages for the install prefix: /usr/local/lib/python3.X/dist-packages under
# /usr/local (the default), /usr/lib/python3/dist-packages under /usr.
if(CMAKE_INSTALL_PREFIX STREQUAL "/usr")
  set(attractor_python_default_dir lib/python3/dist-packages)
else()
  set(attractor_python_default_dir
      lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/dist-packages)
endif()
set(ATTRACTOR_PYTHON_INSTALL_DIR ${attractor_python_default_dir} CACHE STRING
    "Where cmake --install puts the Python package (relative to the prefix, or absolute)")
install(TARGETS attractor_python LIBRARY DESTINATION ${ATTRACTOR_PYTHON_INSTALL_DIR}/attractor)
install(FILES ${ATTRACTOR_PYTHON_FILES} DESTINATION ${ATTRACTOR_PYTHON_INSTALL_DIR}/attractor)

set(ATTRACTOR_PYTHON_DIR ${CMAKE_CURRENT_BINARY_DIR} PARENT_SCOPE)

# The pytest suite: one ctest per test file, against the built package and programs, on the
# loopback DDS configuration (the tests take DDS domains as the C++ tests do).
if(ATTRACTOR_BUILD_TESTS)
  attractor_add_pytests(python ${CMAKE_CURRENT_SOURCE_DIR}/tests
                        "PYTHONPATH=${CMAKE_CURRENT_BINARY_DIR}")
endif()
