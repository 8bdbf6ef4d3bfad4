# attractor_bag: demonstrations from ROS 2 bags (rosbag2's sqlite3 and MCAP storage, MCAP chunks
# uncompressed, zstd or lz4; messages decoded from CDR) with a smoothing differentiator for the
# velocities. On the model library; SQLite, zstd, lz4 and yaml-cpp stay behind the .cpp files.
# Linked by attractorctl, attractor_robot and the Python package, never by the robot-side library.
find_package(SQLite3 REQUIRED)
find_package(yaml-cpp REQUIRED)
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET GLOBAL libzstd)
pkg_check_modules(LZ4 REQUIRED IMPORTED_TARGET GLOBAL liblz4)
find_package(ZLIB REQUIRED)  # CRC-32 of MCAP chunks

file(GLOB ATTRACTOR_BAG_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(attractor_bag ${ATTRACTOR_BAG_SOURCES})
add_library(attractor::bag ALIAS attractor_bag)
target_include_directories(attractor_bag
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(attractor_bag PUBLIC attractor::model
                      PRIVATE SQLite::SQLite3 yaml-cpp PkgConfig::ZSTD PkgConfig::LZ4 ZLIB::ZLIB)
set_target_properties(attractor_bag PROPERTIES POSITION_INDEPENDENT_CODE ON)
attractor_set_warnings(attractor_bag)
