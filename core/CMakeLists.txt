# attractor_core: learning and evaluation. No DDS, no I/O beyond files.
# Ipopt, Protobuf and Cairo stay behind .cpp files: the public headers include only Eigen and the STL.
file(GLOB ATTRACTOR_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
file(GLOB ATTRACTOR_CORE_PROTOS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/proto/*.proto)

add_library(attractor_core ${ATTRACTOR_CORE_SOURCES})
add_library(attractor::core ALIAS attractor_core)
target_include_directories(attractor_core
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(attractor_core
  PUBLIC Eigen3::Eigen
  PRIVATE nanoflann::nanoflann spdlog::spdlog Threads::Threads)
attractor_set_warnings(attractor_core)

if(ATTRACTOR_CORE_PROTOS)
  # Generated Protobuf code lives in its own library so our warning flags do not apply to it.
  # APPEND_PATH makes core/proto the import root: attractor.proto generates attractor.pb.h
  # (include "attractor.pb.h"), and other .proto files import it as "attractor.proto".
  # Other targets (the daemon's store) may link attractor_core_proto to use the messages.
  add_library(attractor_core_proto STATIC ${ATTRACTOR_CORE_PROTOS})
  set_target_properties(attractor_core_proto PROPERTIES POSITION_INDEPENDENT_CODE ON)
  protobuf_generate(TARGET attractor_core_proto
                    APPEND_PATH
                    PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR}/proto)
  # SYSTEM: warnings in generated headers must not fail our -Werror builds.
  target_include_directories(attractor_core_proto SYSTEM PUBLIC ${CMAKE_CURRENT_BINARY_DIR}/proto)
  target_link_libraries(attractor_core_proto PUBLIC protobuf::libprotobuf)
  target_link_libraries(attractor_core PRIVATE attractor_core_proto)
endif()

target_link_libraries(attractor_core PRIVATE PkgConfig::IPOPT PkgConfig::CAIRO)

if(ATTRACTOR_BUILD_BENCHMARKS)
  # Benchmark programs (Google Benchmark or plain bench binaries), beside the code they measure.
  find_package(benchmark REQUIRED)
  get_filename_component(ATTRACTOR_BENCH_DATASETS "${PROJECT_SOURCE_DIR}/../shared/datasets" ABSOLUTE)
  file(GLOB ATTRACTOR_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench/*.cpp)
  foreach(src ${ATTRACTOR_BENCH_SOURCES})
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE attractor::core benchmark::benchmark
                          nlohmann_json::nlohmann_json)
    target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
    target_compile_definitions(${name} PRIVATE
                               ATTRACTOR_DEFAULT_DATASETS="${ATTRACTOR_BENCH_DATASETS}")
    attractor_set_warnings(${name})
  endforeach()
endif()
