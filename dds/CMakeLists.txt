# attractor_dds: the one thin RAII layer over Cyclone DDS's C API (entities, waitsets, error
# mapping) and the wire table (topic names, QoS profiles). Used by the daemon and the clients.
find_package(CycloneDDS 0.10 REQUIRED)  # imported targets are directory-scoped
find_package(OpenSSL REQUIRED)  # credentials checked before Cyclone uses them (security.cpp)
find_package(tinyxml2 REQUIRED)  # the Cyclone configuration read as XML (security.cpp)
add_library(attractor_dds src/error.cpp src/qos.cpp src/entity.cpp src/waitset.cpp src/convert.cpp
  src/admin_verbs.cpp
  src/security.cpp src/ros2.cpp)
add_library(attractor::dds ALIAS attractor_dds)
target_include_directories(attractor_dds PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(attractor_dds PUBLIC attractor::idl attractor::model CycloneDDS::ddsc
  PRIVATE OpenSSL::Crypto tinyxml2::tinyxml2)
target_compile_features(attractor_dds PUBLIC cxx_std_20)
set_target_properties(attractor_dds PROPERTIES POSITION_INDEPENDENT_CODE ON)
attractor_set_warnings(attractor_dds)
