"""``tyre-wave fit`` reports and keeps its uncertainty; ``stiffness``, ``force-psd`` and ``validate`` band with it.

The params file with the uncertainty block is also given to the real node
(a subprocess over DDS on loopback), which must start and answer for the
fitted tyre as from a file without the block.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from helpers.bag import make_bag, one_line_error, run_cli
from helpers.paths import DEFAULT_CONFIG, REPO
from tyre_wave_ros.cli.main import main
from tyre_wave_ros.model import load_tyre_yaml, quantities
from tyre_wave_ros.model.uncertainty import UNCERTAINTY_BLOCK, read_uncertainty

#: Over 10 s in all: make test leaves it to .ci/run (and make test-all).
pytestmark = pytest.mark.long

HUB = 'hub_force_per_displacement'
FRONT_LEFT = REPO / 'config' / 'front_left.yaml'
PAIR = ['pressure_pa', 'sidewall.shear_modulus_pa']


def _measured(path: Path, f: np.ndarray, column: str | None = None, values: np.ndarray | None = None,
              quantity: str = HUB, noise_db: float = 0.0, seed: int = 0) -> Path:
    """Write the front-left tyre's ``quantity`` as a measurement CSV, with optional noise and an extra column."""
    h = quantities.evaluate(quantity, load_tyre_yaml(FRONT_LEFT), f)[0]
    h = h * 10 ** (np.random.default_rng(seed).normal(0.0, noise_db, f.size) / 20)
    lines = ['frequency_hz,real,imag' + (f',{column}' if column else '')]
    for i in range(f.size):
        lines.append(f'{float(f[i])!r},{float(h[i].real)!r},{float(h[i].imag)!r}'
                     + (f',{float(values[i])!r}' if column else ''))
    path.write_text('\n'.join(lines) + '\n')
    return path


@pytest.fixture(scope='module')
def fitted(tmp_path_factory) -> Path:
    """Fit pressure and shear modulus to a noisy front-left measurement with 0.3 dB standard errors."""
    tmp = tmp_path_factory.mktemp('fit')
    f = np.geomspace(10.0, 1000.0, 30)
    measured = _measured(tmp / 'measured.csv', f, 'std_db', np.full(f.size, 0.3), noise_db=0.3, seed=1)
    out = tmp / 'fitted.yaml'
    assert main(['fit', '--config', str(DEFAULT_CONFIG), '--measured', HUB, str(measured), '--parameter', *PAIR,
                 '--out', str(out), '--quiet']) == 0
    return out


def _csv(text: str) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(text)))


def test_fit_prints_the_uncertainty_and_keeps_it_in_the_file(fitted, capsys, tmp_path):
    f = np.geomspace(10.0, 1000.0, 30)
    measured = _measured(tmp_path / 'm.csv', f, 'std_db', np.full(f.size, 0.3), noise_db=0.3, seed=1)
    assert main(['fit', '--config', str(DEFAULT_CONFIG), '--measured', HUB, str(measured), '--parameter', *PAIR,
                 '--quiet', '--confidence', '0.9']) == 0
    out = capsys.readouterr().out
    assert 'uncertainty (delta method on the Jacobian at the optimum; absolute' in out
    assert re.search(r'pressure_pa\s+standard deviation [0-9.e+]+ \([0-9.]+ %\), 90 % interval', out)
    assert 'condition number of the Jacobian:' in out and 'correlation:' in out
    assert 'not determined' not in out
    unc = read_uncertainty(fitted)
    tyre = load_tyre_yaml(fitted)        # the loader reads the tyre and leaves the block alone
    assert unc.names == tuple(PAIR) and unc.mismatches(tyre) == [] and unc.absolute_errors
    assert unc.determined == (True, True)
    low, high = unc.intervals(0.95)['pressure_pa']
    assert low < 2.2e5 < high            # the front-left tyre's pressure


def test_fit_names_what_the_data_do_not_determine(tmp_path, capsys):
    f = np.geomspace(10.0, 40.0, 12)
    measured = _measured(tmp_path / 'low.csv', f, 'std_db', np.full(f.size, 0.5))
    assert main(['fit', '--config', str(DEFAULT_CONFIG), '--measured', HUB, str(measured), '--parameter',
                 'pressure_pa', 'cavity.loss_factor', '--quiet']) == 0
    out = capsys.readouterr().out
    assert 'not determined by the data: cavity.loss_factor' in out
    assert re.search(r'cavity.loss_factor\s+standard deviation .* - not determined by the data', out)


def test_coherence_column_weighs_the_fit(tmp_path, capsys):
    f = np.geomspace(10.0, 1000.0, 30)
    g2 = np.full(f.size, 0.98)
    with_coherence = _measured(tmp_path / 'c.csv', f, 'coherence', g2, noise_db=0.3, seed=2)
    args = ['fit', '--config', str(DEFAULT_CONFIG), '--measured', HUB, str(with_coherence), '--parameter', *PAIR,
            '--quiet']
    assert main(args + ['--averages', '40', '--out', str(tmp_path / 'a.yaml')]) == 0
    text = with_coherence.read_text().splitlines()
    (tmp_path / 'n.csv').write_text('\n'.join([text[0] + ',averages'] + [line + ',160' for line in text[1:]]) + '\n')
    assert main(['fit', '--config', str(DEFAULT_CONFIG), '--measured', HUB, str(tmp_path / 'n.csv'), '--parameter',
                 *PAIR, '--quiet', '--out', str(tmp_path / 'b.yaml')]) == 0
    a, b = read_uncertainty(tmp_path / 'a.yaml'), read_uncertainty(tmp_path / 'b.yaml')
    assert a.absolute_errors and b.absolute_errors
    # four times the averages: half the random error, half the standard deviations
    np.testing.assert_allclose(b.fit_standard_deviations, a.fit_standard_deviations / 2, rtol=1e-3)
    capsys.readouterr()


@pytest.mark.parametrize(('column', 'value', 'extra', 'needle'), [
    ('coherence', 0.9, [], 'a coherence column needs the number of averages'),
    ('coherence', 1.0, ['--averages', '10'], r'coherence\[3\] = 1.0 is not allowed.*\(row 5\)'),
    ('std_db', -0.1, [], r'std_db\[3\] = -0.1 is not allowed'),
    ('averages', 5.0, [], 'an averages column but no coherence column'),
])
def test_bad_error_columns_are_one_line(tmp_path, column, value, extra, needle):
    f = np.geomspace(10.0, 1000.0, 8)
    values = np.full(f.size, 0.5 if column != 'averages' else 5.0)
    values[3] = value
    path = _measured(tmp_path / 'bad.csv', f, column, values)
    proc = run_cli('fit', '--measured', HUB, str(path), '--parameter', 'pressure_pa', '--quiet', *extra)
    assert proc.returncode == 2
    line = one_line_error(proc.stderr)
    assert re.search(needle, line) and str(path) in line


def test_stiffness_bands_are_columns_around_the_values(fitted, capsys):
    f = [10.0, 100.0, 228.0, 400.0]
    args = ['stiffness', '--uncertainty', str(fitted), '--quantity', HUB, '--frequencies-hz', *map(str, f)]
    assert main(args + ['--format', 'csv']) == 0
    rows = _csv(capsys.readouterr().out)
    assert list(rows[0])[-5:] == ['level_db', 'level_lower_db', 'level_upper_db', 'phase_lower_rad',
                                  'phase_upper_rad']
    for r in rows:
        level = 20 * math.log10(float(r['modulus']))
        assert float(r['level_db']) == pytest.approx(level, abs=1e-6)
        assert float(r['level_lower_db']) < level < float(r['level_upper_db'])
        assert float(r['phase_lower_rad']) < float(r['phase_rad']) < float(r['phase_upper_rad'])
    assert main(args + ['--format', 'json', '--confidence', '0.5']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['uncertainty']['confidence'] == 0.5 and out['uncertainty']['method'] == 'delta'
    assert out['uncertainty']['parameters'] == PAIR
    narrow = np.array(out['level_upper_db']) - np.array(out['level_lower_db'])
    wide = np.array([float(r['level_upper_db']) - float(r['level_lower_db']) for r in rows])
    np.testing.assert_allclose(narrow / wide, 0.6745 / 1.96, rtol=1e-3)        # normal quantiles (absolute errors)
    assert main(args) == 0
    table = capsys.readouterr().out.splitlines()
    assert table[0].startswith('# 95 % bands (delta)') and 'lower_db' in table[1]


def test_stiffness_monte_carlo_bands_in_one_process(fitted, capsys):
    args = ['stiffness', '--uncertainty', str(fitted), '--quantity', HUB, '--frequencies-hz', '10', '100',
            '--format', 'json', '--uncertainty-method', 'montecarlo', '--samples', '300', '--seed', '4']
    assert main(args) == 0
    first = json.loads(capsys.readouterr().out)
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out) == first          # the same seed, the same bands
    assert first['uncertainty']['samples'] == 300 and first['uncertainty']['seed'] == 4
    assert all(lo < level < hi for lo, level, hi in zip(first['level_lower_db'], first['level_db'],
                                                          first['level_upper_db'], strict=True))


@pytest.mark.parametrize(('extra', 'needle'), [
    (['--uncertainty-method', 'montecarlo'], '--uncertainty-method needs --uncertainty FITTED.yaml'),
    (['--uncertainty', str(DEFAULT_CONFIG)], 'no "tyre_wave_uncertainty: ros__parameters:" block'),
    (['--uncertainty', 'FITTED', '--config', str(DEFAULT_CONFIG)], 'pressure_pa is 200000 there but'),
    (['--uncertainty', 'FITTED', '--workers', '1'], '--workers and --scheduler are for --uncertainty-method'),
    (['--uncertainty', 'FITTED', '--confidence', '1.5'], 'expected a number between 0 and 1'),
])
def test_bad_band_options_are_one_line(fitted, extra, needle):
    extra = [str(fitted) if e == 'FITTED' else e for e in extra]
    proc = run_cli('stiffness', '--quantity', HUB, '--frequencies-hz', '10', *extra)
    assert proc.returncode == 2
    assert needle in one_line_error(proc.stderr)


def test_force_psd_bands_in_every_output(fitted, tmp_path, capsys):
    out = tmp_path / 'psd'
    assert main(['force-psd', '--uncertainty', str(fitted), '--road-class', 'B', '--speed-kmh', '80',
                 '--log-range', '10', '3500', '400', '--out', str(out), '--format', 'csv']) == 0
    printed = capsys.readouterr().out
    assert (out / 'bands.csv').read_text() == printed
    bands = _csv(printed)
    assert list(bands[0])[-2:] == ['level_lower_db', 'level_upper_db']
    covered = [r for r in bands if r['level_db']]
    assert covered and all(float(r['level_lower_db']) < float(r['level_db']) < float(r['level_upper_db'])
                           for r in covered)
    per_bin = _csv((out / 'force_psd.csv').read_text())
    assert all(float(r['total_level_lower_db']) < float(r['total_level_db']) < float(r['total_level_upper_db'])
               for r in per_bin)
    summary = json.loads((out / 'force_psd.json').read_text())
    assert summary['uncertainty']['file'] == str(fitted)
    assert len(summary['uncertainty']['total_level_lower_db']) == len(per_bin)
    assert all((b['level_lower_db'] is None) == (b['level_db'] is None) for b in summary['bands'])
    assert (out / 'force_psd.png').stat().st_size > 0
    # Without --uncertainty the outputs keep their columns.
    assert main(['force-psd', '--config', str(fitted), '--road-class', 'B', '--speed-kmh', '80', '--log-range',
                 '10', '3500', '400', '--format', 'csv']) == 0
    assert capsys.readouterr().out.splitlines()[0] == 'nominal_hz,lower_hz,upper_hz,rms_n,level_db'


def test_validate_bands_in_the_report(fitted, tmp_path, capsys):
    bag = make_bag(tmp_path / 'bag', messages=6, bins=256)
    capsys.readouterr()
    out = tmp_path / 'out'
    assert main(['validate', str(bag), '--uncertainty', str(fitted), '--out', str(out)]) == 0
    printed = capsys.readouterr().out
    assert re.search(r'predicted overall level [0-9.]+ dB re 1 N\^2, 95 % band [0-9.]+ \.\. [0-9.]+ dB \(delta\)',
                     printed)
    rows = _csv((out / 'bands.csv').read_text())
    assert list(rows[0])[-2:] == ['level_pred_lower_db', 'level_pred_upper_db']
    full = [r for r in rows if r['level_pred_db']]
    assert full and all(float(r['level_pred_lower_db']) < float(r['level_pred_db']) < float(r['level_pred_upper_db'])
                        for r in full)
    report = json.loads((out / 'report.json').read_text())
    u = report['uncertainty']
    assert u['overall_level_pred_lower_db'] < u['overall_level_pred_db'] < u['overall_level_pred_upper_db']
    assert u['level_diff_lower_db'] < report['overall']['level_diff_db'] < u['level_diff_upper_db']
    assert '## Prediction uncertainty' in (out / 'report.md').read_text()
    # The same bag without --uncertainty: bands.csv as before (what campaigns compare byte for byte).
    plain = tmp_path / 'plain'
    assert main(['validate', str(bag), '--config', str(fitted), '--out', str(plain)]) == 0
    assert list(_csv((plain / 'bands.csv').read_text())[0])[-1] == 'level_diff_db'
    assert 'uncertainty' not in json.loads((plain / 'report.json').read_text())
    capsys.readouterr()


def test_validate_bad_uncertainty_leaves_nothing(fitted, tmp_path):
    bag = make_bag(tmp_path / 'bag', messages=2, bins=64)
    out = tmp_path / 'out'
    proc = run_cli('validate', str(bag), '--uncertainty', str(DEFAULT_CONFIG), '--out', str(out))
    assert proc.returncode == 2 and 'no "tyre_wave_uncertainty' in one_line_error(proc.stderr)
    assert not out.exists()


@pytest.mark.ros
def test_the_node_starts_on_a_fitted_file_and_ignores_the_block(fitted, start_node, rclpy_context):
    """The block is for no node: tyre_wave_node starts on the file and serves the fitted tyre."""
    from rclpy.node import Node

    from helpers.node import call, wait_for_service
    from tyre_wave_interfaces.srv import GetDynamicStiffness

    assert UNCERTAINTY_BLOCK in fitted.read_text()
    proc = start_node('--params-file', str(fitted))
    node = Node('probe_fitted', context=rclpy_context, start_parameter_services=False)
    try:
        client = node.create_client(GetDynamicStiffness, proc.service_name())
        wait_for_service(node, client, proc)
        f = [10.0, 228.0]
        answer = call(node, client, GetDynamicStiffness.Request(quantity=HUB, frequencies_hz=f))
        assert answer.success, answer.message
        expected = quantities.evaluate(HUB, load_tyre_yaml(fitted), f)[0]
        np.testing.assert_allclose(np.array(answer.value.real) + 1j * np.array(answer.value.imag), expected,
                                   rtol=1e-9)
    finally:
        node.destroy_node()
    assert proc.stop() == 0


def _doc_commands() -> list[str]:
    text = (REPO / 'docs' / 'uncertainty.md').read_text()
    blocks = re.findall(r'```sh\n(.*?)```', text, re.S)
    return [line for block in blocks for line in block.replace('\\\n', ' ').splitlines() if line.strip()]


@pytest.mark.long
@pytest.mark.slow
def test_the_worked_example_of_the_docs_runs_as_written(tmp_path):
    """Every command of docs/uncertainty.md, in order, in a fresh folder with the checkout's config/."""
    (tmp_path / 'config').symlink_to(REPO / 'config')
    env = dict(os.environ, PATH=f'{Path(sys.executable).parent}{os.pathsep}{os.environ["PATH"]}')
    shown = re.search(r'The fit prints:\n\n```console\n(.*?)```', (REPO / 'docs' / 'uncertainty.md').read_text(),
                      re.S).group(1)
    commands = _doc_commands()
    assert len(commands) >= 10 and shutil.which('tyre-wave', path=env['PATH'])
    for command in commands:
        proc = subprocess.run(['bash', '-c', command], cwd=tmp_path, env=env, capture_output=True, text=True,
                              timeout=600)
        assert proc.returncode == 0, (command, proc.stderr)
        if ' --parameter pressure_pa sidewall.shear_modulus_pa --out fitted.yaml' in command:
            assert shown in proc.stdout         # the output the docs show is the command's
        if 'cavity.loss_factor' in command and command.startswith('tyre-wave fit'):
            assert 'not determined by the data: cavity.loss_factor' in proc.stdout
    assert (tmp_path / 'out' / 'validate' / 'report.md').read_text().count('## Prediction uncertainty') == 1


def test_multistart_prints_the_spread_beside_the_delta_method(tmp_path, capsys):
    """``fit --starts K``: each parameter's standard deviation and the spread of the starts at the best cost."""
    from tyre_wave_ros.cli.fit import print_multistart
    from tyre_wave_ros.model.fitting import Measurement
    from tyre_wave_ros.model.multistart import run_multistart

    f = np.geomspace(10.0, 1000.0, 30)
    h = quantities.evaluate(HUB, load_tyre_yaml(FRONT_LEFT), f)[0]
    start = load_tyre_yaml(DEFAULT_CONFIG)
    bounds = {'pressure_pa': (1.5e5, 3e5), 'sidewall.shear_modulus_pa': (1.5e6, 4e6)}
    result = run_multistart(start, [Measurement(HUB, f, h, std_db=np.full(f.size, 0.3))], PAIR, starts=3, seed=0,
                            bounds=bounds)
    best = result.result.uncertainty
    for name, sd in zip(PAIR, best.standard_deviations, strict=True):
        assert result.spread[name]['standard_deviation'] == sd
    print_multistart(result, PAIR)
    out = capsys.readouterr().out
    for name in PAIR:
        assert re.search(rf'{re.escape(name)}\s+standard deviation .*; starts at the best cost: \S+ \.\. \S+', out)


def test_psd_validate_and_force_psd_give_the_same_band_limits(fitted, tmp_path, capsys):
    """One DisplacementPsd message through validate, the same PSD through force-psd: two paths, one answer."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from tyre_wave_ros.bag.messages import header_message
    from tyre_wave_ros.bag.typestore import DISPLACEMENT_PSD, typestore
    from tyre_wave_ros.signal import road_psd_temporal

    f = np.arange(5.0, 3600.0, 5.0)            # uniform, covering every band 20 Hz .. 3.15 kHz
    road = road_psd_temporal(f, 20.0, 'B')
    store = typestore()
    with Writer(tmp_path / 'bag', version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conn = writer.add_connection('/contact_patch/displacement_psd', DISPLACEMENT_PSD, typestore=store)
        msg = store.types[DISPLACEMENT_PSD](header=header_message(store, 10**18, 'rig'), frequencies_hz=f,
                                            psd_m2_per_hz=road, averages=8, window='hann')
        writer.write(conn, 10**18, store.serialize_cdr(msg, DISPLACEMENT_PSD))
    (tmp_path / 'psd.csv').write_text('frequency_hz,psd_m2_per_hz\n'
                                      + ''.join(f'{a!r},{b!r}\n' for a, b in zip(f.tolist(), road.tolist(),
                                                                                 strict=True)))
    assert main(['validate', str(tmp_path / 'bag'), '--topic', '/contact_patch/displacement_psd', '--uncertainty',
                 str(fitted), '--out', str(tmp_path / 'out'), '--no-plots']) == 0
    capsys.readouterr()
    validate = _csv((tmp_path / 'out' / 'bands.csv').read_text())
    assert main(['force-psd', '--psd-csv', str(tmp_path / 'psd.csv'), '--uncertainty', str(fitted), '--format',
                 'csv']) == 0
    force = _csv(capsys.readouterr().out)
    assert len(validate) == len(force) == 23
    for v, p in zip(validate, force, strict=True):
        assert float(v['level_pred_db']) == pytest.approx(float(p['level_db']), abs=1e-4)
        assert float(v['level_pred_lower_db']) == pytest.approx(float(p['level_lower_db']), abs=1e-4)
        assert float(v['level_pred_upper_db']) == pytest.approx(float(p['level_upper_db']), abs=1e-4)
        assert float(p['level_upper_db']) - float(p['level_lower_db']) > 1e-3       # not empty bands
