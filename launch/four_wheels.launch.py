"""Launch one tyre_wave_node per wheel, each in its own namespace with its own params file.

    ros2 launch tyre_wave_ros four_wheels.launch.py \
        front_left_params:=/path/fl.yaml rear_right_params:=/path/rr.yaml \
        namespace:=/vehicle1 use_sim_time:=true log_level:=debug shutdown_on_error:=true

Arguments (``ros2 launch tyre_wave_ros four_wheels.launch.py --show-args`` lists them):

* ``<wheel>_params`` for front_left, front_right, rear_left, rear_right: the
  wheel's params file; default the package's ``config/<wheel>.yaml`` (the
  measured tyre at that wheel's pressure: front 2.2 bar, rear 2.0 bar).  A
  missing or unreadable file stops the launch before any node starts, naming
  the file (launch_ros alone would only warn and start that wheel on the
  default tyre).
* ``namespace``: vehicle prefix; default empty, so the nodes are
  ``/<wheel>/tyre_wave_node``; ``namespace:=/vehicle1`` gives
  ``/vehicle1/<wheel>/tyre_wave_node``.
* ``use_sim_time``: ``true`` or ``false`` (default ``false``), given to every node.
* ``log_level``: ``debug``, ``info`` (default), ``warn``, ``error`` or ``fatal``:
  the level of each node's own logger (``<ns>.<wheel>.tyre_wave_node``) only, so
  that ``debug`` does not also turn on rcl's and the middleware's debug output.
* ``shutdown_on_error``: ``true`` (default) ends the whole launch when a
  wheel's node exits with an error (for example a refused params file), and
  ``ros2 launch`` then exits with code 1; ``false`` lets the other wheels run on.

Every argument is checked before any node starts; a name this file does not
declare (e.g. ``use_simtime:=true``) is refused, not ignored.  Included from
another launch file, pass it only its own arguments (e.g. in a
``GroupAction(scoped=True, forwarding=False, launch_configurations={...})``).

A wheel's file may be keyed "tyre_wave_node:" (the node reads such a block in
any namespace), "/**:" or "/<wheel>/tyre_wave_node:".  The nodes then offer
<ns>/<wheel>/get_dynamic_stiffness, <ns>/<wheel>/contact_patch/displacement_spectrum
and <ns>/<wheel>/hub/force_spectrum, and report on /diagnostics.

Without ros2 launch, the same four nodes are the plain commands of docs/node.md
("Several wheels without ros2 launch"); test/ros/test_launch.py runs them, and this
file against stand-ins of launch and launch_ros and, where launch is installed,
with launch's LaunchService.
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
LAUNCH_FILE = 'four_wheels.launch.py'


def _value(context, name):
    return LaunchConfiguration(name).perform(context)


def _on_wheel_exit(wheel):
    def on_exit(event, context):
        if getattr(context, 'is_shutdown', False):      # already ending (Ctrl-C, or another wheel failed first)
            return None
        if event.returncode not in (0, None) and checks.flag('shutdown_on_error', _value(context, 'shutdown_on_error')):
            reason = f'{wheel} tyre_wave_node exited with code {event.returncode}'
            # The Shutdown ends the launch; the failure after it makes ros2 launch exit 1 instead of 0.
            return [Shutdown(reason=reason), OpaqueFunction(
                function=lambda _context: checks.wheel_failed(wheel, 'tyre_wave_node', event.returncode))]
        return None
    return on_exit


def _wheels(context, *args, **kwargs):
    """Check every argument, then return the four nodes (nothing starts if one argument is bad)."""
    settings = checks.checked_settings(context.launch_configurations, lambda name: _value(context, name),
                                       [spec.name for spec in checks.common_arguments(WHEELS, '')], WHEELS,
                                       LAUNCH_FILE)
    level, use_sim_time, prefix = settings.log_level, settings.use_sim_time, settings.namespace
    actions = []
    for wheel in WHEELS:
        node = Node(
            package='tyre_wave_ros', executable='tyre_wave_node', name='tyre_wave_node',
            namespace=f'{prefix}/{wheel}',
            parameters=[settings.params_files[f'{wheel}_params'], {'use_sim_time': use_sim_time}],
            ros_arguments=checks.log_level_arguments(f'{prefix}/{wheel}', 'tyre_wave_node', level),
            output='screen', emulate_tty=True)
        actions.append(node)
        actions.append(RegisterEventHandler(OnProcessExit(target_action=node, on_exit=_on_wheel_exit(wheel))))
    return actions


def generate_launch_description():
    """Return the four-wheel launch description."""
    config_dir = os.path.join(get_package_share_directory('tyre_wave_ros'), 'config')
    arguments = checks.declarations(checks.common_arguments(WHEELS, config_dir), DeclareLaunchArgument)
    return LaunchDescription([*arguments, OpaqueFunction(function=_wheels)])
