cmake_minimum_required(VERSION 3.8)
project(tyre_wave_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

# The pip venv of tools/setup_env.sh (Python only) needs the C type supports and the Python bindings, not
# the C++ ones; OFF (every generator, as on any Jazzy install) unless set.
option(TYRE_WAVE_INTERFACES_C_ONLY "Generate only the C and Python code (rclpy), no C++ type supports" OFF)
if(TYRE_WAVE_INTERFACES_C_ONLY)
  list(FILTER AMENT_EXTENSIONS_rosidl_generate_idl_interfaces EXCLUDE REGEX "^rosidl_(generator|typesupport)(_introspection|_fastrtps)?_cpp:")
  message(STATUS "TYRE_WAVE_INTERFACES_C_ONLY: generators ${AMENT_EXTENSIONS_rosidl_generate_idl_interfaces}")
endif()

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
