# attractor_msgs for a colcon workspace (ROS 2): copy or link this folder into the workspace's
# src/ and `colcon build --packages-select attractor_msgs`; then LpvDsModel is usable from rclcpp
# and rclpy. Attractor itself does not build this file (it speaks the same type on DDS directly,
# idl/ros2.idl).
cmake_minimum_required(VERSION 3.8)
project(attractor_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/LpvDsModel.msg"
  DEPENDENCIES std_msgs)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
