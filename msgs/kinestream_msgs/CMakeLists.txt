cmake_minimum_required(VERSION 3.16)
project(kinestream_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/MarkerFrame.msg"
  "msg/ForcePlate.msg"
  "msg/ForcePlateFrame.msg"
  "msg/AnalogFrame.msg"
  "msg/ReplayStatus.msg"
  "msg/JointKinematics.msg"
  "msg/MuscleForces.msg"
  "msg/RideSafety.msg"
  "msg/CaptureEvent.msg"
  "msg/RotationFrame.msg"
  "srv/Seek.srv"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
