"""``spectrum_estimator_node`` starts and fails as ``tyre_wave_node`` does (its bad parameters: test_psd_chain.py).

It gave an RCLError traceback and exit code 1 for a missing, binary, alias
or not-YAML params file and for ``-r __ns:=front_left``, ignored ``--bogus``
outside ``--ros-args``, and started on its defaults, without a word, from an
empty file or one for another node.  Each is now one line on stderr, exit
code 2, naming the file; and the node restarts from its own ``ros2 param dump``.
"""

from __future__ import annotations

import subprocess

import pytest
import yaml

from helpers.estimator import EstimatorProcess
from helpers.node import RosClient
from helpers.paths import BIN, REPO

pytestmark = [pytest.mark.ros, pytest.mark.long]

EXE = 'spectrum_estimator_node'


def refused_line(proc: EstimatorProcess, timeout_s: float = 60.0) -> str:
    """Wait for the estimator to stop; assert exit code 2, one line, no traceback; return the line."""
    try:
        rc = proc.proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        rc = None
    finally:
        if proc.proc.poll() is None:
            proc.proc.kill()
        proc.stop()
    out = proc.output()
    proc.stdout_path.unlink(missing_ok=True)
    lines = [line for line in out.splitlines() if line.strip()]
    assert rc == 2 and len(lines) == 1 and 'Traceback' not in out, (rc, out)
    assert lines[0].startswith(f'{EXE}: error: '), lines[0]
    return lines[0]


@pytest.mark.long
def test_bad_command_lines_and_params_files_stop_the_estimator_in_one_line(ros_domain_id, tmp_path):
    files = {
        'syntax_error': (b'/**:\n  ros__parameters:\n    segment_length: [1\n', 'not valid YAML'),
        'binary': (b'\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR', 'not UTF-8'),
        'alias': (b'a: &x {ros__parameters: {segment_length: 2048}}\n/**: *x\n', 'alias'),
        'empty': (b'', 'sets nothing'),
        'tagged': (b'/**:\n  ros__parameters:\n    overlap: !half 0.5\n', 'YAML tag !half is not allowed'),
        'other_node': (b'tyre_wave_node:\n  ros__parameters:\n    pressure_pa: 2.0e5\n',
                       "only for 'tyre_wave_node', none of which reaches this node (/spectrum_estimator_node)"),
    }
    cases = {}      # case -> (ROS arguments, namespace, fragments of the one line)
    for case, (content, fragment) in files.items():
        path = tmp_path / f'{case}.yaml'
        path.write_bytes(content)
        cases[case] = (['--params-file', str(path)], '', [str(path), fragment])
    big = tmp_path / 'big.yaml'            # 50 MB for another node: refused by its size, before it is parsed
    with big.open('w') as stream:
        stream.write('tyre_wave_node:\n  ros__parameters:\n    pressure_pa: 2.0e5\n# ')
        stream.write('x' * 50_000_000 + '\n')
    cases['big_for_another_node'] = (['--params-file', str(big)], '', [str(big), 'at most 256 kB'])
    missing = tmp_path / 'no_such.yaml'
    cases['missing'] = (['--params-file', str(missing)], '', [str(missing), 'cannot read'])
    cases['relative_namespace'] = (['-r', '__ns:=front_left'], '', ['__ns:=front_left', 'write -r __ns:=/front_left'])
    good = tmp_path / 'good.yaml'
    good.write_text('/**/spectrum_estimator_node:\n  ros__parameters:\n    segment_length: 2048\n')
    cases['wrong_type_p'] = (['--params-file', str(good), '-p', 'segment_length:=abc'], '',
                             ["parameter 'segment_length': value 'abc' is not allowed; expected a whole number"])
    lines = {}
    names = list(cases)
    for i in range(0, len(names), 4):       # four at a time: each is a process that exits at start-up
        procs = {case: EstimatorProcess(cases[case][0], cases[case][1]) for case in names[i:i + 4]}
        lines.update({case: refused_line(proc, 120) for case, proc in procs.items()})
    for case, (_, _, fragments) in cases.items():
        assert all(f in lines[case] for f in fragments), (case, lines[case])
    assert f'{tmp_path / "syntax_error.yaml"}:4:1:' in lines['syntax_error']      # line and column


def test_arguments_outside_ros_args_are_refused_and_help_prints_usage(ros_domain_id):
    exe = str(BIN / EXE)
    wrong = subprocess.run([exe, '--bogus'], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert wrong.returncode == 2 and wrong.stderr.count('\n') == 1, wrong
    assert "unexpected argument(s) '--bogus' outside --ros-args" in wrong.stderr, wrong.stderr
    usage = subprocess.run([exe, '--help'], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert usage.returncode == 0 and usage.stdout.startswith(f'usage: {EXE} [-h] --ros-args'), usage
    assert '--params-file' in usage.stdout and 'Welch' in usage.stdout and not usage.stderr


def test_the_estimator_restarts_from_its_own_ros2_param_dump(ros_domain_id, tmp_path):
    """Its dump holds ``start_type_description_service``, which it refused as unknown."""
    from rcl_interfaces.srv import GetParameters, ListParameters
    from rclpy.parameter import parameter_value_to_python

    node = '/est_dump/spectrum_estimator_node'
    first = EstimatorProcess(['-p', 'segment_length:=1024', '-p', 'overlap:=0.25'], '/est_dump')
    procs = [first]
    ros = RosClient('estimator_dump_client')
    try:
        names = sorted(ros.call(ListParameters, f'{node}/list_parameters', ListParameters.Request(),
                                first).result.names)
        values = ros.call(GetParameters, f'{node}/get_parameters', GetParameters.Request(names=names)).values
        params = {n: parameter_value_to_python(v) for n, v in zip(names, values, strict=True)}
        assert 'start_type_description_service' in params and params['segment_length'] == 1024
        assert first.stop() == 0, first.output()
        dump = tmp_path / 'estimator.yaml'
        dump.write_text(yaml.dump({node: {'ros__parameters': params}}, default_flow_style=False))
        second = EstimatorProcess(['--params-file', str(dump)], '/est_dump')
        procs.append(second)
        ros.spin_until(lambda: 'Welch: segment' in second.output() or second.proc.poll() is not None, 60.0,
                       'the estimator to start')
        assert 'Welch: segment 1024 samples, overlap 0.25' in second.output(), second.output()
        assert second.stop() == 0, second.output()
    finally:
        ros.close()
        for proc in procs:
            if proc.proc.poll() is None:
                proc.proc.kill()
            proc.stop()
            proc.stdout_path.unlink(missing_ok=True)
