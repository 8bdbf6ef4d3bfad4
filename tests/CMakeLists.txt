find_package(GTest REQUIRED)
include(GoogleTest)

# Datasets: tests that need ../shared/datasets read it from ATTRACTOR_DATASETS at run time and skip
# with a visible message when it is absent.
get_filename_component(ATTRACTOR_DEFAULT_DATASETS "${PROJECT_SOURCE_DIR}/../shared/datasets" ABSOLUTE)

# A real PostgreSQL server for the tests that use one (tests/support/postgres_server.hpp): the
# `postgres` fixture starts it once per ctest run, in a folder named after this build tree, and
# stops it at the end. A machine without the server still runs the fixture (the tests then skip,
# or fail under ATTRACTOR_REQUIRE_POSTGRES=1).
string(MD5 ATTRACTOR_BUILD_HASH "${PROJECT_BINARY_DIR}")
string(SUBSTRING "${ATTRACTOR_BUILD_HASH}" 0 10 ATTRACTOR_BUILD_HASH)
set(ATTRACTOR_TEST_POSTGRES_DIR "/tmp/attractor-pg-ctest-${ATTRACTOR_BUILD_HASH}")
set(ATTRACTOR_POSTGRES_SCRIPT "${CMAKE_CURRENT_SOURCE_DIR}/support/postgres_server.sh")
add_test(NAME postgres_start
         COMMAND sh -c "\"$0\" start \"$1\" || [ $? -eq 77 ]"
                 ${ATTRACTOR_POSTGRES_SCRIPT} ${ATTRACTOR_TEST_POSTGRES_DIR})
set_tests_properties(postgres_start PROPERTIES FIXTURES_SETUP postgres TIMEOUT 120)
add_test(NAME postgres_stop COMMAND ${ATTRACTOR_POSTGRES_SCRIPT} stop ${ATTRACTOR_TEST_POSTGRES_DIR})
set_tests_properties(postgres_stop PROPERTIES FIXTURES_CLEANUP postgres TIMEOUT 120)

# One helper for every test executable: our warnings, gtest_main, discovery with a per-test timeout.
# POSTGRES: its tests use the `postgres` fixture's server.
function(attractor_add_test name)
  cmake_parse_arguments(ARG "POSTGRES" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE attractor::core GTest::gtest GTest::gtest_main ${ARG_LIBS})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/support
                             ${PROJECT_SOURCE_DIR}/core/model/src ${PROJECT_SOURCE_DIR}/core/learning/src
                             ${PROJECT_SOURCE_DIR}/core/plot/src ${PROJECT_SOURCE_DIR}/server/src
                             ${PROJECT_SOURCE_DIR}/server/src/store)
  target_compile_definitions(${name} PRIVATE
    ATTRACTOR_DEFAULT_DATASETS="${ATTRACTOR_DEFAULT_DATASETS}"
    ATTRACTOR_BINARY_DIR="${PROJECT_BINARY_DIR}"
    ATTRACTOR_POSTGRES_SERVER_SCRIPT="${ATTRACTOR_POSTGRES_SCRIPT}")
  attractor_set_warnings(${name})
  if(ARG_POSTGRES)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600
                         FIXTURES_REQUIRED postgres
                         ENVIRONMENT ATTRACTOR_TEST_POSTGRES=${ATTRACTOR_TEST_POSTGRES_DIR})
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
  endif()
endfunction()

# The test executables whose tests use the PostgreSQL server.
set(ATTRACTOR_POSTGRES_TESTS store_test retention_test fleet_test bench_json_test)

# Every tests/unit/<name>_test.cpp is one test executable.
file(GLOB ATTRACTOR_UNIT_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/*_test.cpp)
foreach(src ${ATTRACTOR_UNIT_TESTS})
  get_filename_component(name ${src} NAME_WE)
  set(postgres "")
  if(name IN_LIST ATTRACTOR_POSTGRES_TESTS)
    set(postgres POSTGRES)
  endif()
  attractor_add_test(${name} ${postgres} SOURCES ${src} LIBS rapidcheck nlohmann_json::nlohmann_json)
endforeach()

# Every unit test may use the daemon library, the DDS layer and the client library, and the
# loopback Cyclone configuration (tests/support/dds_env.hpp).
foreach(src ${ATTRACTOR_UNIT_TESTS})
  get_filename_component(name ${src} NAME_WE)
  target_link_libraries(${name} PRIVATE attractor::server attractor::dds attractor::client)
  target_compile_definitions(${name} PRIVATE
    ATTRACTOR_DDS_LOOPBACK_CONFIG="${PROJECT_SOURCE_DIR}/deploy/cyclonedds-loopback.xml"
    ATTRACTOR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endforeach()

# store_test turns a store back into an older schema with SQLite itself (the migration test).
find_package(SQLite3 REQUIRED)
target_link_libraries(store_test PRIVATE SQLite::SQLite3)
target_link_libraries(retention_test PRIVATE SQLite::SQLite3)
# bag_test writes bags from the published formats (tests/support/bag_writer.hpp).
find_package(ZLIB REQUIRED)
target_link_libraries(bag_test PRIVATE attractor::bag SQLite::SQLite3 PkgConfig::ZSTD PkgConfig::LZ4 ZLIB::ZLIB)

# Integration tests: every tests/integration/<name>_test.cpp runs real processes (attractord,
# attractorctl, the examples) over loopback DDS; it finds them through these definitions.
file(GLOB ATTRACTOR_INTEGRATION_TESTS CONFIGURE_DEPENDS
     ${CMAKE_CURRENT_SOURCE_DIR}/integration/*_test.cpp)
foreach(src ${ATTRACTOR_INTEGRATION_TESTS})
  get_filename_component(name ${src} NAME_WE)
  set(postgres "")
  if(name IN_LIST ATTRACTOR_POSTGRES_TESTS)
    set(postgres POSTGRES)
  endif()
  attractor_add_test(${name} ${postgres} SOURCES ${src}
                     LIBS attractor::server attractor::dds attractor::client
                          nlohmann_json::nlohmann_json)
  target_compile_definitions(${name} PRIVATE
    ATTRACTOR_DDS_LOOPBACK_CONFIG="${PROJECT_SOURCE_DIR}/deploy/cyclonedds-loopback.xml"
    ATTRACTORD_PATH="$<TARGET_FILE:attractord>"
    ATTRACTORCTL_PATH="$<TARGET_FILE:attractorctl>"
    ATTRACTOR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_dependencies(${name} attractord attractorctl)
  foreach(example robot controller minimal_controller ros2_bridge)
    if(TARGET attractor_${example})
      string(TOUPPER ${example} upper)
      target_compile_definitions(${name} PRIVATE
        ATTRACTOR_${upper}_PATH="$<TARGET_FILE:attractor_${example}>")
      add_dependencies(${name} attractor_${example})
    endif()
  endforeach()
endforeach()

# offline_cli_test writes ROS 2 bags for attractorctl to read (tests/support/bag_writer.hpp).
target_link_libraries(offline_cli_test PRIVATE SQLite::SQLite3 PkgConfig::ZSTD PkgConfig::LZ4
                      ZLIB::ZLIB)

# security_probe: one raw DDS attempt under the identity CYCLONEDDS_URI gives it (what an
# attacker's publisher would do); security_test runs it beside real daemons and clients.
add_executable(security_probe support/security_probe.cpp)
target_link_libraries(security_probe PRIVATE attractor::dds attractor::core
                      nlohmann_json::nlohmann_json)
target_include_directories(security_probe PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/support)
target_compile_definitions(security_probe PRIVATE
  ATTRACTOR_DDS_LOOPBACK_CONFIG="${PROJECT_SOURCE_DIR}/deploy/cyclonedds-loopback.xml"
  ATTRACTORD_PATH="$<TARGET_FILE:attractord>")
attractor_set_warnings(security_probe)
if(TARGET security_test)
  target_compile_definitions(security_test PRIVATE
    ATTRACTOR_SECURITY_PROBE_PATH="$<TARGET_FILE:security_probe>"
    ATTRACTOR_MAKE_IDENTITIES="${PROJECT_SOURCE_DIR}/deploy/security/make-identities.sh")
  add_dependencies(security_test security_probe)
endif()

# bench_json_test runs the evaluation and benchmark programs (when they are built) and checks
# their --json documents against schema/attractor-bench.v1.schema.json.
if(TARGET bench_json_test)
  set(ATTRACTOR_JSON_BENCHES lasa_eval incremental_eval cluster_eval resemblance_eval daemon_bench
      retention_bench)
  set(ATTRACTOR_ALL_BENCHES_BUILT TRUE)
  foreach(bench ${ATTRACTOR_JSON_BENCHES})
    if(NOT TARGET ${bench})
      set(ATTRACTOR_ALL_BENCHES_BUILT FALSE)
    endif()
  endforeach()
  if(ATTRACTOR_ALL_BENCHES_BUILT)
    foreach(bench ${ATTRACTOR_JSON_BENCHES})
      string(TOUPPER ${bench} upper)
      target_compile_definitions(bench_json_test PRIVATE
        ATTRACTOR_${upper}_PATH="$<TARGET_FILE:${bench}>")
      add_dependencies(bench_json_test ${bench})
    endforeach()
  else()
    target_compile_definitions(bench_json_test PRIVATE ATTRACTOR_NO_BENCHMARKS=1)
  endif()
endif()

# The robot side links no learning code (README, Layout): the example robot and controllers
# name no Ipopt, MUMPS or Cairo library, and hold none of the learning library's functions.
foreach(program attractor_minimal_controller attractor_controller attractor_robot)
  add_test(NAME RobotSide.${program}LinksNoLearningCode
           COMMAND sh -c "libs=$(ldd \"$0\" | grep -E 'ipopt|mumps|cairo'); \
syms=$(nm -C \"$0\" | grep -E 'attractor::core::(FitModel|OptimizeLpvDs|FitPcgmm|Cluster)\\('); \
if [ -n \"$libs$syms\" ]; then echo \"$0 links learning code: $libs $syms\"; exit 1; fi; \
echo \"$0: no learning code\"" $<TARGET_FILE:${program}>)
endforeach()
