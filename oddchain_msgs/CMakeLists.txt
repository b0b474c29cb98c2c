cmake_minimum_required(VERSION 3.16)
project(oddchain_msgs)

find_package(ament_cmake REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(rosidl_default_generators REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/EncoderReading.msg"
  "msg/VertexAngle.msg"
  "msg/TorqueCommand.msg"
  "msg/ChainState.msg"
  "msg/TrackedMarkers.msg"
  "msg/RunEvent.msg"
  "msg/RecorderProgress.msg"
  "srv/Kick.srv"
  DEPENDENCIES builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
