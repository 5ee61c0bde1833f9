"""``tyre-wave time-response`` of a CSV: the library filter's samples in a CSV and a plot; bad inputs refused.

The test of a CSV run builds the 10 kHz filter of the default tyre (seconds: marked long); the refusals
come before any filter and are fast.  Bags: test/bag/test_time_samples.py.
"""

from __future__ import annotations

import csv

import numpy as np
import pytest

from tyre_wave_ros.cli.main import main

RATE_HZ = 10_000.0
COLUMNS = ['time_s', 'displacement_m', 'contact_patch_n', 'free_belt_n', 'free_acoustic_n', 'forced_acoustic_n',
           'circumferential_n', 'total_n']


def _write_csv(path, t, x) -> None:
    with path.open('w') as fh:
        fh.write('time_s,displacement_m\n')
        fh.writelines(f'{a:.17g},{b:.17g}\n' for a, b in zip(t, x, strict=True))


@pytest.mark.long
def test_csv_gives_the_library_filter_samples(tmp_path, capsys):
    from tyre_wave_ros.model.parameters import default_tyre
    from tyre_wave_ros.model.time_domain import HubForceFilter

    n = 8000
    t = 0.25 + np.arange(n) / RATE_HZ
    x = 1e-3 * np.sin(2 * np.pi * 87.0 * t) + 2e-4 * np.random.default_rng(3).standard_normal(n)
    _write_csv(tmp_path / 'in.csv', t, x)
    assert main(['time-response', str(tmp_path / 'in.csv'), '--out', str(tmp_path / 'out')]) == 0, \
        capsys.readouterr().err
    with (tmp_path / 'out' / 'force_samples.csv').open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == COLUMNS
    values = np.array(rows[1:], dtype=float)
    assert values.shape == (n, len(COLUMNS))
    np.testing.assert_allclose(values[:, 0], t, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(values[:, 1], x)
    expected = HubForceFilter(default_tyre(), RATE_HZ).process(x)
    scale = np.max(np.abs(expected.total))
    for k, name in enumerate(COLUMNS[2:], start=2):
        np.testing.assert_allclose(values[:, k], getattr(expected, name[:-2]), rtol=0, atol=1e-12 * scale,
                                   err_msg=name)
    assert (tmp_path / 'out' / 'force_samples.png').stat().st_size > 1000
    assert not (tmp_path / 'out' / 'force_samples').exists()            # a bag only for a bag input


def test_non_uniform_csv_is_refused_in_one_line(tmp_path, capsys):
    t = np.arange(100) / RATE_HZ
    t[50] += 0.3 / RATE_HZ
    _write_csv(tmp_path / 'in.csv', t, np.zeros(100))
    assert main(['time-response', str(tmp_path / 'in.csv'), '--out', str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'uniformly sampled' in err and 'row 52' in err, err
    assert not (tmp_path / 'out').exists()


def test_non_finite_displacement_is_refused(tmp_path, capsys):
    (tmp_path / 'in.csv').write_text('time_s,displacement_m\n0,0\n0.0001,nan\n0.0002,0\n')
    assert main(['time-response', str(tmp_path / 'in.csv'), '--out', str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err
    assert 'displacement_m in row 3' in err, err
    assert not (tmp_path / 'out').exists()


def test_output_over_the_input_is_refused(tmp_path, capsys):
    _write_csv(tmp_path / 'force_samples.csv', np.arange(10) / RATE_HZ, np.zeros(10))
    before = (tmp_path / 'force_samples.csv').read_text()
    assert main(['time-response', str(tmp_path / 'force_samples.csv'), '--out', str(tmp_path)]) == 2
    assert 'force_samples.csv' in capsys.readouterr().err
    assert (tmp_path / 'force_samples.csv').read_text() == before


def test_help_names_the_outputs(capsys):
    with pytest.raises(SystemExit):
        main(['time-response', '--help'])
    out = capsys.readouterr().out
    assert 'force_samples.csv' in out and 'time_s,displacement_m' in out
