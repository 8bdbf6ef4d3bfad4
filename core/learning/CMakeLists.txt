# attractor_learning: PC-GMM (and the EM and CRP baselines), the LPV-DS solvers through Ipopt,
# incremental learning and its learner-state files, metrics, the fit pipeline. On the model
# library; Ipopt, nanoflann and Protobuf stay private.
file(GLOB ATTRACTOR_LEARNING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(attractor_learning ${ATTRACTOR_LEARNING_SOURCES})
add_library(attractor::learning ALIAS attractor_learning)
target_include_directories(attractor_learning
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  # The model library's file helpers (file_io_internal.hpp), shared by the learner-state files.
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src ${CMAKE_CURRENT_SOURCE_DIR}/../model/src)
target_link_libraries(attractor_learning
  PUBLIC attractor::model
  PRIVATE attractor_proto PkgConfig::IPOPT nanoflann::nanoflann spdlog::spdlog Threads::Threads)
set_target_properties(attractor_learning PROPERTIES POSITION_INDEPENDENT_CODE ON)
attractor_set_warnings(attractor_learning)
