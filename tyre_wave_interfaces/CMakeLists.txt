cmake_minimum_required(VERSION 3.8)
project(tyre_wave_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

# The pip venv of tools/setup_env.sh (Python only) needs the C type supports and the Python bindings, not
# the C++ ones; OFF (every generator, as on any Jazzy install) unless set, with -D or, where the command
# line is not ours (the README's colcon line in test/test_colcon.py), the environment variable of that name.
if(DEFINED ENV{TYRE_WAVE_INTERFACES_C_ONLY})
  set(_tyre_wave_c_only_default "$ENV{TYRE_WAVE_INTERFACES_C_ONLY}")
else()
  set(_tyre_wave_c_only_default OFF)
endif()
option(TYRE_WAVE_INTERFACES_C_ONLY "Generate only the C and Python code (rclpy), no C++ type supports"
       ${_tyre_wave_c_only_default})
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
  "msg/HubForceSamples.msg"
  "srv/GetDynamicStiffness.srv"
  DEPENDENCIES std_msgs
)

# The venv build compiles the generated sources of the two largest targets in one translation unit each
# (the same code; the build of the pip venv is part of every fresh `make test`).
if(TYRE_WAVE_INTERFACES_C_ONLY)
  set_target_properties(${PROJECT_NAME}__rosidl_typesupport_fastrtps_c ${PROJECT_NAME}__rosidl_generator_py
                        PROPERTIES UNITY_BUILD ON)
endif()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
