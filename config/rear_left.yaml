# The rear_left wheel of a four-wheel stack (README, "Several wheels without ros2 launch";
# launch/four_wheels.launch.py rear_left_params:=...): the measured tyre of
# config/default_tyre.yaml at this wheel's inflation pressure. Every parameter
# not listed here takes its default (the measured tyre, docs/parameters.md).
tyre_wave_node:
  ros__parameters:
    tyre_name: "rear_left wheel, measured tyre at 2.0 bar"
    pressure_pa: 2.0e5
