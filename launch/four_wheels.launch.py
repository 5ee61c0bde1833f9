"""Launch one tyre_wave_node per wheel, each in its own namespace with its own params file.

    ros2 launch tyre_wave_ros four_wheels.launch.py \
        front_left_params:=/path/fl.yaml rear_right_params:=/path/rr.yaml

Each wheel defaults to the package's config/<wheel>.yaml (the measured tyre at that
wheel's pressure).  A wheel's file
may be keyed "tyre_wave_node:" (the node reads such a block in any namespace),
"/**:" or "/<wheel>/tyre_wave_node:".  The nodes then offer
/<wheel>/get_dynamic_stiffness, /<wheel>/contact_patch/displacement_spectrum
and /<wheel>/hub/force_spectrum, and report on /diagnostics.

This needs ROS 2 launch (a normal Jazzy install); where launch is not
available, start the same four nodes with the plain commands of docs/node.md
and the README ("Several wheels without ros2 launch"), which the tests run
(test/test_launch.py, which also checks this file without launch installed).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

WHEELS = ('front_left', 'front_right', 'rear_left', 'rear_right')


def generate_launch_description():
    """Return the four-wheel launch description."""
    config_dir = os.path.join(get_package_share_directory('tyre_wave_ros'), 'config')
    actions = []
    for wheel in WHEELS:
        argument = f'{wheel}_params'
        actions.append(DeclareLaunchArgument(
            argument, default_value=os.path.join(config_dir, f'{wheel}.yaml'),
            description=f'Tyre parameter file (ROS 2 params YAML) of the {wheel} wheel'))
        actions.append(Node(
            package='tyre_wave_ros', executable='tyre_wave_node', name='tyre_wave_node', namespace=wheel,
            parameters=[LaunchConfiguration(argument)], output='screen', emulate_tty=True))
    return LaunchDescription(actions)
