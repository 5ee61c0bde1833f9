"""Launch the PSD chain per wheel: samples -> spectrum_estimator_node -> tyre_wave_node.

    ros2 launch tyre_wave_ros psd_chain.launch.py \
        estimator_params:=/path/estimator.yaml front_left_params:=/path/fl.yaml \
        namespace:=/vehicle1 use_sim_time:=true log_level:=debug shutdown_on_error:=true

In each wheel's namespace (``<namespace>/front_left``, ... ``/rear_right``) a
``spectrum_estimator_node`` turns ``contact_patch/displacement_samples``
(DisplacementSamples) into ``contact_patch/displacement_psd`` and
``contact_patch/displacement_spectrum``, and a ``tyre_wave_node`` answers them
on ``hub/force_psd`` (HubForcePsd) and ``hub/force_spectrum``.

Arguments (``--show-args`` lists them): ``estimator_params``, shared by the
estimators (default: the package's config/estimator/spectrum_estimator.yaml, keyed
``/**/spectrum_estimator_node``), and the arguments of four_wheels.launch.py with
the same meaning: ``<wheel>_params`` (default config/<wheel>.yaml), ``namespace``,
``use_sim_time``, ``log_level`` (each node's own logger only) and
``shutdown_on_error`` (a node exiting with an error ends the launch, exit code 1).
Every argument is checked before any node starts: a missing or unreadable file
(launch_ros alone would only warn and start that node on its defaults), a bad
value or a name this file does not declare stops the launch, naming it.

Without ros2 launch, docs/signal.md ("The chain without ros2 launch") gives the
same nodes as plain commands, which test/ros/test_psd_launch.py compares with
this file.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, OpaqueFunction, RegisterEventHandler, Shutdown
from launch.event_handlers import OnProcessExit
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription
from tyre_wave_ros.ros import launch_arguments as checks
from tyre_wave_ros.ros.launch_arguments import LaunchArgumentError, LaunchFailedError  # noqa: F401 - for tests

WHEELS = ('front_left', 'front_right', 'rear_left', 'rear_right')
EXECUTABLES = ('spectrum_estimator_node', 'tyre_wave_node')
LAUNCH_FILE = 'psd_chain.launch.py'


def _value(context, name):
    return LaunchConfiguration(name).perform(context)


def _arguments(config_dir):
    estimator = checks.ArgumentSpec(
        'estimator_params', os.path.join(config_dir, 'estimator', 'spectrum_estimator.yaml'),
        'spectrum_estimator_node settings (ROS 2 params YAML) for every wheel')
    return [estimator, *checks.common_arguments(WHEELS, config_dir)]


def _on_exit(wheel, executable):
    def on_exit(event, context):
        if getattr(context, 'is_shutdown', False):      # already ending (Ctrl-C, or another node failed first)
            return None
        if event.returncode not in (0, None) and checks.flag('shutdown_on_error', _value(context, 'shutdown_on_error')):
            reason = f'{wheel} {executable} exited with code {event.returncode}'
            # The Shutdown ends the launch; the failure after it makes ros2 launch exit 1 instead of 0.
            return [Shutdown(reason=reason), OpaqueFunction(
                function=lambda _context: checks.wheel_failed(wheel, executable, event.returncode))]
        return None
    return on_exit


def _chain(context, *args, **kwargs):
    """Check every argument, then return the nodes (nothing starts if one argument is bad)."""
    settings = checks.checked_settings(context.launch_configurations, lambda name: _value(context, name),
                                       [spec.name for spec in _arguments('')], WHEELS, LAUNCH_FILE,
                                       [('estimator_params', 'every estimator would run on its defaults')])
    level, use_sim_time, prefix = settings.log_level, settings.use_sim_time, settings.namespace
    estimator = settings.params_files['estimator_params']
    actions = []
    for wheel in WHEELS:
        for executable in EXECUTABLES:
            params = estimator if executable == 'spectrum_estimator_node' else settings.params_files[f'{wheel}_params']
            node = Node(
                package='tyre_wave_ros', executable=executable, name=executable, namespace=f'{prefix}/{wheel}',
                parameters=[params, {'use_sim_time': use_sim_time}],
                ros_arguments=checks.log_level_arguments(f'{prefix}/{wheel}', executable, level),
                output='screen', emulate_tty=True)
            actions.append(node)
            actions.append(RegisterEventHandler(OnProcessExit(target_action=node, on_exit=_on_exit(wheel, executable))))
    return actions


def generate_launch_description():
    """Return the per-wheel estimator + tyre node launch description."""
    config_dir = os.path.join(get_package_share_directory('tyre_wave_ros'), 'config')
    arguments = checks.declarations(_arguments(config_dir), DeclareLaunchArgument)
    return LaunchDescription([*arguments, OpaqueFunction(function=_chain)])
