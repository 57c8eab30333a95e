cmake_minimum_required(VERSION 3.16)
project(hopper_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ActuatorCommand.msg"
  "msg/ApexRegulation.msg"
  "msg/Hop.msg"
  "msg/HopEvent.msg"
  "msg/HopState.msg"
  "msg/HopperParameters.msg"
  "msg/PoincareReport.msg"
  "srv/LoadTrajectory.srv"
  "srv/Perturb.srv"
  "srv/ResetSimulation.srv"
  DEPENDENCIES std_msgs builtin_interfaces
)

# No ament_lint_auto here: the PyPI wheels lack ament_cppcheck, and this package has no code.
ament_export_dependencies(rosidl_default_runtime)
ament_package()
