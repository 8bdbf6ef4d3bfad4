# attractor_plot: model and clustering figures (PNG, SVG) through Cairo. On the learning library
# (reproductions); Cairo stays private.
file(GLOB ATTRACTOR_PLOT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(attractor_plot ${ATTRACTOR_PLOT_SOURCES})
add_library(attractor::plot ALIAS attractor_plot)
target_include_directories(attractor_plot
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(attractor_plot PUBLIC attractor::learning PRIVATE PkgConfig::CAIRO)
set_target_properties(attractor_plot PROPERTIES POSITION_INDEPENDENT_CODE ON)
attractor_set_warnings(attractor_plot)
