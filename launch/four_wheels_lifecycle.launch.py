"""Launch four managed tyre nodes (tyre_wave_lifecycle_node), one per wheel, and bring each to active.

    ros2 launch tyre_wave_ros four_wheels_lifecycle.launch.py \
        front_left_params:=/path/fl.yaml namespace:=/vehicle1 log_level:=debug

Takes the arguments of ``four_wheels.launch.py`` (``<wheel>_params``,
``namespace``, ``use_sim_time``, ``log_level``, ``shutdown_on_error``), checked
the same way before anything starts.  Each wheel is a launch_ros
``LifecycleNode`` named ``tyre_wave_node`` in ``<namespace>/<wheel>``: once it
has started it is sent ``configure``, and when it reaches ``inactive`` it is
sent ``activate``.  A wheel whose ``configure`` fails (its tyre refused; the
reason is in its log) goes back to ``unconfigured``: with
``shutdown_on_error:=true`` (default) the launch then ends with exit code 1;
so does a wheel that exits with an error.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler, Shutdown
from launch.event_handlers import OnProcessExit, OnProcessStart
from launch.events import matches_action
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState
from lifecycle_msgs.msg import Transition

from launch import LaunchDescription
from tyre_wave_ros.ros import launch_arguments as checks
from tyre_wave_ros.ros.launch_arguments import LaunchArgumentError, LaunchFailedError  # noqa: F401 - for tests

WHEELS = ('front_left', 'front_right', 'rear_left', 'rear_right')
LAUNCH_FILE = 'four_wheels_lifecycle.launch.py'
EXECUTABLE = 'tyre_wave_lifecycle_node'


def _value(context, name):
    return LaunchConfiguration(name).perform(context)


def _failed(wheel, reason):
    """Return the actions that end the launch with exit code 1 (when shutdown_on_error is true)."""
    def actions(context):
        if getattr(context, 'is_shutdown', False):
            return None
        if not checks.flag('shutdown_on_error', _value(context, 'shutdown_on_error')):
            return None
        return [Shutdown(reason=f'{wheel}: {reason}'), OpaqueFunction(function=_raise(wheel, reason))]
    return actions


def _raise(wheel, reason):
    def fail(_context):
        # The failure after the Shutdown makes ros2 launch exit 1 instead of 0.
        raise checks.LaunchFailedError(f'the {wheel} {EXECUTABLE}: {reason}; shutdown_on_error ended the launch')
    return fail


def _on_exit(wheel):
    def on_exit(event, context):
        if event.returncode in (0, None):
            return None
        return _failed(wheel, f'{EXECUTABLE} exited with code {event.returncode}')(context)
    return on_exit


def _change(node, transition_id):
    return EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(node), transition_id=transition_id))


def _wheels(context, *args, **kwargs):
    """Check every argument, then return the four managed nodes and their transitions."""
    settings = checks.checked_settings(context.launch_configurations, lambda name: _value(context, name),
                                       [spec.name for spec in checks.common_arguments(WHEELS, '')], WHEELS,
                                       LAUNCH_FILE)
    level, use_sim_time, prefix = settings.log_level, settings.use_sim_time, settings.namespace
    actions = []
    for wheel in WHEELS:
        node = LifecycleNode(
            package='tyre_wave_ros', executable=EXECUTABLE, name='tyre_wave_node',
            namespace=f'{prefix}/{wheel}',
            parameters=[settings.params_files[f'{wheel}_params'], {'use_sim_time': use_sim_time}],
            ros_arguments=checks.log_level_arguments(f'{prefix}/{wheel}', 'tyre_wave_node', level),
            output='screen', emulate_tty=True)
        actions += [
            node,
            RegisterEventHandler(OnProcessStart(target_action=node,
                                                on_start=[_change(node, Transition.TRANSITION_CONFIGURE)])),
            RegisterEventHandler(OnStateTransition(target_lifecycle_node=node, start_state='configuring',
                                                   goal_state='inactive',
                                                   entities=[_change(node, Transition.TRANSITION_ACTIVATE)])),
            RegisterEventHandler(OnStateTransition(
                target_lifecycle_node=node, start_state='configuring', goal_state='unconfigured',
                entities=[OpaqueFunction(function=_failed(wheel, 'configure failed (see its log)'))])),
            RegisterEventHandler(OnProcessExit(target_action=node, on_exit=_on_exit(wheel))),
        ]
    return actions


def generate_launch_description():
    """Return the four-wheel managed launch description."""
    config_dir = os.path.join(get_package_share_directory('tyre_wave_ros'), 'config')
    arguments = checks.declarations(checks.common_arguments(WHEELS, config_dir), DeclareLaunchArgument)
    return LaunchDescription([*arguments, OpaqueFunction(function=_wheels)])
