"""The model subcommands of tyre-wave: formats, exit codes, one-line errors, help, and a fit round trip."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from helpers.paths import BIN, DEFAULT_CONFIG, TABLE1_CONFIG
from tyre_wave_ros.cli.main import build_parser, main
from tyre_wave_ros.model import load_tyre_yaml, quantities


def run_cli(*args: str) -> subprocess.CompletedProcess:
    exe = BIN / 'tyre-wave'
    cmd = [str(exe)] if exe.exists() else [sys.executable, '-m', 'tyre_wave_ros.cli']
    return subprocess.run(cmd + list(args), capture_output=True, text=True, timeout=120)


def test_stiffness_json_matches_library(capsys):
    assert main(['stiffness', '--config', str(TABLE1_CONFIG), '--quantity', 'sidewall_vertical_input',
                 '--frequencies-hz', '1', '300', '2000', '--format', 'json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {'frequencies_hz', 'real', 'imag', 'unit', 'method'}
    assert out['method'] == 'exact'      # auto: 3 frequencies do not pay for a surrogate build
    expected, unit = quantities.evaluate('sidewall_vertical_input', load_tyre_yaml(TABLE1_CONFIG), [1, 300, 2000])
    assert out['unit'] == unit == 'N/m^2'
    assert out['frequencies_hz'] == [1.0, 300.0, 2000.0]
    np.testing.assert_array_equal(np.array(out['real']) + 1j * np.array(out['imag']), expected)


def test_stiffness_log_range_table_and_csv(capsys):
    assert main(['stiffness', '--quantity', 'sidewall_horizontal_transfer', '--log-range', '10', '1000', '5']) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 6 and 'frequency_hz' in lines[0] and '[N/m^2]' in lines[0]
    assert float(lines[1].split()[0]) == pytest.approx(10.0) and float(lines[-1].split()[0]) == pytest.approx(1000.0)
    assert main(['stiffness', '--quantity', 'sidewall_horizontal_transfer', '--frequencies-hz', '5', '--format',
                 'csv']) == 0
    rows = capsys.readouterr().out.splitlines()
    assert rows[0] == 'frequency_hz,real,imag,modulus,phase_rad,unit' and len(rows) == 2


@pytest.mark.parametrize(('args', 'needle'), [
    (['stiffness', '--quantity', 'nope', '--frequencies-hz', '1'], "unknown quantity 'nope'"),
    (['stiffness', '--quantity', 'sidewall_vertical_input', '--frequencies-hz', '-1'],
     'or a finite frequency from 1e-06 to 1e+06 Hz'),
    (['stiffness', '--quantity', 'sidewall_vertical_input', '--frequencies-hz', '1', 'nan'],
     '--frequencies-hz[1] = nan Hz is not allowed'),
    (['stiffness', '--quantity', 'sidewall_vertical_input', '--log-range', '100', '10', '5'], '0 < START < STOP'),
    (['stiffness', '--config', '/no/such.yaml', '--quantity', 'sidewall_vertical_input', '--frequencies-hz', '1'],
     'cannot read tyre parameter file'),
    (['stiffness', '--quantity', 'sidewall_vertical_input'], 'one of the arguments'),
    (['frobnicate'], 'invalid choice'),
])
def test_errors_are_one_line_exit_2(args, needle):
    result = run_cli(*args)
    assert result.returncode == 2, result.stderr
    assert 'Traceback' not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert needle in result.stderr


def test_python_dash_m_gives_the_same_one_line_error():
    result = subprocess.run([sys.executable, '-m', 'tyre_wave_ros.cli', 'stiffness', '--quantity', 'nope',
                             '--frequencies-hz', '1'], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and 'Traceback' not in result.stderr, result.stderr
    assert "unknown quantity 'nope'" in result.stderr


def test_help_on_every_subcommand(capsys):
    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices
    assert {'stiffness', 'figures', 'params', 'fit'} <= set(commands)
    for name in commands:
        with pytest.raises(SystemExit) as info:
            main([name, '--help'])
        assert info.value.code == 0
        assert 'usage: tyre-wave ' + name in capsys.readouterr().out


def test_stiffness_help_lists_every_quantity(capsys):
    with pytest.raises(SystemExit):
        main(['stiffness', '--help'])
    text = capsys.readouterr().out
    missing = [n for n in quantities.names() if n not in text]
    assert not missing


def test_params_lists_values(capsys):
    assert main(['params', '--config', str(DEFAULT_CONFIG)]) == 0
    out = capsys.readouterr().out
    assert "pressure_pa = 200000.0  [Pa]" in out and 'sidewall.thickness_m = 0.0085' in out


def test_fit_round_trip_through_csv(tmp_path, capsys):
    """Measured data from a stiffer side-wall (CSV written by the CLI itself) is fitted back from the default."""
    truth = tmp_path / 'truth.yaml'
    text = DEFAULT_CONFIG.read_text()
    truth.write_text(text.replace('axial_stiffness_n_per_m: 4.5e6', 'axial_stiffness_n_per_m: 6.0e6'))
    assert load_tyre_yaml(truth).sidewall.axial_stiffness_n_per_m == 6.0e6
    csv_path = tmp_path / 'measured.csv'
    assert main(['stiffness', '--config', str(truth), '--quantity', 'sidewall_vertical_input',
                 '--log-range', '5', '800', '40', '--format', 'csv']) == 0
    csv_path.write_text(capsys.readouterr().out)
    out_yaml = tmp_path / 'fitted.yaml'
    assert main(['fit', '--config', str(DEFAULT_CONFIG), '--measured', 'sidewall_vertical_input', str(csv_path),
                 '--parameter', 'sidewall.axial_stiffness_n_per_m', '--out', str(out_yaml), '--quiet']) == 0
    fitted = load_tyre_yaml(out_yaml)
    # Noise-free data from the same model; CSV values carry 10 significant digits.
    assert fitted.sidewall.axial_stiffness_n_per_m == pytest.approx(6.0e6, rel=1e-4)
    assert fitted.replace(sidewall__axial_stiffness_n_per_m=4.5e6) == load_tyre_yaml(DEFAULT_CONFIG)
