cmake_minimum_required(VERSION 3.16)
project(surround_reid_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

set(msg_files
  "msg/PixelBox.msg"
  "msg/WheelKeypoint.msg"
  "msg/Detection.msg"
  "msg/DetectionArray.msg"
  "msg/Tracklet.msg"
  "msg/TrackletArray.msg"
  "msg/GlobalTrack.msg"
  "msg/GlobalTrackArray.msg"
  "msg/GroundTruthObject.msg"
  "msg/GroundTruthArray.msg"
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${msg_files}
  DEPENDENCIES std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
