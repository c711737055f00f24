# tf2_msgs/TFMessage alone, for the PyPI set-up (PyPI has no ros-jazzy-tf2-msgs): the sensor monitor
# publishes the rig's camera poses on /tf_static with it. ROS installs have the real package
# (geometry2), so colcon skips this folder (COLCON_IGNORE). The definition is the one line of
# Jazzy's, so the type hash (RIHS01) is Jazzy's too and other ROS tools read the messages.
cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
