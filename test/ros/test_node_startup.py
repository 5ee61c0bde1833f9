"""Start-up of the real node as ROS users start it (signals: test_node_signals.py).

Bad command lines and params files, dumps, QoS overrides, remapped names
and duplicates.

Every refusal is checked as a user sees it: exit code 2 and one line on
stderr naming the user's file (never a temporary copy) and what is allowed.
"""

from __future__ import annotations

import time

import pytest
import yaml

from helpers.node import RosClient, qualified
from helpers.paths import DEFAULT_CONFIG, REPO

pytestmark = pytest.mark.ros


def refused(proc, *fragments: str, timeout_s: float = 60.0) -> str:
    """Wait for the node to exit; assert exit code 2 with one line holding every fragment; return it."""
    rc = proc.proc.wait(timeout_s)
    out = proc.output()
    lines = [line for line in out.splitlines() if line.strip()]
    assert rc == 2, out
    assert len(lines) == 1 and 'Traceback' not in out, out
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    assert 'tyre_wave_node_params_' not in lines[0], lines[0]      # never the re-keyed temporary copy
    return lines[0]


@pytest.fixture(scope='module')
def ros(ros_domain_id):
    client = RosClient('startup_test_client')
    yield client
    client.close()


def wait_ready(ros, proc, namespace: str = ''):
    """Wait until the node in ``namespace`` has started and answers its service; return its diagnostics."""
    from helpers.node import wait_for_service
    from tyre_wave_interfaces.srv import GetDynamicStiffness

    ros.spin_until(lambda: 'loaded tyre' in proc.output() or proc.proc.poll() is not None, 30.0, 'start-up')
    assert proc.proc.poll() is None, proc.output()
    wait_for_service(ros.node, ros.client(GetDynamicStiffness, qualified(namespace, 'get_dynamic_stiffness'), proc),
                     proc)
    ros.stiffness(namespace, '', [1.0], proc)
    return ros.wait_diagnostics(namespace, lambda v: True)


def ros2_param_dump(ros, namespace: str) -> str:
    """Return what ``ros2 param dump <node>`` prints, by ros2param's own recipe (Jazzy, verb/dump.py).

    ros2param lists the names (ListParameters), sorts them, gets the values
    (GetParameters), nests them at '.', and prints
    ``yaml.dump({full_name: {'ros__parameters': tree}}, default_flow_style=False)``.
    """
    from rcl_interfaces.srv import ListParameters

    node = qualified(namespace, 'tyre_wave_node')
    response = ros.call(ListParameters, f'{node}/list_parameters', ListParameters.Request())
    names = sorted(response.result.names)
    values = ros.get_parameters(namespace, names)
    tree: dict = {}
    for name in names:
        *parents, leaf = name.split('.')
        branch = tree
        for part in parents:
            branch = branch.setdefault(part, {})
        branch[leaf] = values[name]
    return yaml.dump({node: {'ros__parameters': tree}}, default_flow_style=False) + '\n'


# -- issue 9 point 5, issue 10 point 2: bad starts --------------------------------------------------------------

BAD_FILES = {
    'empty': (b'', 'sets nothing'),
    'comment_only': (b'# a tyre\n# nothing else\n', 'sets nothing'),
    'bare_scalar': (b'hello\n', "holds the value 'hello'"),
    'undecodable': (b'tyre_wave_node:\n  ros__parameters:\n    tyre_name: "\xff\xfe"\n', 'not UTF-8'),
    'syntax_error': (b'tyre_wave_node:\n  ros__parameters:\n    pressure_pa: [1.0\n', 'not valid YAML'),
    'typo_ros_parameters': (b'tyre_wave_node:\n  ros__parameter:\n    pressure_pa: 1.0e5\n',
                            ":2:3: 'tyre_wave_node' holds 'ros__parameter'"),
    'empty_block': (b'tyre_wave_node:\n  ros__parameters: {}\n', 'sets nothing for /bad_empty_block/tyre_wave_node'),
    'alias': (b'a: &x {ros__parameters: {pressure_pa: 1.0e5}}\n/**: *x\n', 'aliases'),
    'long_string': (b'tyre_wave_node:\n  ros__parameters:\n    tyre_name: "' + b'x' * 5000 + b'"\n',
                    "'tyre_name' is a string of 5000 characters; at most 1000"),
    'unknown_parameter': (b'tyre_wave_node:\n  ros__parameters:\n    sidewal:\n      thickness_m: 0.01\n',
                          "unknown parameter(s) 'sidewal.thickness_m'"),
}


def test_bad_params_files_and_arguments_are_refused_in_one_line_naming_them(start_node, tmp_path):
    cases = {}     # case -> (ROS arguments, namespace, fragments of the one line)
    for case, (content, fragment) in BAD_FILES.items():
        path = tmp_path / f'{case}.yaml'
        path.write_bytes(content)
        cases[case] = (['--params-file', str(path)], f'/bad_{case}', [str(path), fragment])
    missing = tmp_path / 'no_such.yaml'
    cases['missing'] = (['--params-file', str(missing)], '/bad_missing', [str(missing), 'cannot read'])
    cases['relative_namespace'] = (['-r', '__ns:=front_left'], '', ['__ns:=front_left', 'write -r __ns:=/front_left'])
    # An error in a file that the node re-keys for rcl is still reported against the user's file.
    typo = tmp_path / 'typo.yaml'
    typo.write_text('tyre_wave_node:\n  ros__parameters:\n    pressure_pa: [1.0e5, 2]\n')
    cases['rekeyed'] = (['--params-file', str(typo)], '/front_left', [str(typo), 'Sequence should be of same type'])
    for k, (override, fragment) in enumerate([
            ('contact_patch/displacement_spectrum.subscription.reliability:=sometimes', 'one of reliable, best_effort'),
            ('hub/force_spectrum.publisher.depth:=0', 'an integer in [1, 100000]'),
            ('hub/force_spectrum.subscription.depth:=5', 'unknown parameter')]):
        override = f'qos_overrides./q{k}/{override}'        # each in a namespace of its own
        cases[override] = (['-p', override], f'/q{k}', [override.split(':=')[0], fragment])
    lines, names = {}, list(cases)
    for i in range(0, len(names), 4):       # four at a time: each is a process that exits at start-up
        procs = {case: start_node(*cases[case][0], namespace=cases[case][1]) for case in names[i:i + 4]}
        lines.update({case: refused(proc, *cases[case][2], timeout_s=120) for case, proc in procs.items()})
    assert f'{tmp_path / "syntax_error.yaml"}:4:1:' in lines['syntax_error']     # line and column


def test_arguments_outside_ros_args_are_refused_and_help_prints_usage(tmp_path):
    import subprocess

    from helpers.paths import BIN

    exe = str(BIN / 'tyre_wave_node')
    wrong = subprocess.run([exe, '--params-file', 'config/front_left.yaml'], capture_output=True, text=True,
                           cwd=REPO, timeout=60)
    assert wrong.returncode == 2, wrong
    assert wrong.stderr.count('\n') == 1 and 'outside --ros-args' in wrong.stderr, wrong.stderr
    assert 'loaded tyre' not in wrong.stdout + wrong.stderr
    usage = subprocess.run([exe, '--help'], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert usage.returncode == 0, usage
    assert usage.stdout.startswith('usage: tyre_wave_node') and '--params-file' in usage.stdout
    assert 'loaded tyre' not in usage.stdout + usage.stderr


def test_params_file_is_bounded_and_read_once(start_node, tmp_path):
    # 200 000 keys (4 MB): refused at once by its size instead of being parsed (three times, 114 s before).
    huge = tmp_path / 'huge.yaml'
    huge.write_text('/**:\n  ros__parameters:\n' + ''.join(f'    p{i}: {i}.0\n' for i in range(200_000)))
    refused(start_node('--params-file', str(huge)), str(huge), 'at most 256 kB')
    # A 20 MB tyre_name: the same.
    name = tmp_path / 'name.yaml'
    name.write_text('tyre_wave_node:\n  ros__parameters:\n    tyre_name: "' + 'n' * 20_000_000 + '"\n')
    refused(start_node('--params-file', str(name)), str(name), 'at most 256 kB')
    # Many parameters in a file under the size bound: refused by their count.
    many = tmp_path / 'many.yaml'
    many.write_text('/**:\n  ros__parameters:\n' + ''.join(f'    p{i}: 1\n' for i in range(3000)))
    refused(start_node('--params-file', str(many)), str(many), 'more than 2000 parameters')


# -- issue 9 point 1: a ros2 param dump loads back ---------------------------------------------------------------

def test_ros2_param_dump_restarts_the_same_tyre(ros, start_node, tmp_path):
    ns = '/dump_test'
    first = start_node('--params-file', str(REPO / 'config' / 'front_left.yaml'), '-p',
                       'start_type_description_service:=false', '-p', 'diagnostics_period_s:=0.2', namespace=ns)
    wait_ready(ros, first, ns)
    # A pressure changed at run time (what `ros2 param set` does), then the dump.
    assert ros.set_parameters(ns, {'pressure_pa': 2.35e5, 'belt.radius_m': 0.31})[0].successful
    dump = ros2_param_dump(ros, ns)
    before = yaml.safe_load(dump)[f'{ns}/tyre_wave_node']['ros__parameters']
    for built_in in ('use_sim_time', 'start_type_description_service', 'qos_overrides'):
        assert built_in in before, sorted(before)
    assert first.stop() == 0, first.output()
    path = tmp_path / 'dump.yaml'
    path.write_text(dump)

    second = start_node('--params-file', str(path), namespace=ns)
    _, values = wait_ready(ros, second, ns)
    assert 'P=2.35 bar' in values['tyre'] and 'a=0.31 m' in values['tyre'], values['tyre']
    assert ros2_param_dump(ros, ns) == dump
    assert second.stop() == 0, second.output()


# -- issue 9 point 2: QoS overrides ------------------------------------------------------------------------------

def test_qos_overrides_let_a_best_effort_publisher_in_and_set_the_output_depth(ros, start_node):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from tyre_wave_interfaces.msg import DisplacementSpectrum, HubForceSpectrum

    ns = '/qos_test'
    topic_in, topic_out = f'{ns}/contact_patch/displacement_spectrum', f'{ns}/hub/force_spectrum'
    proc = start_node('-p', f'qos_overrides.{topic_in}.subscription.reliability:=best_effort',
                      '-p', f'qos_overrides.{topic_out}.publisher.depth:=7', namespace=ns)
    wait_ready(ros, proc, ns)
    answers = []
    daq = ros.node.create_publisher(DisplacementSpectrum, topic_in,
                                    QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    sub = ros.node.create_subscription(HubForceSpectrum, topic_out, answers.append, 10)
    try:
        ros.spin_until(lambda: daq.get_subscription_count() > 0 and sub.get_publisher_count() > 0, 20.0, 'matching')
        msg = DisplacementSpectrum(frequencies_hz=[10.0, 100.0])
        msg.displacement_m.real, msg.displacement_m.imag = [1e-4, 1e-4], [0.0, 0.0]
        deadline = time.monotonic() + 20.0
        while not answers and time.monotonic() < deadline:   # best effort: publish until one gets through
            daq.publish(msg)
            ros.spin_for(0.2)
        assert answers, 'no answer to a best-effort publisher'
        infos = [i for i in ros.node.get_subscriptions_info_by_topic(topic_in) if i.node_name == 'tyre_wave_node']
        assert infos and infos[0].qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
        assert ros.get_parameters(ns, [f'qos_overrides.{topic_out}.publisher.depth',
                                       f'qos_overrides.{topic_in}.subscription.reliability']) == {
            f'qos_overrides.{topic_out}.publisher.depth': 7,
            f'qos_overrides.{topic_in}.subscription.reliability': 'best_effort'}
        assert f'{topic_in} (best_effort, volatile, keep_last 1000) -> {topic_out} (reliable, volatile, keep_last 7)' \
            in proc.output()
    finally:
        ros.node.destroy_publisher(daq)
        ros.node.destroy_subscription(sub)
    assert proc.stop() == 0, proc.output()


# -- issue 9 point 4: diagnostics identity and every rejected update counted -------------------------------------

def test_every_rejected_update_is_counted_and_hardware_id_is_the_node_name(ros, start_node):
    ns = '/count_test'
    proc = start_node('-p', 'diagnostics_period_s:=0.2', namespace=ns)
    wait_ready(ros, proc, ns)
    before = ros.current_diagnostics(ns)
    rejected = [
        ({'pressure_pa': 'high'}, False),                  # type (rclpy)
        ({'pressure_pa': -1.0}, False),                    # range (rclpy)
        ({'qos_depth': 5}, False),                         # read-only (rclpy)
        ({'cavity.hub_radius_m': 0.5}, False),             # whole tyre (node)
        ({'sidewall.belt_end_condition': 'glued'}, False),  # choice (node)
        ({'pressure_pa': 2.5, 'max_frequencies': 0}, True),  # atomically, two bad
        ({'tyre_name': 'x' * 5000}, False),                # too long
    ]
    for change, atomically in rejected:
        results = ros.set_parameters(ns, change, atomically=atomically)
        assert not any(r.successful for r in results), (change, results)
    assert ros.set_parameters(ns, {'pressure_pa': 2.1e5})[0].successful
    # Both counts in the predicate: a status published between the last refusal and the accepted update (the
    # diagnostics timer runs between two service calls) has the refusals but not the update yet (seen under load).
    status, values = ros.wait_diagnostics(
        ns, lambda v: (int(v['parameter_updates_rejected']) >= int(before['parameter_updates_rejected']) + 7
                       and int(v['parameter_updates']) >= int(before['parameter_updates']) + 1))
    assert int(values['parameter_updates_rejected']) == int(before['parameter_updates_rejected']) + 7
    assert int(values['parameter_updates']) == int(before['parameter_updates']) + 1
    assert len(values['last_error']) < 400, values['last_error']
    assert status.hardware_id == f'{ns}/tyre_wave_node'
    assert proc.stop() == 0, proc.output()


# -- issue 9 point 4, issue 10 point 14: a second node with the same name ---------------------------------------

def test_second_node_with_the_same_name_refuses_unless_allowed(ros, start_node):
    ns = '/dup_test'
    first = start_node('-p', 'diagnostics_period_s:=0.2', namespace=ns)
    wait_ready(ros, first, ns)
    # Refused at start-up if discovery already lists the first node, else as soon as its diagnostics arrive.
    late = start_node(namespace=ns)
    assert late.proc.wait(60) == 2, late.output()
    last = late.output().strip().splitlines()[-1]
    assert f'another node named {ns}/tyre_wave_node' in last and 'allow_duplicate_name:=true' in last, last
    assert 'Traceback' not in late.output()
    second = start_node('-p', 'allow_duplicate_name:=true', '-p', 'diagnostics_period_s:=0.2', namespace=ns)
    status, values = ros.wait_diagnostics(ns, lambda v: v.get('nodes_with_this_name') == '2')
    assert status.level == b'\x01' and f'2 nodes named {ns}/tyre_wave_node' in status.message, status
    deadline = time.monotonic() + 20
    while 'are running' not in second.output() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert f'2 nodes named {ns}/tyre_wave_node are running' in second.output()
    assert second.stop() == 0 and first.stop() == 0


# -- issue 9 point 7: names after remapping -----------------------------------------------------------------------

def test_start_up_line_and_clients_use_the_remapped_names(ros, start_node):
    import subprocess

    from helpers.paths import BIN

    proc = start_node('-r', 'get_dynamic_stiffness:=stiffness', '-r', 'contact_patch/displacement_spectrum:=/daq/x',
                      '-r', 'hub/force_spectrum:=/daq/force', namespace='/remap_test')
    ros.spin_until(lambda: 'loaded tyre' in proc.output() or proc.proc.poll() is not None, 30.0, 'start-up')
    line = next(line for line in proc.output().splitlines() if 'loaded tyre' in line)
    assert 'service /remap_test/stiffness ' in line and '/daq/x (' in line and '-> /daq/force (' in line, line
    exe = str(BIN / 'tyre-wave')
    call = subprocess.run([exe, 'call-stiffness', '--namespace', '/remap_test', '--service', 'stiffness',
                           '--quantity', 'sidewall_vertical_input', '--frequencies-hz', '10', '--timeout', '20'],
                          capture_output=True, text=True, cwd=REPO, timeout=60)
    assert call.returncode == 0 and 'frequency_hz' in call.stdout, call
    send = subprocess.run([exe, 'send-spectrum', '--csv', 'docs/example_displacement_spectrum.csv', '--topic',
                           '/daq/x', '--answer-topic', '/daq/force', '--timeout', '20'],
                          capture_output=True, text=True, cwd=REPO, timeout=60)
    assert send.returncode == 0 and 'frequency_hz' in send.stdout, send
    assert proc.stop() == 0, proc.output()


# -- issue 9 point 13: the -p / --params-file order rule that docs/node.md states ---------------------------------

def test_the_last_value_on_the_command_line_wins(ros, start_node, tmp_path):
    path = tmp_path / 'p17.yaml'
    path.write_text('tyre_wave_node:\n  ros__parameters:\n    pressure_pa: 1.7e5\n')
    procs = {'file_last': start_node('-p', 'pressure_pa:=160000.0', '--params-file', str(path), namespace='/o1'),
             'p_last': start_node('--params-file', str(path), '-p', 'pressure_pa:=160000.0', namespace='/o2')}
    assert 'P=1.7 bar' in wait_ready(ros, procs['file_last'], '/o1')[1]['tyre']
    assert 'P=1.6 bar' in wait_ready(ros, procs['p_last'], '/o2')[1]['tyre']
    assert all(p.stop() == 0 for p in procs.values())


# -- issue 9 point 3: tyre-wave param get|set|dump|load ------------------------------------------------------------

@pytest.mark.long
def test_tyre_wave_param_set_dump_and_atomic_load(ros, start_node, tmp_path):
    import subprocess

    from helpers.paths import BIN

    def tyre_wave(*args):
        return subprocess.run([str(BIN / 'tyre-wave'), 'param', *args, '--namespace', '/param_test', '--timeout', '20'],
                              capture_output=True, text=True, cwd=REPO, timeout=90)

    proc = start_node('-p', 'diagnostics_period_s:=0.2', namespace='/param_test')
    wait_ready(ros, proc, '/param_test')
    # An integer for a double, and a string with ': ' in it.
    assert tyre_wave('set', 'pressure_pa', '250000').returncode == 0
    assert tyre_wave('set', 'tyre_name', 'front: a test').returncode == 0
    got = tyre_wave('get', 'pressure_pa', 'tyre_name')
    assert got.returncode == 0 and got.stdout == "pressure_pa: 250000.0\ntyre_name: 'front: a test'\n", got
    # dump writes what ros2 param dump writes, keyed to move between namespaces: 'tyre_wave_node:' with every
    # value but the QoS overrides, here all at the node's defaults (others would keep the node's own key, as they
    # name its topics; test_params_semantics.py starts other wheels with such dumps).
    dumped = tyre_wave('dump')
    assert dumped.returncode == 0, dumped
    ros2 = yaml.safe_load(ros2_param_dump(ros, '/param_test'))['/param_test/tyre_wave_node']['ros__parameters']
    blocks = yaml.safe_load(dumped.stdout)
    assert list(blocks) == ['tyre_wave_node'], list(blocks)
    assert blocks['tyre_wave_node']['ros__parameters'] == {k: v for k, v in ros2.items() if k != 'qos_overrides'}
    defaults = {'reliability': 'reliable', 'durability': 'volatile', 'history': 'keep_last', 'depth': 1000}
    assert sorted(ros2['qos_overrides']) == sorted(f'/param_test/{t}' for t in (
        'contact_patch/displacement_spectrum', 'hub/force_spectrum', 'contact_patch/displacement_psd',
        'hub/force_psd', 'contact_patch/displacement_samples', 'hub/force_samples'))
    assert [policies for endpoints in ros2['qos_overrides'].values() for policies in endpoints.values()] == \
        [defaults] * 6
    # A file that is only valid as a whole: SetParameters (ros2 param load) half-applies it, load does not.
    joint = tmp_path / 'joint.yaml'
    joint.write_text('/param_test/tyre_wave_node:\n  ros__parameters:\n    cavity:\n      hub_radius_m: 0.35\n'
                     '    belt:\n      radius_m: 0.4\n')
    results = ros.set_parameters('/param_test', {'cavity.hub_radius_m': 0.35, 'belt.radius_m': 0.4})
    assert [r.successful for r in results] == [False, True]          # what ros2 param load does
    assert ros.set_parameters('/param_test', {'belt.radius_m': 0.3})[0].successful
    loaded = tyre_wave('load', str(joint))
    assert loaded.returncode == 0 and 'atomically' in loaded.stdout, loaded
    assert ros.get_parameters('/param_test', ['belt.radius_m', 'cavity.hub_radius_m']) == {
        'belt.radius_m': 0.4, 'cavity.hub_radius_m': 0.35}
    # Jointly invalid: nothing changes, one line with the node's reason, exit 2.
    joint.write_text('/**:\n  ros__parameters:\n    cavity:\n      hub_radius_m: 0.5\n    pressure_pa: 150000\n')
    refused_load = tyre_wave('load', str(joint))
    assert refused_load.returncode == 2 and refused_load.stderr.count('\n') == 1, refused_load
    assert 'hub radius' in refused_load.stderr and 'nothing was changed' in refused_load.stderr
    assert ros.get_parameters('/param_test', ['pressure_pa', 'cavity.hub_radius_m']) == {
        'pressure_pa': 250000.0, 'cavity.hub_radius_m': 0.35}
    # The dump of the whole node loads back at run time (read-only values unchanged are left out).
    dump = tmp_path / 'dump.yaml'
    dump.write_text(dumped.stdout)
    assert tyre_wave('load', str(dump)).returncode == 0
    assert proc.stop() == 0, proc.output()


def test_the_node_and_the_cli_bound_params_files_alike(start_node, tmp_path, capsys):
    """One file serves the node and every CLI command (docs/parameters.md), so both refuse the same sizes.

    The CLI read up to 1 MiB while the node stopped at 256 kB: a 300 kB file (a long comment block, say)
    ran ``tyre-wave stiffness`` but not the node.
    """
    from tyre_wave_ros.cli.main import main
    from tyre_wave_ros.model.parameters import MAX_PARAMETER_FILE_BYTES
    from tyre_wave_ros.ros.params_file import MAX_FILE_BYTES

    assert MAX_FILE_BYTES == MAX_PARAMETER_FILE_BYTES
    base = DEFAULT_CONFIG.read_text()
    big = tmp_path / 'commented.yaml'
    big.write_text(base + '# ' + 'x' * (MAX_FILE_BYTES - len(base.encode()) + 10) + '\n')
    assert MAX_FILE_BYTES < big.stat().st_size < MAX_FILE_BYTES + 100
    refused(start_node('--params-file', str(big)), str(big), f'at most {MAX_FILE_BYTES // 1024} kB')
    assert main(['stiffness', '--config', str(big), '--quantity', 'sidewall_vertical_input',
                 '--frequencies-hz', '10']) == 2
    err = capsys.readouterr().err
    assert str(big) in err and f'larger than {MAX_FILE_BYTES} bytes (at most {MAX_FILE_BYTES // 1024} kB)' in err, err
    small = tmp_path / 'commented_small.yaml'       # 100 bytes under the bound: both read it
    small.write_text(base + '# ' + 'x' * (MAX_FILE_BYTES - len(base.encode()) - 100) + '\n')
    assert main(['stiffness', '--config', str(small), '--quantity', 'sidewall_vertical_input',
                 '--frequencies-hz', '10']) == 0
    capsys.readouterr()
    proc = start_node('--params-file', str(small))
    deadline = time.monotonic() + 60
    while 'loaded tyre' not in proc.output() and proc.proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    assert 'loaded tyre' in proc.output(), proc.output()
    assert proc.stop() == 0, proc.output()
