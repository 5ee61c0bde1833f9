"""The managed four-wheel launch file, checked against stand-ins of launch and launch_ros (no ``launch`` needed).

``launch`` and ``launch_ros`` are not on PyPI; as in test_launch.py, the file is
imported against stand-in modules that record what it builds, and its
``OpaqueFunction`` is run with the default arguments.  Where ``launch_ros`` is
importable the file is also loaded with launch's own Python API.
"""

from __future__ import annotations

import importlib.util
import sys
import types

import pytest

from helpers.paths import REPO

LAUNCH_FILE = REPO / 'launch' / 'four_wheels_lifecycle.launch.py'
WHEELS = ('front_left', 'front_right', 'rear_left', 'rear_right')


def _stand_ins() -> dict[str, types.ModuleType]:
    def recorder(kind: str) -> type:
        def init(self, *args, **kwargs):
            self.kind, self.args, self.kwargs = kind, args, kwargs
        return type(kind, (), {'__init__': init})

    names = ('launch', 'launch.actions', 'launch.event_handlers', 'launch.events', 'launch.substitutions',
             'launch_ros', 'launch_ros.actions', 'launch_ros.event_handlers', 'launch_ros.events',
             'launch_ros.events.lifecycle', 'ament_index_python', 'ament_index_python.packages')
    modules = {name: types.ModuleType(name) for name in names}
    modules['launch'].LaunchDescription = recorder('LaunchDescription')
    for kind in ('DeclareLaunchArgument', 'EmitEvent', 'OpaqueFunction', 'RegisterEventHandler', 'Shutdown'):
        setattr(modules['launch.actions'], kind, recorder(kind))
    modules['launch.event_handlers'].OnProcessExit = recorder('OnProcessExit')
    modules['launch.event_handlers'].OnProcessStart = recorder('OnProcessStart')
    modules['launch.events'].matches_action = lambda action: ('matches', action)

    class LaunchConfiguration:
        def __init__(self, name, **kwargs):
            self.name = name

        def perform(self, context):
            return context.launch_configurations[self.name]

    modules['launch.substitutions'].LaunchConfiguration = LaunchConfiguration
    modules['launch_ros.actions'].LifecycleNode = recorder('LifecycleNode')
    modules['launch_ros.event_handlers'].OnStateTransition = recorder('OnStateTransition')
    modules['launch_ros.events.lifecycle'].ChangeState = recorder('ChangeState')
    modules['ament_index_python.packages'].get_package_share_directory = lambda p: f'/opt/ros/jazzy/share/{p}'
    return modules


@pytest.fixture()
def launch_module(monkeypatch):
    pytest.importorskip('lifecycle_msgs', reason='lifecycle_msgs (rclpy) is not installed')
    for name, module in _stand_ins().items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location('four_wheels_lifecycle_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _actions(module, **overrides):
    description = module.generate_launch_description()
    entities = description.args[0]
    arguments = {a.args[0]: a.kwargs for a in entities if a.kind == 'DeclareLaunchArgument'}
    [opaque] = [a for a in entities if a.kind == 'OpaqueFunction']
    values = {name: kwargs['default_value'] for name, kwargs in arguments.items()}
    values.update({f'{w}_params': str(REPO / 'config' / f'{w}.yaml') for w in WHEELS})
    values.update(overrides)
    return opaque.kwargs['function'](types.SimpleNamespace(launch_configurations=values))


def test_four_lifecycle_nodes_with_the_wheel_namespaces_are_configured_then_activated(launch_module):
    from lifecycle_msgs.msg import Transition

    actions = _actions(launch_module, namespace='/vehicle1')
    nodes = [a for a in actions if a.kind == 'LifecycleNode']
    assert [n.kwargs['namespace'] for n in nodes] == [f'/vehicle1/{w}' for w in WHEELS]
    assert {n.kwargs['executable'] for n in nodes} == {'tyre_wave_lifecycle_node'}
    assert {n.kwargs['name'] for n in nodes} == {'tyre_wave_node'}
    handlers = [a.args[0] for a in actions if a.kind == 'RegisterEventHandler']
    for node in nodes:
        mine = [h for h in handlers if node in (h.kwargs.get('target_action'), h.kwargs.get('target_lifecycle_node'))]
        starts = [h for h in mine if h.kind == 'OnProcessStart']
        assert len(starts) == 1
        [configure] = starts[0].kwargs['on_start']
        assert configure.kwargs['event'].kwargs['transition_id'] == Transition.TRANSITION_CONFIGURE
        goals = {h.kwargs['goal_state']: h for h in mine if h.kind == 'OnStateTransition'}
        [activate] = goals['inactive'].kwargs['entities']
        assert activate.kwargs['event'].kwargs['transition_id'] == Transition.TRANSITION_ACTIVATE
        # A refused configure (back to unconfigured) ends the launch with an error.
        [fail] = goals['unconfigured'].kwargs['entities']
        context = types.SimpleNamespace(launch_configurations={'shutdown_on_error': 'true'})
        shutdown, raiser = fail.kwargs['function'](context)
        assert shutdown.kind == 'Shutdown'
        with pytest.raises(launch_module.LaunchFailedError, match='configure failed'):
            raiser.kwargs['function'](context)


def test_a_missing_params_file_or_unknown_argument_starts_nothing(launch_module):
    with pytest.raises(launch_module.LaunchArgumentError, match='front_left_params'):
        _actions(launch_module, front_left_params='/nonexistent.yaml')
    with pytest.raises(launch_module.LaunchArgumentError, match='use_simtime'):
        _actions(launch_module, use_simtime='true')


def test_with_launch_installed_the_file_loads_with_launchs_api():
    pytest.importorskip('launch_ros', reason='launch_ros is not installed in this interpreter (not on PyPI)')
    from launch.launch_description_sources import PythonLaunchDescriptionSource

    from launch import LaunchContext

    description = PythonLaunchDescriptionSource(str(LAUNCH_FILE)).get_launch_description(LaunchContext())
    assert {a.name for a in description.get_launch_arguments()} >= {'namespace', 'shutdown_on_error'}
