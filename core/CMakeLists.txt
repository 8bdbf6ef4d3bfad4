# The core, as four libraries by audience, each in its own folder (include/ is its API, src/
# the rest), the arrows pointing from the heavier to the lighter:
#   model/     attractor_model    the model and its evaluator, model and batch files, the
#                                 demonstrations (what a robot sends) and the stability check:
#                                 Eigen and Protobuf. A controller links this and nothing else.
#   learning/  attractor_learning PC-GMM and the baselines, the Ipopt solvers, incremental
#                                 learning, metrics and the fit pipeline: on model, with Ipopt.
#   plot/      attractor_plot     the figures: on learning, with Cairo.
#   report/    attractor_report   the JSON reports of fit, cluster, update and eval, shared by
#                                 attractorctl and the Python package: on learning.
#   bag/       attractor_bag      demonstrations from ROS 2 bags (sqlite3, MCAP; CDR messages)
#                                 and the smoothing differentiator: on model.
# attractor::core links all four, for programs that do everything (attractorctl, benchmarks).
# Every library's public headers include only Eigen and the STL: Ipopt, Protobuf and Cairo
# stay behind .cpp files. The three share the namespace attractor::core.
add_subdirectory(model)
add_subdirectory(learning)
add_subdirectory(plot)
add_subdirectory(report)
add_subdirectory(bag)

add_library(attractor_core INTERFACE)
add_library(attractor::core ALIAS attractor_core)
target_link_libraries(attractor_core INTERFACE attractor::model attractor::learning
                      attractor::plot attractor::report attractor::bag)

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
    target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/learning/src
                               ${CMAKE_CURRENT_SOURCE_DIR}/model/src)
    target_compile_definitions(${name} PRIVATE
                               ATTRACTOR_DEFAULT_DATASETS="${ATTRACTOR_BENCH_DATASETS}")
    attractor_set_warnings(${name})
  endforeach()
endif()
