"""What a parameter's value is, as ROS users give it: dumps loaded back, files moved between wheels, precedence.

* A ``ros2 param dump`` loads back with ``ros2 param load`` (rclpy's
  ``AsyncParameterClient.load_parameter_file``, which ros2cli calls: every
  value goes as ``str(value)`` read by ``yaml.safe_load``) and restarts the
  node with ``--params-file``, for every double that prints without a dot
  (``1e-07`` is a string in YAML 1.1), read-only parameters included.
* ``tyre-wave param dump`` writes a file that starts another wheel; the dump
  of a root node given to a wheel's node is refused in one short line.
* Which block wins (docs/parameters.md, "Which block applies"), a wrong-type
  ``-p``, YAML tags and FIFOs given as params files.

Every refusal: exit code 2, one line on stderr, no traceback.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time

import pytest
import yaml

from helpers.node import RosClient, qualified
from helpers.paths import BIN, DEFAULT_CONFIG, REPO

pytestmark = [pytest.mark.ros, pytest.mark.long]

#: Values of a double that ``str()`` writes without a dot (``1e-05``): YAML 1.1 reads them as strings.
NO_DOT_VALUES = (1e-05, 2e-05, 5e-05, 1e-06, 1e-07, 1e-08, 1e-10, 1e+16, 2e+16)


@pytest.fixture(scope='module')
def ros(ros_domain_id):
    client = RosClient('params_semantics_client')
    yield client
    client.close()


def one_line_refusal(proc, timeout_s: float = 60.0) -> str:
    """Wait for the node to exit; assert exit code 2 and one line without a traceback; return the line."""
    try:
        rc = proc.proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        raise AssertionError(f'still running after {timeout_s} s:\n{proc.output()}') from None
    out = proc.output()
    lines = [line for line in out.splitlines() if line.strip()]
    assert rc == 2 and len(lines) == 1 and 'Traceback' not in out, (rc, out)
    return lines[0]


def loaded_line(proc, timeout_s: float = 60.0) -> str:
    """Wait for the start-up line of a tyre_wave_node; return it."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = next((line for line in proc.output().splitlines() if 'loaded tyre' in line), None)
        if line is not None:
            return line
        assert proc.proc.poll() is None, proc.output()
        time.sleep(0.1)
    raise AssertionError(f'no start-up line within {timeout_s} s:\n{proc.output()}')


def bar(line: str) -> str:
    """Return the pressure of a start-up line, e.g. ``'2.3'``."""
    return re.search(r'P=([0-9.]+) bar', line).group(1)


def ros2_dump(ros, namespace: str) -> str:
    """Return what ``ros2 param dump`` prints: names listed and sorted, values got, nested at '.', yaml.dump."""
    from rcl_interfaces.srv import ListParameters

    node = qualified(namespace, 'tyre_wave_node')
    names = sorted(ros.call(ListParameters, f'{node}/list_parameters', ListParameters.Request()).result.names)
    values = ros.get_parameters(namespace, names)
    tree: dict = {}
    for name in names:
        *parents, leaf = name.split('.')
        branch = tree
        for part in parents:
            branch = branch.setdefault(part, {})
        branch[leaf] = values[name]
    return yaml.dump({node: {'ros__parameters': tree}}, default_flow_style=False) + '\n'


def ros2_load(ros, namespace: str, path, use_wildcard: bool = False) -> list:
    """Load a params file as ``ros2 param load [--use-wildcard]`` does; return (name, SetParametersResult) pairs.

    ros2param's ``load_parameter_file``: rclpy's ``AsyncParameterClient.load_parameter_file``, i.e.
    ``parameter_dict_from_yaml_file`` (every block of the file, ``/**`` only with the wildcard option, each
    value as ``str(value)`` read by ``yaml.safe_load``) sent in one SetParameters request.
    """
    from rclpy.parameter import parameter_dict_from_yaml_file
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(ros.node, qualified(namespace, 'tyre_wave_node'))
    assert client.wait_for_services(timeout_sec=20.0)
    names = list(parameter_dict_from_yaml_file(str(path), use_wildcard))
    future = client.load_parameter_file(str(path), use_wildcard)
    ros.spin_until(future.done, 30.0, 'the answer to load_parameter_file')
    results = list(future.result().results)
    assert len(results) == len(names)
    return list(zip(names, results, strict=True))


def all_parameters(ros, namespace: str) -> dict:
    """Return every parameter of the node in ``namespace`` with its value."""
    from rcl_interfaces.srv import ListParameters

    node = qualified(namespace, 'tyre_wave_node')
    names = ros.call(ListParameters, f'{node}/list_parameters', ListParameters.Request()).result.names
    return ros.get_parameters(namespace, sorted(names))


# -- a dump loads back: doubles without a dot, read-only parameters ---------------------------------------------

@pytest.mark.long
def test_every_double_survives_ros2_dump_to_load_and_to_params_file(ros, start_node, tmp_path):
    """``surrogate.tolerance`` (1e-07) was dumped as ``1.0e-07`` and sent back by ros2 param load as '1e-07'.

    ros2cli's load then failed for it (a string for a double) and for each of the read-only parameters
    (22 refusals for a dump of the node); restarting with the dump as --params-file must give the same values.
    """
    from tyre_wave_ros.model.parameters import PARAMETER_SPECS

    ns = '/dump_doubles'
    first = start_node('-p', 'diagnostics_period_s:=0.2', namespace=ns)
    loaded_line(first)
    # Each double that can take a value printed without a dot gets one (one at a time: each keeps the tyre valid).
    chosen = {'surrogate.tolerance': 1e-07}
    for spec in PARAMETER_SPECS:
        if spec.kind is not float or spec.name in chosen:
            continue
        value = next((v for v in NO_DOT_VALUES if spec.minimum <= v <= spec.maximum and
                      ros.set_parameters(ns, {spec.name: v}, atomically=True)[0].successful), None)
        if value is not None:
            chosen[spec.name] = value
    assert len(chosen) >= 10 and all('.' not in str(v) for v in chosen.values()), chosen
    before = all_parameters(ros, ns)
    dump = tmp_path / 'dump.yaml'
    dump.write_text(ros2_dump(ros, ns))
    # Other values (defaults, or 1e-3 for the tolerance whose default is 1e-07), undone in reverse order.
    others = {s.name: s.default for s in PARAMETER_SPECS if s.name in chosen}
    others['surrogate.tolerance'] = 1e-3
    for name in reversed(list(chosen)):
        assert ros.set_parameters(ns, {name: others[name]}, atomically=True)[0].successful, name
    assert all_parameters(ros, ns) != before
    results = ros2_load(ros, ns, dump)
    refused = [(name, r.reason) for name, r in results if not r.successful]
    assert not refused, refused
    read_only = {name for name, r in results if 'read-only and unchanged' in r.reason}
    assert {'qos_depth', 'diagnostics_period_s', 'start_type_description_service'} <= read_only, read_only
    assert all_parameters(ros, ns) == before
    assert first.stop() == 0, first.output()
    # The same dump restarts the same node.
    second = start_node('--params-file', str(dump), namespace=ns)
    loaded_line(second)
    ros.stiffness(ns, '', [1.0], second)
    assert all_parameters(ros, ns) == before
    assert second.stop() == 0, second.output()


# -- dumps move between wheels -----------------------------------------------------------------------------------

def tyre_wave(*args: str) -> subprocess.CompletedProcess:
    """Run the ``tyre-wave`` CLI."""
    return subprocess.run([str(BIN / 'tyre-wave'), *args], capture_output=True, text=True, cwd=REPO, timeout=120)


@pytest.mark.long
def test_tyre_wave_param_dump_starts_and_loads_another_wheel(ros, start_node, tmp_path):
    """A dump keyed with the node's name reached no other wheel: the front-left dump stopped the rear-right node."""
    topic = '/fl_dump/hub/force_spectrum'
    first = start_node('-p', 'pressure_pa:=235000.0', '-p', 'belt.radius_m:=0.31',
                       '-p', f'qos_overrides.{topic}.publisher.depth:=7', namespace='/fl_dump')
    loaded_line(first)
    dump = tmp_path / 'fl.yaml'
    out = tyre_wave('param', 'dump', '--namespace', '/fl_dump', '--output', str(dump), '--timeout', '20')
    assert out.returncode == 0, out
    assert first.stop() == 0, first.output()
    blocks = yaml.safe_load(dump.read_text())
    assert list(blocks) == ['tyre_wave_node', '/fl_dump/tyre_wave_node'], list(blocks)
    assert blocks['/fl_dump/tyre_wave_node']['ros__parameters'] == {
        'qos_overrides': {topic: {'publisher': {'depth': 7}}}}      # the one QoS value that is not a default
    # Another wheel: the same tyre, its own QoS.
    other = start_node('--params-file', str(dump), namespace='/rr_dump')
    line = loaded_line(other)
    assert 'P=2.35 bar' in line and 'a=0.31 m' in line, line
    assert '-> /rr_dump/hub/force_spectrum (reliable, volatile, keep_last 1000)' in line, line
    # ... and loads into a running wheel, with tyre-wave param load and with ros2 param load.
    assert ros.set_parameters('/rr_dump', {'pressure_pa': 1.9e5})[0].successful
    loaded = tyre_wave('param', 'load', str(dump), '--namespace', '/rr_dump', '--timeout', '20')
    assert loaded.returncode == 0, loaded
    assert ros.get_parameters('/rr_dump', ['pressure_pa']) == {'pressure_pa': 235000.0}
    assert ros.set_parameters('/rr_dump', {'pressure_pa': 1.9e5})[0].successful
    results = ros2_load(ros, '/rr_dump', dump)
    assert [name for name, r in results if not r.successful] == [f'qos_overrides.{topic}.publisher.depth']
    assert ros.get_parameters('/rr_dump', ['pressure_pa']) == {'pressure_pa': 235000.0}
    assert other.stop() == 0, other.output()
    # Its own wheel: the QoS override too.
    again = start_node('--params-file', str(dump), namespace='/fl_dump')
    line = loaded_line(again)
    assert 'P=2.35 bar' in line and f'-> {topic} (reliable, volatile, keep_last 7)' in line, line
    assert again.stop() == 0, again.output()


def test_a_root_nodes_ros2_dump_in_a_namespace_is_refused_in_one_short_line(ros, start_node, tmp_path):
    """The dump names the root node's resolved topics: the refusal listed every override in 1 482 characters."""
    root = start_node()
    loaded_line(root)
    ros.stiffness('', '', [1.0], root)
    dump = tmp_path / 'root.yaml'
    dump.write_text(ros2_dump(ros, ''))
    assert root.stop() == 0, root.output()
    line = one_line_refusal(start_node('--params-file', str(dump), namespace='/front_left'))
    assert len(line) < 400, (len(line), line)
    assert str(dump) in line and 'qos_overrides' in line and 'namespace /' in line, line
    assert 're-key them (qos_overrides./front_left/' in line, line


# -- which block applies ------------------------------------------------------------------------------------------

def _params(tmp_path, name: str, *blocks: tuple[str, str]) -> str:
    """Write a params file of ``(node key, pressure_pa as written)`` blocks; return its path."""
    path = tmp_path / f'{name}.yaml'
    path.write_text(''.join(f'{key}:\n  ros__parameters:\n    pressure_pa: {value}\n' for key, value in blocks))
    return str(path)


def test_a_more_specific_block_wins_over_the_bare_one_and_the_last_value_over_earlier_ones(start_node, tmp_path):
    """The bare ``tyre_wave_node:`` block, handed to rcl as ``/**``, beat ``/y/tyre_wave_node`` given before it.

    Also what rclpy itself gets wrong and the node corrects (docs/parameters.md, "Which block applies"): a
    ``-p`` after a file lost to that file's block when an earlier ``-p`` had come first, and an integer in
    one file beat a double in a later file.  The test's own ``-p`` come last (``/**`` then first appears
    where rcl would put it for a user's command line).
    """
    bare_last = _params(tmp_path, 'bare_last', ('/p5y/tyre_wave_node', '2.3e5'), ('tyre_wave_node', '1.5e5'))
    bare_first = _params(tmp_path, 'bare_first', ('tyre_wave_node', '1.5e5'), ('/p5y/tyre_wave_node', '2.3e5'))
    slash_bare = _params(tmp_path, 'slash_bare', ('/p5y/tyre_wave_node', '2.3e5'), ('/tyre_wave_node', '1.5e5'))
    star = _params(tmp_path, 'star', ('/**', '1.7e5'))
    bare = _params(tmp_path, 'bare', ('tyre_wave_node', '1.5e5'))
    wheel = _params(tmp_path, 'wheel', ('/p5y/tyre_wave_node', '2.3e5'))
    integer = _params(tmp_path, 'integer', ('/**', '200000'))
    double = _params(tmp_path, 'double', ('/**', '2.4e5'))
    cases = {   # name: (namespace, ROS arguments, pressure in bar)
        'bare_after_specific': ('/p5y', ['--params-file', bare_last], '2.3'),
        'bare_before_specific': ('/p5y', ['--params-file', bare_first], '2.3'),
        'slash_bare_after_specific': ('/p5y', ['--params-file', slash_bare], '2.3'),
        'bare_elsewhere': ('/p5z', ['--params-file', bare_last], '1.5'),
        'bare_after_star': ('/p5y', ['--params-file', star, '--params-file', bare], '1.5'),
        'star_after_bare': ('/p5y', ['--params-file', bare, '--params-file', star], '1.7'),
        'p_after_specific': ('/p5y', ['-p', 'cache_size:=16', '--params-file', wheel, '-p', 'pressure_pa:=180000.0'],
                             '1.8'),
        'star_after_specific': ('/p5y', ['--params-file', wheel, '--params-file', star], '1.7'),
        'double_after_integer': ('/p5t', ['--params-file', integer, '--params-file', double], '2.4'),
        'double_p_after_integer': ('/p5t', ['--params-file', integer, '-p', 'pressure_pa:=250000.0'], '2.5'),
    }
    got = {}
    names = list(cases)
    for i in range(0, len(names), 4):          # four at a time, each in its own namespace's duplicate check
        procs = {case: start_node(*cases[case][1], '-p', 'surrogate.enabled:=false', '-p', 'duplicate_check_s:=0.0',
                                  '-p', 'allow_duplicate_name:=true', namespace=cases[case][0], surrogate=True)
                 for case in names[i:i + 4]}
        for case, proc in procs.items():
            got[case] = bar(loaded_line(proc, 120))
            assert proc.stop() == 0, proc.output()
    assert got == {case: expected for case, (_, _, expected) in cases.items()}


# -- refused at start-up ------------------------------------------------------------------------------------------

def test_a_wrong_type_override_is_refused_not_ignored(start_node):
    """``-p pressure_pa:=abc`` after a file that sets the pressure started a node serving the file's 2 bar."""
    for k, value in enumerate(['abc', '[1.0,2.0]']):
        line = one_line_refusal(start_node('--params-file', str(DEFAULT_CONFIG), '-p', f'pressure_pa:={value}',
                                           namespace=f'/wrong_type{k}'))
        assert 'the command line (-p pressure_pa)' in line and 'expected a finite number in [1000' in line, line


def test_yaml_tags_in_a_params_file_are_refused_not_a_silent_exit(start_node, tmp_path):
    """``pressure_pa: !bar 2.0e5`` ended the node with exit code 0 and no word; rcl ignores tags altogether."""
    cases = {'unknown': ('pressure_pa: !bar 2.0e5', '!bar'),
             'python': ('pressure_pa: !!python/object:os.system ls', '!!python/object:os.system'),
             'standard': ("tyre_name: !!str 5", '!!str')}
    procs = {}
    for case, (text, _) in cases.items():
        path = tmp_path / f'{case}.yaml'
        path.write_text(f'tyre_wave_node:\n  ros__parameters:\n    {text}\n')
        procs[case] = (path, start_node('--params-file', str(path), namespace=f'/tag_{case}'))
    for case, (path, proc) in procs.items():
        line = one_line_refusal(proc)
        assert f'{path}:3:' in line and f'YAML tag {cases[case][1]} is not allowed' in line, line


def test_a_fifo_or_folder_as_params_file_is_refused_at_once(start_node, tmp_path):
    """Opening a FIFO waits for a writer: both nodes and ``tyre-wave param load`` blocked for ever."""
    from helpers.estimator import EstimatorProcess

    fifo = tmp_path / 'params.yaml'
    os.mkfifo(fifo)
    started = time.monotonic()
    tyre = start_node('--params-file', str(fifo), namespace='/fifo_tyre')
    estimator = EstimatorProcess(['--params-file', str(tmp_path)], '/fifo_estimator')
    estimator_fifo = EstimatorProcess(['--params-file', str(fifo)], '/fifo_estimator2')
    try:
        load = tyre_wave('param', 'load', str(fifo), '--namespace', '/nobody', '--timeout', '1')
        assert load.returncode == 2 and load.stderr.count('\n') == 1, load
        assert f'{fifo}: params file is a FIFO (named pipe), not a regular file' in load.stderr, load.stderr
        assert 'a FIFO (named pipe), not a regular file' in one_line_refusal(tyre)
        assert 'a FIFO (named pipe), not a regular file' in one_line_refusal(estimator_fifo)
        assert 'is a folder, not a regular file' in one_line_refusal(estimator)
    finally:
        for proc in (estimator, estimator_fifo):
            if proc.proc.poll() is None:
                proc.proc.kill()
            proc.stop()
            proc.stdout_path.unlink(missing_ok=True)
    assert time.monotonic() - started < 120
    assert fifo.exists() and sys.platform.startswith('linux')
