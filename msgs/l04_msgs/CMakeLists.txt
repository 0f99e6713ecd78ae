cmake_minimum_required(VERSION 3.8)
project(l04_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/MotorState.msg"
  "msg/MotorCommand.msg"
  "msg/JointTargets.msg"
  "msg/GaitState.msg"
  "msg/PolicyAction.msg"
  "msg/JointEfforts.msg"
  "msg/ControlMode.msg"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
