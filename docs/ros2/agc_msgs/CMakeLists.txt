cmake_minimum_required(VERSION 3.8)
project(agc_msgs)
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Telemetry.msg"
  "msg/Formation.msg"
  "msg/Distances.msg"
  "msg/Block.msg"
  "msg/Blocks.msg"
  "msg/RadioFrame.msg"
  "msg/Mavlink.msg"
  "msg/Event.msg"
  DEPENDENCIES std_msgs
)
ament_package()
