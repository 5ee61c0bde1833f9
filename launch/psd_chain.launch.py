"""Launch the PSD chain per wheel: samples -> spectrum_estimator_node -> tyre_wave_node.

    ros2 launch tyre_wave_ros psd_chain.launch.py \
        estimator_params:=/path/estimator.yaml front_left_params:=/path/fl.yaml

In each wheel's namespace (front_left, front_right, rear_left, rear_right) a
``spectrum_estimator_node`` turns ``contact_patch/displacement_samples``
(DisplacementSamples) into ``contact_patch/displacement_psd`` and
``contact_patch/displacement_spectrum``, and a ``tyre_wave_node`` answers them
on ``hub/force_psd`` (HubForcePsd) and ``hub/force_spectrum``.  The estimators
share ``estimator_params`` (default: the package's
config/estimator/spectrum_estimator.yaml, keyed ``/**/spectrum_estimator_node``); each
tyre node has its wheel's file (default config/<wheel>.yaml). A missing or
unreadable file stops the launch before any node starts, naming the file
(launch_ros alone would only warn and start that node on its defaults).

Where launch is not available (PyPI installs), docs/signal.md ("The chain
without ros2 launch") gives the same nodes as plain commands, which the tests
compare with this file (test/test_psd_launch.py).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription
from tyre_wave_ros.ros.launch_arguments import LaunchArgumentError, params_file  # noqa: F401 - raised, and for tests

WHEELS = ('front_left', 'front_right', 'rear_left', 'rear_right')


def _chain(context, *args, **kwargs):
    """Check every params file, then return the nodes (nothing starts if one file is missing)."""
    estimator = params_file('estimator_params', LaunchConfiguration('estimator_params').perform(context),
                            'every estimator would run on its defaults')
    files = {wheel: params_file(f'{wheel}_params', LaunchConfiguration(f'{wheel}_params').perform(context),
                                f'the {wheel} wheel would run the default tyre') for wheel in WHEELS}
    actions = []
    for wheel in WHEELS:
        actions.append(Node(
            package='tyre_wave_ros', executable='spectrum_estimator_node', name='spectrum_estimator_node',
            namespace=wheel, parameters=[estimator], output='screen', emulate_tty=True))
        actions.append(Node(
            package='tyre_wave_ros', executable='tyre_wave_node', name='tyre_wave_node', namespace=wheel,
            parameters=[files[wheel]], output='screen', emulate_tty=True))
    return actions


def generate_launch_description():
    """Return the per-wheel estimator + tyre node launch description."""
    config_dir = os.path.join(get_package_share_directory('tyre_wave_ros'), 'config')
    actions = [DeclareLaunchArgument(
        'estimator_params', default_value=os.path.join(config_dir, 'estimator', 'spectrum_estimator.yaml'),
        description='spectrum_estimator_node settings (ROS 2 params YAML) for every wheel')]
    for wheel in WHEELS:
        actions.append(DeclareLaunchArgument(
            f'{wheel}_params', default_value=os.path.join(config_dir, f'{wheel}.yaml'),
            description=f'Tyre parameter file (ROS 2 params YAML) of the {wheel} wheel'))
    return LaunchDescription([*actions, OpaqueFunction(function=_chain)])
