cmake_minimum_required(VERSION 3.8)
project(tyre_wave_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ComplexSpectrum.msg"
  "msg/DisplacementSpectrum.msg"
  "msg/HubForceSpectrum.msg"
  "msg/DisplacementSamples.msg"
  "msg/DisplacementPsd.msg"
  "msg/HubForcePsd.msg"
  "srv/GetDynamicStiffness.srv"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
