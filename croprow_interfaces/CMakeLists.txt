cmake_minimum_required(VERSION 3.16)
project(croprow_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/RowCurve.msg"
  "msg/RowEnd.msg"
  "msg/CropRowLine.msg"
  "msg/MissionState.msg"
  "action/FollowRow.action"
  DEPENDENCIES std_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
