"""``tyre-wave call-stiffness`` and ``send-spectrum`` against the real node, as subprocesses over DDS."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from helpers.node import managed_node
from helpers.paths import BIN, DEFAULT_CONFIG, REPO

pytestmark = pytest.mark.ros

NS = '/cli_test'
EXAMPLE_CSV = REPO / 'docs' / 'example_displacement_spectrum.csv'


def tyre_wave(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    exe = BIN / 'tyre-wave'
    cmd = [str(exe)] if exe.exists() else [sys.executable, '-m', 'tyre_wave_ros.cli']
    return subprocess.run([*cmd, *args], capture_output=True, text=True, cwd=REPO, timeout=timeout)


def assert_one_line_error(result: subprocess.CompletedProcess, *fragments: str) -> None:
    assert result.returncode == 2, result
    assert result.stdout == '', result.stdout
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


@pytest.fixture(scope='module')
def node(ros_domain_id):
    # config/default_tyre.yaml is keyed 'tyre_wave_node:'; the node reads it in a namespace too.
    yield from managed_node(['--params-file', str(DEFAULT_CONFIG), '-p', 'surrogate.enabled:=false'], NS)


def test_call_stiffness_prints_the_library_values(node):
    from tyre_wave_ros.model import default_tyre, quantities

    name = quantities.names()[-1]
    freqs = ['300', '20', '0', '20']
    result = tyre_wave('call-stiffness', '--namespace', NS, '--quantity', name, '--frequencies-hz', *freqs,
                       '--format', 'json', '--timeout', '20')
    assert result.returncode == 0, result.stderr + node.output()
    data = json.loads(result.stdout)
    expected, unit = quantities.evaluate(name, default_tyre(), [float(f) for f in freqs])
    assert data['frequencies_hz'] == [float(f) for f in freqs] and data['unit'] == unit
    np.testing.assert_allclose(np.asarray(data['real']) + 1j * np.asarray(data['imag']), expected, rtol=1e-12)
    table = tyre_wave('call-stiffness', '--namespace', NS.strip('/'), '--quantity', name, '--log-range', '10', '100',
                      '3', '--timeout', '20')
    assert table.returncode == 0, table.stderr
    lines = table.stdout.splitlines()
    assert lines[0].split()[:2] == ['frequency_hz', 'real'] and len(lines) == 4


def test_call_stiffness_passes_the_nodes_refusal_as_one_line(node):
    result = tyre_wave('call-stiffness', '--namespace', NS, '--quantity', 'no_such_quantity',
                       '--frequencies-hz', '10', '--timeout', '20')
    assert_one_line_error(result, f'{NS}/get_dynamic_stiffness', "unknown quantity 'no_such_quantity'")


def test_call_stiffness_without_a_node_says_so():
    result = tyre_wave('call-stiffness', '--namespace', '/nobody_here', '--quantity', 'x', '--frequencies-hz', '1',
                       '--timeout', '1')
    assert_one_line_error(result, 'no node offers /nobody_here/get_dynamic_stiffness within 1 s',
                          'is tyre_wave_node running')


def test_send_spectrum_prints_the_library_hub_force(node):
    from tyre_wave_ros.cli.ros import read_spectrum_csv
    from tyre_wave_ros.model import default_tyre
    from tyre_wave_ros.model.hubforce import hub_force_spectrum, hub_force_transfer
    from tyre_wave_ros.ros.conversions import HUB_FORCE_FIELDS

    result = tyre_wave('send-spectrum', '--csv', str(EXAMPLE_CSV), '--namespace', NS, '--component', 'all',
                       '--format', 'json', '--frame-id', 'front_left', '--timeout', '20')
    assert result.returncode == 0, result.stderr + node.output()
    data = json.loads(result.stdout)
    f, x = read_spectrum_csv(str(EXAMPLE_CSV))
    assert data['frame_id'] == 'front_left' and data['unit'] == 'N'
    assert data['frequencies_hz'] == f.tolist()
    expected = hub_force_spectrum(hub_force_transfer(default_tyre(), f), x)
    assert set(data['components']) == {name for name, _ in HUB_FORCE_FIELDS}
    for name, attribute in HUB_FORCE_FIELDS:
        got = np.asarray(data['components'][name]['real']) + 1j * np.asarray(data['components'][name]['imag'])
        np.testing.assert_allclose(got, getattr(expected, attribute), rtol=1e-12, atol=0, err_msg=name)
    table = tyre_wave('send-spectrum', '--csv', str(EXAMPLE_CSV), '--namespace', NS, '--timeout', '20')
    assert table.returncode == 0, table.stderr
    assert table.stdout.splitlines()[0].rstrip().endswith('[N]') and len(table.stdout.splitlines()) == f.size + 1


def test_send_spectrum_without_a_node_says_so(tmp_path):
    result = tyre_wave('send-spectrum', '--csv', str(EXAMPLE_CSV), '--namespace', 'nobody_here', '--timeout', '1')
    assert_one_line_error(result, 'no node subscribes to /nobody_here/contact_patch/displacement_spectrum within 1 s')


@pytest.mark.parametrize(('content', 'fragments'), [
    ('frequency_hz,real_m\n10,1e-4\n', ['missing column(s) imag_m']),
    ('frequency_hz,real_m,imag_m\n10,1e-4,0\n20,abc,0\n', [':3: real_m', "'abc' is not a number"]),
    ('# only a comment\nfrequency_hz,real_m,imag_m\n', ['no data rows']),
    ('frequency_hz,real_m,imag_m\n10,1e-4,0\n-5,1e-4,0\n', [':3: frequency_hz = -5.0 is not allowed']),
    ('frequency_hz,real_m,imag_m\n10,nan,0\n', [':2: real_m = nan']),
    ('', ['no header row']),
], ids=['missing_column', 'not_a_number', 'no_rows', 'negative_frequency', 'nan', 'empty_file'])
def test_send_spectrum_refuses_a_bad_csv_in_one_line_before_any_ros(tmp_path, content, fragments):
    path = tmp_path / 'bad.csv'
    path.write_text(content)
    from tyre_wave_ros.cli.main import main

    # In-process and with no node anywhere: the CSV is checked before ROS is touched.
    assert main(['send-spectrum', '--csv', str(path), '--namespace', '/nobody']) == 2
    result = tyre_wave('send-spectrum', '--csv', str(path), '--timeout', '1')
    assert_one_line_error(result, str(path), *fragments)


@pytest.mark.parametrize('args', [
    ['call-stiffness', '--quantity', 'x', '--frequencies-hz', '1', '--namespace', 'bad name'],
    ['call-stiffness', '--quantity', 'x', '--frequencies-hz', '-1'],
    ['call-stiffness', '--quantity', 'x', '--frequencies-hz', '1', '--timeout', '0'],
], ids=['bad_namespace', 'negative_frequency', 'zero_timeout'])
def test_call_stiffness_refuses_bad_arguments(args, capsys):
    from tyre_wave_ros.cli.main import main

    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('tyre-wave call-stiffness: error:'), err


def test_ros_free_subcommands_do_not_import_rclpy():
    probe = ('import sys\nfrom tyre_wave_ros.cli import main as cli\ncli.build_parser()\n'
             'assert cli.main(["params"]) == 0\n'
             'bad = sorted(m for m in sys.modules if m.split(".")[0] in ("rclpy", "tyre_wave_interfaces"))\n'
             'assert not bad, bad\n')
    result = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert result.returncode == 0, result.stderr


def test_help_lists_the_ros_subcommands():
    result = tyre_wave('--help')
    assert result.returncode == 0
    assert 'call-stiffness' in result.stdout and 'send-spectrum' in result.stdout
    result = tyre_wave('send-spectrum', '--help')
    assert result.returncode == 0 and 'frequency_hz,real_m,imag_m' in result.stdout
