# attractor-web: the browser console, a client of the daemon over DDS (the admin topics; no
# store access of its own). attractor_web is its library (pages, JSON API, actions, figures),
# attractor-web the program; web_bench measures a skill page and a version's figure.
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
find_package(OpenSSL REQUIRED)  # the access token and CSRF secret (RAND_bytes)

file(GLOB ATTRACTOR_WEB_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(attractor_web ${ATTRACTOR_WEB_SOURCES})
add_library(attractor::web ALIAS attractor_web)
target_include_directories(attractor_web
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(attractor_web
  PUBLIC attractor::client PkgConfig::HTTPLIB nlohmann_json::nlohmann_json
  PRIVATE attractor::plot spdlog::spdlog OpenSSL::Crypto Threads::Threads)
attractor_set_warnings(attractor_web)

add_executable(attractor-web app/attractor_web.cpp)
target_link_libraries(attractor-web PRIVATE attractor::web CLI11::CLI11 spdlog::spdlog)
attractor_set_warnings(attractor-web)

if(ATTRACTOR_BUILD_BENCHMARKS)
  add_executable(web_bench bench/web_bench.cpp)
  target_link_libraries(web_bench PRIVATE attractor::web attractor::learning nlohmann_json::nlohmann_json)
  attractor_set_warnings(web_bench)
endif()

# The browser tests (pytest + headless Chromium through chromedriver), on the Python suite's
# helpers (python/tests/conftest.py: DDS domains, attractord, attractorctl, synthetic motions).
if(ATTRACTOR_BUILD_TESTS AND TARGET attractor_python)
  attractor_add_pytests(web ${CMAKE_CURRENT_SOURCE_DIR}/tests
    "PYTHONPATH=${ATTRACTOR_PYTHON_DIR}:${PROJECT_SOURCE_DIR}/python/tests;ATTRACTOR_WEB=$<TARGET_FILE:attractor-web>;ATTRACTOR_WEB_SCREENSHOTS=${CMAKE_CURRENT_BINARY_DIR}/screenshots")
endif()
