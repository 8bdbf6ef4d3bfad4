# attractorctl: the command-line tool (offline learning now; the admin CLI of the daemon later).
file(GLOB ATTRACTORCTL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/ctl/*.cpp)
add_executable(attractorctl ${ATTRACTORCTL_SOURCES})
target_link_libraries(attractorctl PRIVATE attractor::core CLI11::CLI11 nlohmann_json::nlohmann_json
                      spdlog::spdlog)
attractor_set_warnings(attractorctl)
