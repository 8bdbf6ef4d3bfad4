# attractor_report: the JSON reports of the offline verbs (fit, cluster, update, eval) and the
# evaluation of a model on data, shared by attractorctl's --json output and the Python package so
# that both say the same thing with the same keys. On the learning library and nlohmann_json.
file(GLOB ATTRACTOR_REPORT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(attractor_report ${ATTRACTOR_REPORT_SOURCES})
add_library(attractor::report ALIAS attractor_report)
target_include_directories(attractor_report
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(attractor_report PUBLIC attractor::learning nlohmann_json::nlohmann_json)
set_target_properties(attractor_report PROPERTIES POSITION_INDEPENDENT_CODE ON)
attractor_set_warnings(attractor_report)
