# attractor_model: what a robot needs of a model, and what it sends. Eigen, Protobuf and Highway
# (the evaluator's SIMD kernels) only.
file(GLOB ATTRACTOR_MODEL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)

# The generated Protobuf code lives in its own library so our warning flags do not apply to it.
# APPEND_PATH makes model/proto the import root: attractor.proto generates attractor.pb.h
# (include "attractor.pb.h"). The learning library uses its learner-state messages; the daemon's
# store may link it too.
add_library(attractor_proto STATIC ${CMAKE_CURRENT_SOURCE_DIR}/proto/attractor.proto)
set_target_properties(attractor_proto PROPERTIES POSITION_INDEPENDENT_CODE ON)
protobuf_generate(TARGET attractor_proto APPEND_PATH PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR}/proto)
# SYSTEM: warnings in generated headers must not fail our -Werror builds.
target_include_directories(attractor_proto SYSTEM PUBLIC ${CMAKE_CURRENT_BINARY_DIR}/proto)
target_link_libraries(attractor_proto PUBLIC protobuf::libprotobuf)

add_library(attractor_model ${ATTRACTOR_MODEL_SOURCES})
add_library(attractor::model ALIAS attractor_model)
target_include_directories(attractor_model
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(attractor_model PUBLIC Eigen3::Eigen PRIVATE attractor_proto hwy::hwy)
target_compile_features(attractor_model PUBLIC cxx_std_20)
set_target_properties(attractor_model PROPERTIES POSITION_INDEPENDENT_CODE ON)
attractor_set_warnings(attractor_model)
