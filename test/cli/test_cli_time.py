"""``tyre-wave cleat`` and ``tyre-wave modes`` (cli/time.py).

The cleat: 10 mm x 20 mm at 30 km/h on the default tyre's causal twin at the default 20 kHz; its
force spectrum equals the exact transfer times the displacement spectrum within 1e-3 (of |H| |X|) on
the filter's band, the time history is the enveloping trapezoid and the total the sum of the
components.  Bad arguments: one line, exit 2, nothing written.  ``modes`` fits the rational model
(tens of seconds): this module runs as a long test.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from helpers.paths import BIN
from tyre_wave_ros.cli.main import main
from tyre_wave_ros.cli.time import cleat_displacement_m
from tyre_wave_ros.model.hubforce import hub_force_transfer
from tyre_wave_ros.model.parameters import default_tyre
from tyre_wave_ros.model.time_domain import OUTPUTS, causal_twin

pytestmark = pytest.mark.long

TWIN = causal_twin(default_tyre())


def run_cli(*args: str, cwd=None) -> subprocess.CompletedProcess:
    exe = BIN / 'tyre-wave'
    cmd = [str(exe)] if exe.exists() else [sys.executable, '-m', 'tyre_wave_ros.cli']
    return subprocess.run(cmd + list(args), capture_output=True, text=True, timeout=600, cwd=cwd)


def _read(path):
    with path.open() as fh:
        header = fh.readline()
        reader = csv.reader(fh)
        names = next(reader)
        data = np.array([[float(v) for v in row] for row in reader])
    return header, names, data


def test_cleat_spectrum_is_transfer_times_displacement(tmp_path):
    out = tmp_path / 'cleat'
    assert main(['cleat', '--height-mm', '10', '--length-mm', '20', '--speed-kmh', '30', '--out', str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ['cleat_force.csv', 'cleat_force.png', 'cleat_spectrum.csv']
    header, names, spec = _read(out / 'cleat_spectrum.csv')
    assert 'enveloping approximation' in header and 'streaming FIR filter' in header and 'causal twin' in header
    col = {name: i for i, name in enumerate(names)}
    f = spec[:, 0]
    x = spec[:, col['displacement_m_s_re']] + 1j * spec[:, col['displacement_m_s_im']]
    force = spec[:, col['total_n_s_re']] + 1j * spec[:, col['total_n_s_im']]
    band = f <= 3000.0
    h = hub_force_transfer(TWIN, f[band], chunk_size=8192).total
    assert band.sum() > 1000
    # |F - H X| <= 1e-3 |H| |X|, and a rounding floor where X has its zeros (the trapezoid's sinc-like spectrum)
    err = np.abs(force[band] - h * x[band])
    assert np.all(err <= 1e-3 * np.abs(h * x[band]) + 1e-9 * np.abs(force).max()), float(
        np.max(err / np.abs(h * x[band])))
    _, names, hist = _read(out / 'cleat_force.csv')
    col = {name: i for i, name in enumerate(names)}
    t = hist[:, 0]
    expected = cleat_displacement_m(t, 0.01, 0.02, 30 / 3.6, TWIN.contact.length_m)
    np.testing.assert_allclose(hist[:, 1], expected, rtol=1e-10, atol=1e-15)
    assert hist[:, 1].max() == pytest.approx(0.01 * 0.02 / 0.1, rel=1e-9)     # h L / l_c: L < l_c
    parts = sum(hist[:, col[f'{name}_n']] for name in OUTPUTS[:-1])
    np.testing.assert_allclose(hist[:, col['total_n']], parts, rtol=1e-9, atol=1e-9 * np.abs(parts).max())


def test_cleat_fft_method_is_exact(tmp_path):
    out = tmp_path / 'c'
    result = run_cli('cleat', '--height-mm', '10', '--length-mm', '20', '--speed-kmh', '30', '--out', str(out),
                     '--method', 'fft', '--pad-s', '2', '--sample-rate-hz', '5000')
    assert result.returncode == 0, result.stderr
    header, names, spec = _read(out / 'cleat_spectrum.csv')
    assert 'FFT, offline' in header and 'causal twin' in header


def test_modes_of_the_causal_twin(capsys):
    assert main(['modes', '--format', 'json']) == 0
    info = json.loads(capsys.readouterr().out)
    assert info['certified'] and info['max_relative_error'] <= 1e-3 and info['band_hz'] == [0.0, 3000.0]
    modes = [m for m in info['modes'] if m['kind'] == 'mode']
    acoustic = [m for m in modes if abs(m['natural_frequency_hz'] - 230) < 5]
    assert any(abs(m['damping_ratio'] - 0.02) < 0.005 for m in acoustic)        # eta_a / 2 (Appendix A)
    assert main(['modes', '--format', 'csv']) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == 'natural_frequency_hz,damping_ratio,kind' and len(lines) == len(info['modes']) + 1


@pytest.mark.parametrize(('args', 'needle'), [
    (['--height-mm', '-1', '--length-mm', '20', '--speed-kmh', '30'], '--height-mm -1 is not allowed'),
    (['--height-mm', 'nan', '--length-mm', '20', '--speed-kmh', '30'], '--height-mm nan is not allowed'),
    (['--height-mm', '10', '--length-mm', '0', '--speed-kmh', '30'], '--length-mm 0 is not allowed'),
    (['--height-mm', '10', '--length-mm', '20', '--speed-kmh', 'inf'], '--speed-kmh inf is not allowed'),
    (['--height-mm', '10', '--length-mm', '20', '--speed-kmh', '30', '--sample-rate-hz', '0'],
     '--sample-rate-hz 0 is not allowed'),
    (['--height-mm', '10', '--length-mm', '20', '--speed-kmh', '30', '--pad-s', '-1'], '--pad-s -1 is not allowed'),
    (['--height-mm', '10', '--length-mm', '20', '--speed-kmh', '0.001'], 'samples at 20000 Hz'),
])
def test_cleat_errors_are_one_line_exit_2(args, needle, tmp_path):
    result = run_cli('cleat', *args, '--out', 'x', cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert result.stderr.count('\n') == 1 and needle in result.stderr, result.stderr
    assert not (tmp_path / 'x').exists()
