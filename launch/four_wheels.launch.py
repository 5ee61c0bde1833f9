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
* ``log_level``: ``debug``, ``info`` (default), ``warn``, ``error`` or ``fatal``.
* ``shutdown_on_error``: ``true`` (default) ends the whole launch when a
  wheel's node exits with an error (for example a refused params file);
  ``false`` lets the other wheels run on.

A wheel's file may be keyed "tyre_wave_node:" (the node reads such a block in
any namespace), "/**:" or "/<wheel>/tyre_wave_node:".  The nodes then offer
<ns>/<wheel>/get_dynamic_stiffness, <ns>/<wheel>/contact_patch/displacement_spectrum
and <ns>/<wheel>/hub/force_spectrum, and report on /diagnostics.

Where launch is not available (PyPI installs), start the same four nodes with
the plain commands of docs/node.md and the README ("Several wheels without
ros2 launch"), which the tests run (test/test_launch.py, which also runs this
file against stand-ins of launch and launch_ros).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, OpaqueFunction, RegisterEventHandler, Shutdown
from launch.event_handlers import OnProcessExit
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription
from tyre_wave_ros.ros.launch_arguments import LaunchArgumentError, params_file

WHEELS = ('front_left', 'front_right', 'rear_left', 'rear_right')
LOG_LEVELS = ('debug', 'info', 'warn', 'error', 'fatal')
BOOLEANS = {'true': True, 'false': False}


def _flag(context, name):
    text = LaunchConfiguration(name).perform(context).strip().lower()
    if text not in BOOLEANS:
        raise LaunchArgumentError(f'launch argument {name}:={text!r}: expected true or false')
    return BOOLEANS[text]


def _namespace(context):
    text = LaunchConfiguration('namespace').perform(context).strip()
    if text and not text.startswith('/'):
        raise LaunchArgumentError(f'launch argument namespace:={text!r} must be absolute, e.g. namespace:=/{text}')
    return text.rstrip('/')


def _params_file(context, wheel):
    return params_file(f'{wheel}_params', LaunchConfiguration(f'{wheel}_params').perform(context),
                       f'the {wheel} wheel would run the default tyre')


def _on_wheel_exit(wheel):
    def on_exit(event, context):
        if event.returncode not in (0, None) and _flag(context, 'shutdown_on_error'):
            return [Shutdown(reason=f'{wheel} tyre_wave_node exited with code {event.returncode}')]
        return None
    return on_exit


def _wheels(context, *args, **kwargs):
    """Check every argument, then return the four nodes (nothing starts if one argument is bad)."""
    level = LaunchConfiguration('log_level').perform(context).strip().lower()
    if level not in LOG_LEVELS:
        raise LaunchArgumentError(f'launch argument log_level:={level!r}: expected one of {", ".join(LOG_LEVELS)}')
    use_sim_time = _flag(context, 'use_sim_time')
    _flag(context, 'shutdown_on_error')
    prefix = _namespace(context)
    files = {wheel: _params_file(context, wheel) for wheel in WHEELS}
    actions = []
    for wheel in WHEELS:
        node = Node(
            package='tyre_wave_ros', executable='tyre_wave_node', name='tyre_wave_node',
            namespace=f'{prefix}/{wheel}', parameters=[files[wheel], {'use_sim_time': use_sim_time}],
            ros_arguments=['--log-level', level], output='screen', emulate_tty=True)
        actions.append(node)
        actions.append(RegisterEventHandler(OnProcessExit(target_action=node, on_exit=_on_wheel_exit(wheel))))
    return actions


def generate_launch_description():
    """Return the four-wheel launch description."""
    config_dir = os.path.join(get_package_share_directory('tyre_wave_ros'), 'config')
    arguments = [DeclareLaunchArgument(
        f'{wheel}_params', default_value=os.path.join(config_dir, f'{wheel}.yaml'),
        description=f'Tyre parameter file (ROS 2 params YAML) of the {wheel} wheel') for wheel in WHEELS]
    arguments += [
        DeclareLaunchArgument('namespace', default_value='',
                              description='Vehicle namespace before the wheel, e.g. /vehicle1 (default: none)'),
        DeclareLaunchArgument('use_sim_time', default_value='false', choices=['true', 'false'],
                              description='Use /clock for every node'),
        DeclareLaunchArgument('log_level', default_value='info', choices=list(LOG_LEVELS),
                              description='Log level of every node'),
        DeclareLaunchArgument('shutdown_on_error', default_value='true', choices=['true', 'false'],
                              description='End the launch when a wheel node exits with an error'),
    ]
    return LaunchDescription([*arguments, OpaqueFunction(function=_wheels)])
