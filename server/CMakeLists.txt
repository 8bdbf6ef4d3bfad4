# attractor_server: the daemon's library (the embedded store now; the daemon itself later).
# SQLite stays behind .cpp files: the public headers include only the STL and attractor::core.
find_package(SQLite3 REQUIRED)

file(GLOB ATTRACTOR_SERVER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)

add_library(attractor_server ${ATTRACTOR_SERVER_SOURCES})
add_library(attractor::server ALIAS attractor_server)
target_include_directories(attractor_server
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(attractor_server
  PUBLIC attractor::core
  PRIVATE SQLite::SQLite3 Threads::Threads)
attractor_set_warnings(attractor_server)
