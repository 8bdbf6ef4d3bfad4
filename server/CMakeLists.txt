# attractor_server: the daemon's library (config, store, ingest, learning, publishing, admin,
# status) and attractord, its thin main. SQLite, libpq and yaml-cpp stay behind .cpp files: the public
# headers include only the STL, the core's model and learning libraries and attractor::dds.
find_package(SQLite3 REQUIRED)
find_package(PostgreSQL REQUIRED)
find_package(yaml-cpp REQUIRED)

# src/ holds the daemon's parts; src/store/ the store: its parts (batches, model versions, leases),
# the SQL both engines run, and each engine with its schema and setup beside it.
file(GLOB ATTRACTOR_SERVER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/src/store/*.cpp)

add_library(attractor_server ${ATTRACTOR_SERVER_SOURCES})
add_library(attractor::server ALIAS attractor_server)
target_include_directories(attractor_server
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src ${CMAKE_CURRENT_SOURCE_DIR}/src/store)
target_link_libraries(attractor_server
  PUBLIC attractor::learning attractor::dds
  PRIVATE SQLite::SQLite3 PostgreSQL::PostgreSQL yaml-cpp nlohmann_json::nlohmann_json spdlog::spdlog Threads::Threads)
attractor_set_warnings(attractor_server)

add_executable(attractord app/attractord.cpp)
target_link_libraries(attractord PRIVATE attractor::server CLI11::CLI11 spdlog::spdlog
                      Threads::Threads)
attractor_set_warnings(attractord)

# daemon_bench: latency and throughput of attractord as a process over loopback DDS.
get_filename_component(ATTRACTOR_BENCH_DATASETS "${PROJECT_SOURCE_DIR}/../shared/datasets" ABSOLUTE)
add_executable(daemon_bench bench/daemon_bench.cpp)
target_include_directories(daemon_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
target_link_libraries(daemon_bench PRIVATE attractor::server attractor::core attractor::dds CLI11::CLI11
                      nlohmann_json::nlohmann_json)
target_compile_definitions(daemon_bench PRIVATE
  ATTRACTORD_PATH="$<TARGET_FILE:attractord>"
  ATTRACTOR_DEFAULT_DATASETS="${ATTRACTOR_BENCH_DATASETS}"
  ATTRACTOR_DDS_LOOPBACK_CONFIG="${PROJECT_SOURCE_DIR}/deploy/cyclonedds-loopback.xml"
  ATTRACTOR_MAKE_IDENTITIES="${PROJECT_SOURCE_DIR}/deploy/security/make-identities.sh"
  ATTRACTOR_POSTGRES_SERVER_SCRIPT="${PROJECT_SOURCE_DIR}/tests/support/postgres_server.sh")
add_dependencies(daemon_bench attractord)
attractor_set_warnings(daemon_bench)

# retention_bench: the soak benchmark of retention (the store's size over a simulated month).
add_executable(retention_bench bench/retention_bench.cpp)
target_link_libraries(retention_bench PRIVATE attractor::server attractor::core CLI11::CLI11
                      nlohmann_json::nlohmann_json)
attractor_set_warnings(retention_bench)

