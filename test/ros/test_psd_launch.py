"""launch/psd_chain.launch.py (checked with stand-in launch modules) and its plain commands in docs/signal.md."""

from __future__ import annotations

import importlib.util
import re
import shlex
import sys
import types

import numpy as np
import pytest
from test_launch import _console_scripts, _fake_launch_modules

from helpers.estimator import EstimatorProcess, samples_message
from helpers.node import RosClient, status_values
from helpers.paths import REPO

LAUNCH_FILE = REPO / 'launch' / 'psd_chain.launch.py'
DOCS = REPO / 'docs' / 'signal.md'
WHEELS = ('front_left', 'front_right', 'rear_left', 'rear_right')


@pytest.fixture()
def launch_module(monkeypatch):
    """Return launch/psd_chain.launch.py as a module, imported against the stand-ins of test_launch.py."""
    for name, module in _fake_launch_modules().items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location('psd_chain_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run(module, **overrides):
    """Return (declared arguments, actions of the OpaqueFunction) for ``ros2 launch ... NAME:=VALUE``."""
    entities = module.generate_launch_description().args[0]
    arguments = {a.args[0]: a.kwargs for a in entities if a.kind == 'DeclareLaunchArgument'}
    [opaque] = [a for a in entities if a.kind == 'OpaqueFunction']
    # The defaults name the install's share folder; the checkout's config/ holds the same files.
    values = {name: kwargs['default_value'] for name, kwargs in arguments.items()}
    values.update({'estimator_params': str(REPO / 'config' / 'estimator' / 'spectrum_estimator.yaml'),
                   **{f'{w}_params': str(REPO / 'config' / f'{w}.yaml') for w in WHEELS}, **overrides})
    context = types.SimpleNamespace(launch_configurations=values)
    return arguments, opaque.kwargs['function'](context)


def _four_wheel_arguments() -> dict[str, dict]:
    """Return the declared arguments of four_wheels.launch.py (against the same stand-ins)."""
    spec = importlib.util.spec_from_file_location('four_wheels_launch', REPO / 'launch' / 'four_wheels.launch.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    entities = module.generate_launch_description().args[0]
    return {a.args[0]: a.kwargs for a in entities if a.kind == 'DeclareLaunchArgument'}


def test_launch_description_starts_an_estimator_and_a_tyre_node_per_wheel(launch_module):
    arguments, actions = _run(launch_module)
    default = arguments['estimator_params']['default_value']
    assert default.endswith('/share/tyre_wave_ros/config/estimator/spectrum_estimator.yaml')
    # The arguments of four_wheels.launch.py, with the same defaults and choices, and estimator_params.
    assert sorted(arguments) == sorted(['estimator_params', *[f'{w}_params' for w in WHEELS],
                                        'namespace', 'use_sim_time', 'log_level', 'shutdown_on_error'])
    four_wheels = _four_wheel_arguments()
    for name in four_wheels:
        assert arguments[name] == four_wheels[name], name
    nodes = [a.kwargs for a in actions if a.kind == 'Node']
    assert [(n['namespace'], n['executable']) for n in nodes] == [
        (f'/{w}', exe) for w in WHEELS for exe in ('spectrum_estimator_node', 'tyre_wave_node')]
    for node in nodes:
        assert node['package'] == 'tyre_wave_ros' and node['name'] == node['executable']
        estimator = node['executable'] == 'spectrum_estimator_node'
        wanted = (REPO / 'config' / 'estimator' / 'spectrum_estimator.yaml' if estimator
                  else REPO / 'config' / f'{node["namespace"][1:]}.yaml')
        assert node['parameters'] == [str(wanted), {'use_sim_time': False}]
        assert node['ros_arguments'] == ['--log-level', f'{node["namespace"][1:]}.{node["executable"]}:=info']
    assert {'spectrum_estimator_node', 'tyre_wave_node'} <= _console_scripts()
    assert (REPO / 'config' / 'estimator' / 'spectrum_estimator.yaml').exists()
    # installed where the launch file looks (not in config/ itself: every file there is a tyre)
    assert "('share/' + package_name + '/config/estimator', glob('config/estimator/*.yaml'))" in (
        REPO / 'setup.py').read_text()


@pytest.mark.parametrize(('overrides', 'fragment'), [
    ({'rear_right_params': '/no/such/rr.yaml'},
     'rear_right_params:=/no/such/rr.yaml: no such file; the rear_right wheel would run the default tyre'),
    ({'estimator_params': '/no/such/estimator.yaml'},
     'estimator_params:=/no/such/estimator.yaml: no such file; every estimator would run on its defaults'),
    ({'front_left_params': str(REPO / 'config')}, f'front_left_params:={REPO / "config"}: no such file'),
], ids=['missing_wheel_file', 'missing_estimator_file', 'directory'])
def test_a_missing_params_file_starts_nothing_and_names_it(launch_module, overrides, fragment):
    """launch_ros alone would warn and start that node on its defaults (issue 9, point 6, for this file too)."""
    with pytest.raises(launch_module.LaunchArgumentError) as info:
        _run(launch_module, **overrides)
    assert fragment in str(info.value) and 'nothing was started' in str(info.value)


def test_namespace_sim_time_and_log_level_reach_every_node(launch_module):
    _, actions = _run(launch_module, namespace='/vehicle1/', use_sim_time='TRUE', log_level='debug')
    nodes = [a.kwargs for a in actions if a.kind == 'Node']
    assert [n['namespace'] for n in nodes] == [f'/vehicle1/{w}' for w in WHEELS for _ in range(2)]
    assert all(n['parameters'][1] == {'use_sim_time': True} for n in nodes)
    assert [n['ros_arguments'] for n in nodes] == [
        ['--log-level', f'vehicle1.{w}.{exe}:=debug'] for w in WHEELS for exe in ('spectrum_estimator_node',
                                                                                  'tyre_wave_node')]


@pytest.mark.parametrize(('overrides', 'fragment'), [
    ({'namespace': 'vehicle1'}, 'namespace:=/vehicle1'),
    ({'log_level': 'loud'}, "log_level:='loud'"),
    ({'use_sim_time': 'yes'}, "use_sim_time:='yes'"),
    ({'shutdown_on_error': 'maybe'}, "shutdown_on_error:='maybe'"),
    ({'front_left_param': '/x.yaml'}, 'psd_chain.launch.py: unknown launch argument front_left_param:=...; it takes '
                                      'estimator_params, front_left_params,'),
], ids=['relative_namespace', 'log_level', 'use_sim_time', 'shutdown_on_error', 'unknown'])
def test_a_bad_argument_starts_nothing_and_names_it(launch_module, overrides, fragment):
    with pytest.raises(launch_module.LaunchArgumentError) as info:
        _run(launch_module, **overrides)
    assert fragment in str(info.value)


def test_a_node_exiting_with_an_error_ends_the_launch_with_a_failure(launch_module):
    _, actions = _run(launch_module)
    nodes = [a for a in actions if a.kind == 'Node']
    handlers = [a.args[0] for a in actions if a.kind == 'RegisterEventHandler']
    assert [h.kwargs['target_action'] for h in handlers] == nodes
    context = types.SimpleNamespace(launch_configurations={'shutdown_on_error': 'true'})
    for handler, node in zip(handlers, nodes, strict=True):
        wheel, executable = node.kwargs['namespace'][1:], node.kwargs['executable']
        shutdown, failure = handler.kwargs['on_exit'](types.SimpleNamespace(returncode=2), context)
        assert shutdown.kind == 'Shutdown' and shutdown.kwargs['reason'] == f'{wheel} {executable} exited with code 2'
        with pytest.raises(launch_module.LaunchFailedError, match=f'the {wheel} {executable} exited with code 2'):
            failure.kwargs['function'](context)
        assert handler.kwargs['on_exit'](types.SimpleNamespace(returncode=0), context) is None
    context.launch_configurations['shutdown_on_error'] = 'false'
    assert handlers[0].kwargs['on_exit'](types.SimpleNamespace(returncode=2), context) is None


def documented_commands() -> list[str]:
    """Return the node command lines of docs/signal.md's "The chain without ros2 launch"."""
    section = DOCS.read_text().split('## The chain without ros2 launch', 1)[1].split('\n## ', 1)[0]
    return re.findall(r'^((?:spectrum_estimator_node|tyre_wave_node) --ros-args .+?)\s*&?\s*$', section, flags=re.M)


def test_documented_commands_match_the_launch_file():
    commands = documented_commands()
    assert [(re.search(r'__ns:=/(\w+)', c).group(1), c.split()[0]) for c in commands] == [
        (w, exe) for w in WHEELS for exe in ('spectrum_estimator_node', 'tyre_wave_node')]
    for c in commands:
        wheel = re.search(r'__ns:=/(\w+)', c).group(1)
        expected = 'estimator/spectrum_estimator' if c.startswith('spectrum') else wheel
        assert f'--params-file config/{expected}.yaml' in c


@pytest.mark.long
@pytest.mark.ros
def test_documented_estimator_command_reads_its_file_in_a_wheel_namespace(ros_domain_id, tmp_path):
    # The shipped file, with another segment length, must reach /front_left/spectrum_estimator_node.
    text = (REPO / 'config' / 'estimator' / 'spectrum_estimator.yaml').read_text()
    assert '\n/**/spectrum_estimator_node:\n' in text and 'segment_length: 4096 ' in text
    path = tmp_path / 'config' / 'estimator' / 'spectrum_estimator.yaml'
    path.parent.mkdir(parents=True)
    path.write_text(text.replace('segment_length: 4096 ', 'segment_length: 1024 ').replace('averages: 8 ',
                                                                                            'averages: 2 '))
    argv = shlex.split(documented_commands()[0])
    args = [str(tmp_path / a) if a.startswith('config/') else a for a in argv[2:]]
    proc = EstimatorProcess(args + ['-p', 'diagnostics_period_s:=0.2'])
    proc.namespace = '/front_left'
    ros = RosClient('psd_launch_client')
    try:
        from tyre_wave_interfaces.msg import DisplacementPsd, DisplacementSamples
        from tyre_wave_ros.ros.estimator_node import estimator_qos

        got = []
        pub = ros.node.create_publisher(DisplacementSamples, '/front_left/contact_patch/displacement_samples',
                                        estimator_qos(10))
        ros.node.create_subscription(DisplacementPsd, '/front_left/contact_patch/displacement_psd', got.append,
                                     estimator_qos(10))
        ros.spin_until(lambda: pub.get_subscription_count() > 0, 30.0, 'the estimator')
        pub.publish(samples_message(0, 4096.0, np.sin(np.arange(1536) * 0.3)))
        ros.spin_until(lambda: got, 20.0, 'an estimate')
        assert len(got[0].frequencies_hz) == 513 and got[0].averages == 2
        ros.watch_diagnostics()
        found = []
        ros.spin_until(lambda: found or [found.append(s) for s in ros.diagnostics
                                         if s.name.startswith('/front_left/spectrum_estimator_node:')] and found,
                       20.0, 'estimator diagnostics')
        assert 'segment 1024 samples' in status_values(found[0])['settings']
    finally:
        ros.close()
        rc = proc.stop()
        proc.stdout_path.unlink(missing_ok=True)
    assert rc == 0
