"""The four-wheel launch file, as far as it can be checked without ``launch``, and its plain-command equivalent.

``launch`` and ``launch_ros`` are not on PyPI, so the launch file is checked two
ways: statically (ast) and by running ``generate_launch_description()`` against
stand-in ``launch``/``launch_ros`` modules that record what it builds.  The
plain commands of docs/node.md ("Several wheels without ros2 launch") are then
run for real: four namespaced nodes, each with its own params file, each
answering on its own service.
"""

from __future__ import annotations

import ast
import configparser
import importlib.util
import re
import shlex
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from helpers.node import RosClient
from helpers.paths import DEFAULT_CONFIG, REPO

LAUNCH_FILE = REPO / 'launch' / 'four_wheels.launch.py'
DOCS = REPO / 'docs' / 'node.md'
WHEELS = ('front_left', 'front_right', 'rear_left', 'rear_right')


def _console_scripts() -> set[str]:
    tree = ast.parse((REPO / 'setup.py').read_text())
    scripts = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and '=' in node.value and ':' in node.value:
            scripts.add(node.value.split('=')[0].strip())
    return scripts


def test_launch_file_parses_and_names_the_real_package_and_executable():
    tree = ast.parse(LAUNCH_FILE.read_text(), filename=str(LAUNCH_FILE))
    assert ast.get_docstring(tree)
    wheels = [n for n in tree.body if isinstance(n, ast.Assign) and any(getattr(t, 'id', '') == 'WHEELS'
                                                                         for t in n.targets)]
    assert len(wheels) == 1 and ast.literal_eval(wheels[0].value) == WHEELS
    functions = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in functions
    nodes = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, 'id', '') == 'Node']
    assert len(nodes) == 1
    kwargs = {k.arg: k.value for k in nodes[0].keywords}
    assert ast.literal_eval(kwargs['package']) == 'tyre_wave_ros'
    assert ast.literal_eval(kwargs['executable']) == 'tyre_wave_node'
    assert ast.literal_eval(kwargs['name']) == 'tyre_wave_node'
    assert 'tyre_wave_node' in _console_scripts()
    # The package name matches package.xml, and ros2 run finds the executable in lib/<package>.
    assert '<name>tyre_wave_ros</name>' in (REPO / 'package.xml').read_text()
    cfg = configparser.ConfigParser()
    cfg.read(REPO / 'setup.cfg')
    assert cfg['install']['install_scripts'] == '$base/lib/tyre_wave_ros'


def _fake_launch_modules() -> dict[str, types.ModuleType]:
    """Stand-ins for launch, launch_ros and ament_index_python that record their arguments."""
    def recorder(kind: str) -> type:
        def init(self, *args, **kwargs):
            self.kind, self.args, self.kwargs = kind, args, kwargs
        return type(kind, (), {'__init__': init})

    modules = {name: types.ModuleType(name) for name in (
        'launch', 'launch.actions', 'launch.event_handlers', 'launch.substitutions', 'launch_ros',
        'launch_ros.actions', 'ament_index_python', 'ament_index_python.packages')}
    modules['launch'].LaunchDescription = recorder('LaunchDescription')
    for kind in ('DeclareLaunchArgument', 'OpaqueFunction', 'RegisterEventHandler', 'Shutdown'):
        setattr(modules['launch.actions'], kind, recorder(kind))
    modules['launch.event_handlers'].OnProcessExit = recorder('OnProcessExit')

    class LaunchConfiguration:           # as launch's: perform() looks the value up in the context
        def __init__(self, name, **kwargs):
            self.name = name
            self.kind, self.args, self.kwargs = 'LaunchConfiguration', (name,), kwargs   # recorded, as above

        def perform(self, context):
            return context.launch_configurations[self.name]

    modules['launch.substitutions'].LaunchConfiguration = LaunchConfiguration
    modules['launch_ros.actions'].Node = recorder('Node')
    modules['ament_index_python.packages'].get_package_share_directory = (
        lambda package: f'/opt/ros/jazzy/share/{package}')
    return modules


@pytest.fixture()
def launch_module(monkeypatch):
    """Return the launch file as a module, imported against the stand-ins."""
    for name, module in _fake_launch_modules().items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location('four_wheels_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run(module, **overrides):
    """Return (declared arguments, actions of the OpaqueFunction) for ``ros2 launch ... NAME:=VALUE``."""
    description = module.generate_launch_description()
    entities = description.args[0]
    arguments = {a.args[0]: a.kwargs for a in entities if a.kind == 'DeclareLaunchArgument'}
    [opaque] = [a for a in entities if a.kind == 'OpaqueFunction']
    values = {name: kwargs['default_value'] for name, kwargs in arguments.items()}
    # The defaults name the install's share folder; the checkout's config/ holds the same files.
    values.update({f'{w}_params': str(REPO / 'config' / f'{w}.yaml') for w in WHEELS})
    values.update(overrides)
    context = types.SimpleNamespace(launch_configurations=values)
    return arguments, opaque.kwargs['function'](context), context


def test_launch_description_starts_one_node_per_wheel_with_its_own_params(launch_module):
    arguments, actions, _ = _run(launch_module)
    assert sorted(arguments) == sorted([f'{w}_params' for w in WHEELS] +
                                       ['namespace', 'use_sim_time', 'log_level', 'shutdown_on_error'])
    assert arguments['use_sim_time']['default_value'] == 'false'
    assert arguments['log_level']['default_value'] == 'info'
    assert arguments['shutdown_on_error']['default_value'] == 'true'
    assert arguments['namespace']['default_value'] == ''
    for wheel in WHEELS:
        assert arguments[f'{wheel}_params']['default_value'] == f'/opt/ros/jazzy/share/tyre_wave_ros/config/' \
                                                                f'{wheel}.yaml'
        assert (REPO / 'config' / f'{wheel}.yaml').exists()
    nodes = [a.kwargs for a in actions if a.kind == 'Node']
    assert [n['namespace'] for n in nodes] == [f'/{w}' for w in WHEELS]
    for wheel, node in zip(WHEELS, nodes, strict=True):
        assert (node['package'], node['executable'], node['name']) == ('tyre_wave_ros', 'tyre_wave_node',
                                                                       'tyre_wave_node')
        assert node['parameters'] == [str(REPO / 'config' / f'{wheel}.yaml'), {'use_sim_time': False}]
        assert node['ros_arguments'] == ['--log-level', f'{wheel}.tyre_wave_node:=info']   # its own logger only
    assert (REPO / 'config' / 'default_tyre.yaml').exists()


def test_launch_arguments_namespace_sim_time_and_log_level(launch_module):
    _, actions, _ = _run(launch_module, namespace='/vehicle1', use_sim_time='true', log_level='debug')
    nodes = [a.kwargs for a in actions if a.kind == 'Node']
    assert [n['namespace'] for n in nodes] == [f'/vehicle1/{w}' for w in WHEELS]
    assert all(n['parameters'][1] == {'use_sim_time': True} for n in nodes)
    assert [n['ros_arguments'] for n in nodes] == [['--log-level', f'vehicle1.{w}.tyre_wave_node:=debug']
                                                   for w in WHEELS]


@pytest.mark.parametrize(('overrides', 'fragment'), [
    ({'rear_left_params': '/no/such/rl.yaml'}, 'rear_left_params:=/no/such/rl.yaml: no such file'),
    ({'front_right_params': str(REPO / 'config')}, f'front_right_params:={REPO / "config"}: no such file'),
    ({'namespace': 'vehicle1'}, 'namespace:=/vehicle1'),
    ({'log_level': 'loud'}, "log_level:='loud'"),
    ({'use_sim_time': 'yes'}, "use_sim_time:='yes'"),
    ({'use_simtime': 'true'}, 'four_wheels.launch.py: unknown launch argument use_simtime:=...; it takes '
                              'front_left_params, '),
    ({'estimator_params': '/x.yaml', 'zz': '1'}, 'unknown launch argument estimator_params:=..., zz:=...;'),
], ids=['missing_file', 'directory', 'relative_namespace', 'log_level', 'use_sim_time', 'unknown', 'two_unknown'])
def test_bad_launch_argument_starts_nothing_and_names_it(launch_module, overrides, fragment):
    with pytest.raises(launch_module.LaunchArgumentError) as info:
        _run(launch_module, **overrides)
    assert fragment in str(info.value)


def test_checked_settings_checks_in_one_order_and_the_launch_files_own_files_first(tmp_path):
    """What the three launch files share: the first bad argument in the fixed order is the one named."""
    from tyre_wave_ros.ros.launch_arguments import LaunchArgumentError, checked_settings

    wheel = tmp_path / 'fl.yaml'
    wheel.write_text('{}\n')
    values = {'log_level': 'INFO', 'use_sim_time': 'True', 'shutdown_on_error': 'false', 'namespace': '/car/',
              'front_left_params': str(wheel), 'estimator_params': str(wheel)}
    declared = list(values)
    own = [('estimator_params', 'every estimator would run on its defaults')]
    settings = checked_settings(values, values.__getitem__, declared, ('front_left',), 'x.launch.py', own)
    assert (settings.log_level, settings.use_sim_time, settings.namespace) == ('info', True, '/car')
    assert settings.params_files == {'estimator_params': str(wheel), 'front_left_params': str(wheel)}
    for bad, fragment in [({'zz': '1', 'log_level': 'loud'}, 'unknown launch argument zz:=...'),
                          ({'log_level': 'loud', 'use_sim_time': 'yes'}, "log_level:='loud'"),
                          ({'namespace': 'car', 'estimator_params': '/no.yaml'}, "namespace:='car'"),
                          ({'estimator_params': '/no.yaml', 'front_left_params': '/no/fl.yaml'},
                           'estimator_params:=/no.yaml: no such file; every estimator would run on its defaults')]:
        given = {**values, **bad}
        with pytest.raises(LaunchArgumentError) as info:
            checked_settings(given, given.__getitem__, declared, ('front_left',), 'x.launch.py', own)
        assert fragment in str(info.value), (bad, str(info.value))


def test_a_wheel_exiting_with_an_error_shuts_the_launch_down(launch_module):
    _, actions, context = _run(launch_module)
    nodes = [a for a in actions if a.kind == 'Node']
    handlers = [a.args[0] for a in actions if a.kind == 'RegisterEventHandler']
    assert [h.kwargs['target_action'] for h in handlers] == nodes
    on_exit = handlers[2].kwargs['on_exit']
    shutdown, failure = on_exit(types.SimpleNamespace(returncode=2), context)
    assert shutdown.kind == 'Shutdown' and 'rear_left' in shutdown.kwargs['reason']
    # ... and then fails the launch, so that ros2 launch exits 1 (test_launch_service.py runs it for real).
    assert failure.kind == 'OpaqueFunction'
    with pytest.raises(launch_module.LaunchFailedError, match='the rear_left tyre_wave_node exited with code 2; '
                                                              'shutdown_on_error ended the launch'):
        failure.kwargs['function'](context)
    assert on_exit(types.SimpleNamespace(returncode=0), context) is None
    assert on_exit(types.SimpleNamespace(returncode=2), types.SimpleNamespace(
        is_shutdown=True, launch_configurations=context.launch_configurations)) is None   # already ending
    context.launch_configurations['shutdown_on_error'] = 'false'
    assert on_exit(types.SimpleNamespace(returncode=2), context) is None


def documented_commands() -> list[str]:
    """Return the plain tyre_wave_node lines of docs/node.md's "Several wheels without ros2 launch"."""
    text = DOCS.read_text()
    section = text.split('### Several wheels without ros2 launch', 1)[1].split('\n#', 1)[0]
    return re.findall(r'^(tyre_wave_node --ros-args .+?)\s*&?\s*$', section, flags=re.M)


def test_documented_commands_match_the_launch_file():
    commands = documented_commands()
    namespaces = [re.search(r'-r __ns:=/(\w+)', c).group(1) for c in commands]
    assert namespaces == list(WHEELS)
    for wheel, command in zip(WHEELS, commands, strict=True):
        assert f'--params-file config/{wheel}.yaml' in command


@pytest.mark.long
@pytest.mark.ros
def test_documented_plain_commands_start_four_wheels_each_with_its_own_tyre(start_node, tmp_path):
    from tyre_wave_ros.model import load_tyre_yaml, quantities

    commands = documented_commands()
    base = DEFAULT_CONFIG.read_text()
    procs = {}
    # Each wheel its own file, with its own pressure and name, keyed in each of the ways that work.
    keys = {'front_left': 'tyre_wave_node', 'front_right': '/**', 'rear_left': '/rear_left/tyre_wave_node',
            'rear_right': 'tyre_wave_node'}
    assert '\ntyre_wave_node:\n  ros__parameters:' in base
    for k, (wheel, command) in enumerate(zip(WHEELS, commands, strict=True)):
        path = tmp_path / 'config' / f'{wheel}.yaml'
        path.parent.mkdir(exist_ok=True)
        path.write_text(base.replace('\ntyre_wave_node:\n', f'\n{keys[wheel]}:\n')
                        .replace('pressure_pa: 2.0e5', f'pressure_pa: {1.8e5 + 0.1e5 * k!r}')
                        .replace('tyre_name: "Pinnington (2006) measured tyre, Tables 2 and 3"',
                                 f'tyre_name: "{wheel} tyre"'))
        argv = shlex.split(command)
        assert argv[:2] == ['tyre_wave_node', '--ros-args']
        args = [str(tmp_path / a) if a.startswith('config/') else a for a in argv[2:]]
        procs[wheel] = start_node(*args, surrogate=True)      # the documented command, nothing added
    tyres = {w: load_tyre_yaml(tmp_path / 'config' / f'{w}.yaml', node_name=keys[w]) for w in WHEELS}
    assert len({t.pressure_pa for t in tyres.values()}) == 4

    ros = RosClient('four_wheel_client')
    try:
        freqs = [100.0, 10.0, 1000.0]
        answers = {}
        # Every quantity on the first wheel; on the others those that depend on the pressure.
        names = quantities.names()
        probe = [n for n in names if n.startswith(('hub_force', 'sidewall_vertical'))] or names
        for wheel in WHEELS:
            for name in (names if wheel == WHEELS[0] else probe):
                response = ros.stiffness(f'/{wheel}', name, freqs, procs[wheel])
                assert response.success, f'{wheel} {name}: {response.message}'
                got = np.asarray(response.value.real) + 1j * np.asarray(response.value.imag)
                expected, _ = quantities.evaluate(name, tyres[wheel], freqs)
                # Exact until each node's certified surrogate is built, then within surrogate.tolerance
                # (1e-7 relative, docs/surrogate.md); exactness itself is tested with the surrogate off.
                np.testing.assert_allclose(got, expected, rtol=tyres[wheel].surrogate.tolerance, atol=0,
                                           equal_nan=True, err_msg=f'{wheel} {name}')
                answers[wheel, name] = got
        # The wheels really have different tyres: some quantity differs between every pair of wheels.
        for a in WHEELS:
            for b in WHEELS:
                if a < b:
                    assert any(not np.allclose(answers[a, n], answers[b, n], rtol=1e-9, equal_nan=True)
                               for n in probe), (a, b)
        for wheel in WHEELS:
            status, values = ros.wait_diagnostics(f'/{wheel}', lambda v: True)
            assert status.hardware_id == f'/{wheel}/tyre_wave_node' and values['namespace'] == f'/{wheel}'
            assert f'{wheel} tyre' in values['tyre']
    finally:
        ros.close()
    for wheel, proc in procs.items():
        rc = proc.stop()
        assert rc == 0, proc.output()
        assert f'/{wheel}/get_dynamic_stiffness' in proc.output()


def test_launch_file_is_installed_by_setup_py():
    assert "glob('launch/*.py')" in (REPO / 'setup.py').read_text()
    assert Path(LAUNCH_FILE).name.endswith('.launch.py')


@pytest.mark.ros
@pytest.mark.parametrize(('key', 'namespace', 'extra', 'pressure'), [
    ('tyre_wave_node', '/front_left', [], '1.7'),
    ('tyre_wave_node', '/front_left', ['-p', 'pressure_pa:=160000.0'], '1.6'),   # -p still wins
    ('/**', '/front_left', [], '1.7'),
    ('/front_left/tyre_wave_node', '/front_left', [], '1.7'),
    ('tyre_wave_node', '', [], '1.7'),
    ('/rear_right/tyre_wave_node', '/front_left', [], None),
    ('/other_node', '', [], None),
], ids=['bare_name_in_namespace', 'bare_name_and_p', 'wildcard', 'fully_qualified', 'bare_name_at_root',
        'other_wheel_refused', 'other_node_refused'])
def test_params_file_keys(start_node, tmp_path, key, namespace, extra, pressure):
    path = tmp_path / 'wheel.yaml'
    path.write_text(f'# one wheel\n{key}:\n  ros__parameters:\n    pressure_pa: 1.7e5\n    tyre_name: "wheel tyre"\n')
    proc = start_node('--params-file', str(path), *extra, '-p', 'diagnostics_period_s:=0.2', namespace=namespace)
    if pressure is None:
        rc = proc.proc.wait(30)
        out = proc.output()
        assert rc == 2, out
        lines = [line for line in out.splitlines() if line.strip()]
        assert len(lines) == 1 and 'Traceback' not in out, out
        assert f'{namespace}/tyre_wave_node' in lines[0] and str(path) in lines[0], lines[0]
        assert "key the file 'tyre_wave_node:' or '/**:'" in lines[0], lines[0]
        return
    ros = RosClient('params_key_client')
    try:
        status, values = ros.wait_diagnostics(namespace, lambda v: True)
        assert status.hardware_id == f'{namespace}/tyre_wave_node'
        assert 'wheel tyre' in values['tyre']
        assert f'P={pressure} bar' in values['tyre'], values['tyre']
    finally:
        ros.close()
    assert proc.stop() == 0, proc.output()
    assert path.read_text().startswith('# one wheel\n' + key)   # the user's file is left alone


def test_rekeyed_copy_only_for_bare_keys(tmp_path):
    from tyre_wave_ros.ros.params_file import prepare_command_line

    files = {}
    for name, text in {'bare': 'tyre_wave_node:\n  ros__parameters:\n    pressure_pa: 1.0e5\n',
                       'both': '/**:\n  ros__parameters: {}\ntyre_wave_node:\n  ros__parameters: {}\n',
                       'fq': '/a/tyre_wave_node:\n  ros__parameters: {}\n'}.items():
        files[name] = tmp_path / f'{name}.yaml'
        files[name].write_text(text)
    copies = tmp_path / 'copies'
    copies.mkdir()
    argv = ['exe', '--ros-args', '--params-file', str(files['bare']), '--params-file', str(files['both']),
            '--params-file', str(files['fq'])]
    out = prepare_command_line(argv, str(copies)).argv
    assert out[3] != argv[3] and Path(out[3]).read_text().startswith('/**:\n  ros__parameters:\n    pressure_pa')
    assert out[4:] == argv[4:]       # '/**' already there, and fully qualified


def _rcl_debug_lines(output: str) -> int:
    """Count the debug lines of rcl's and the middleware's loggers (``[DEBUG] [stamp] [rcl...]``, ``[rmw...]``)."""
    return len(re.findall(r'^\[DEBUG\] \[[\d.]+\] \[(?:rcl|rmw)', output, flags=re.M))


@pytest.mark.ros
def test_log_level_debug_raises_the_node_logger_only(launch_module, start_node):
    """``log_level:=debug`` gives each node's own logger debug, and rcl's and the middleware's stay quiet."""
    import subprocess
    import sys

    _, actions, _ = _run(launch_module, log_level='debug')
    node = [a.kwargs for a in actions if a.kind == 'Node'][0]
    ros_arguments = node['ros_arguments']
    # The levels rcl derives from exactly these arguments (rclpy.init applies --log-level), in a process of its own.
    probe = ('import sys, rclpy\n'
             'from rclpy.logging import get_logger_effective_level as level\n'
             'rclpy.init(args=["probe", "--ros-args", *sys.argv[1:]])\n'
             'print(int(level("front_left.tyre_wave_node")), int(level("front_left.tyre_wave_node.surrogate")), '
             'int(level("rcl")), int(level("rmw_fastrtps_cpp")), int(level("rear_left.tyre_wave_node")))\n'
             'rclpy.shutdown()\n')
    levels = subprocess.run([sys.executable, '-c', probe, *ros_arguments], capture_output=True, text=True,
                            timeout=60, check=True).stdout.split()
    assert levels == ['10', '10', '20', '20', '20'], levels       # DEBUG for that node's loggers, INFO elsewhere

    def rcl_lines(arguments: list[str]) -> tuple[int, str]:
        proc = start_node('--params-file', str(REPO / 'config' / 'front_left.yaml'), *arguments,
                          namespace='/front_left')
        ros = RosClient('log_level_client')
        try:
            assert ros.stiffness('/front_left', 'sidewall_vertical_input', [100.0], proc).success
        finally:
            ros.close()
        assert proc.stop() == 0, proc.output()
        return _rcl_debug_lines(proc.output()), proc.output()

    # The floor, same run: a global --log-level debug (what the launch file passed before) floods rcl's lines.
    flooded, _ = rcl_lines(['--log-level', 'debug'])
    assert flooded > 20
    quiet, output = rcl_lines(ros_arguments)
    assert quiet == 0, output
    assert '[front_left.tyre_wave_node]: loaded tyre' in output
