# The client side: attractor_client (robot-side library: model subscriber and evaluator, batch
# publisher with its outbox, admin client; on the model library and the DDS layer only, no
# learning code), the examples (a simulated robot and controllers, which link only it) and
# attractorctl, the operator's command line (everything).
file(GLOB ATTRACTOR_CLIENT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(attractor_client ${ATTRACTOR_CLIENT_SOURCES})
add_library(attractor::client ALIAS attractor_client)
target_include_directories(attractor_client
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(attractor_client PUBLIC attractor::model attractor::dds nlohmann_json::nlohmann_json
                      PRIVATE spdlog::spdlog Threads::Threads)
# Position-independent: the Python extension module links it.
set_target_properties(attractor_client PROPERTIES POSITION_INDEPENDENT_CODE ON)
attractor_set_warnings(attractor_client)

file(GLOB ATTRACTORCTL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/ctl/*.cpp)
add_executable(attractorctl ${ATTRACTORCTL_SOURCES})
target_link_libraries(attractorctl PRIVATE attractor::core attractor::client CLI11::CLI11
                      nlohmann_json::nlohmann_json spdlog::spdlog)
attractor_set_warnings(attractorctl)

# Examples: every client/examples/<name>.cpp is the program attractor_<name>.
file(GLOB ATTRACTOR_EXAMPLES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/examples/*.cpp)
foreach(source ${ATTRACTOR_EXAMPLES})
  get_filename_component(name ${source} NAME_WE)
  add_executable(attractor_${name} ${source})
  target_link_libraries(attractor_${name} PRIVATE attractor::client CLI11::CLI11
                        nlohmann_json::nlohmann_json spdlog::spdlog)
  attractor_set_warnings(attractor_${name})
endforeach()
# The simulated robot also reads ROS 2 bags (attractor_bag: on the model library, no learning).
target_link_libraries(attractor_robot PRIVATE attractor::bag)
