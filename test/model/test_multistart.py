"""Multi-start fits: seeded start points over the bounds, best kept, spread across the best starts, CLI on Dask."""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest

from helpers.bag import run_cli
from helpers.paths import DEFAULT_CONFIG
from tyre_wave_ros.cli.fit import print_multistart
from tyre_wave_ros.cli.main import main
from tyre_wave_ros.cli.model import read_spectrum_csv
from tyre_wave_ros.model import quantities
from tyre_wave_ros.model.fitting import FitError, Measurement
from tyre_wave_ros.model.multistart import StartOutcome, run_multistart, start_points, summarise
from tyre_wave_ros.model.parameters import default_tyre, load_tyre_yaml

TOY = 'test_multistart_toy_oscillator'
F = np.geomspace(5.0, 500.0, 60)
G, T, ETA = 'sidewall.shear_modulus_pa', 'sidewall.thickness_m', 'sidewall.loss_factor_shear'


def _toy(tyre, f):
    """One-degree-of-freedom oscillator whose stiffness depends on G and t only through G t (not the paper)."""
    sw = tyre.sidewall
    k = sw.shear_modulus_pa * sw.thickness_m * (1 + 1j * sw.loss_factor_shear)
    return k - (2 * np.pi * f) ** 2 * sw.mass_per_area_kg_per_m2 * sw.length_m


@pytest.fixture(scope='module', autouse=True)
def toy_quantity():
    quantities.names()
    quantities.register(TOY, 'N/m^2', 'test oscillator')(_toy)
    yield
    quantities._REGISTRY.pop(TOY)


def test_start_points_are_seeded_latin_hypercube_on_log_scale():
    tyre = default_tyre()
    bounds = {G: (1e5, 1e8), ETA: (0.0, 0.5)}
    points = start_points(tyre, [G, ETA], 9, seed=3, bounds=bounds)
    assert points[0] == {G: 2.5e6, ETA: 0.1}                  # the given tyre first
    assert points == start_points(tyre, [G, ETA], 9, seed=3, bounds=bounds)
    assert points[1:] != start_points(tyre, [G, ETA], 9, seed=4, bounds=bounds)[1:]
    g = np.array([p[G] for p in points[1:]])
    eta = np.array([p[ETA] for p in points[1:]])
    assert ((1e5 <= g) & (g <= 1e8)).all() and ((0 <= eta) & (eta <= 0.5)).all()
    # Latin hypercube: one point in each of the 8 strata of log10 G (3 decades) and of eta (linear, from 0).
    assert sorted(np.floor((np.log10(g) - 5) / 3 * 8).astype(int)) == list(range(8))
    assert sorted(np.floor(eta / 0.5 * 8).astype(int)) == list(range(8))
    with pytest.raises(FitError, match='>= 1'):
        start_points(tyre, [G], 0, seed=0)


def test_identifiable_parameters_come_out_the_same_from_every_start():
    start = default_tyre()
    truth = start.replace(sidewall__shear_modulus_pa=3.2e6, sidewall__loss_factor_shear=0.17)
    measured = [Measurement(TOY, F, _toy(truth, F))]
    result = run_multistart(start, measured, [G, ETA], starts=5, seed=1, bounds={G: (1e6, 1e7), ETA: (0.05, 0.5)})
    assert len(result.at_best) == 5, [o.result.rms_level_error_db for o in result.outcomes]
    assert result.result.fitted[G] == pytest.approx(3.2e6, rel=1e-5)
    assert result.spread[G]['relative'] < 1e-4 and result.spread[ETA]['relative'] < 1e-3


def test_a_product_only_identifiable_pair_spreads_at_equal_cost():
    """|k| depends on G and t only as G t: from different starts the fits land at different G, same G t."""
    start = default_tyre()
    truth = start.replace(sidewall__shear_modulus_pa=3.2e6)
    measured = [Measurement(TOY, F, _toy(truth, F))]
    result = run_multistart(start, measured, [G, T], starts=6, seed=2, bounds={G: (1e5, 1e8), T: (1e-3, 5e-2)})
    at_best = [o for o in result.outcomes if o.index in result.at_best]
    assert len(at_best) >= 3
    products = [o.result.fitted[G] * o.result.fitted[T] for o in at_best]
    assert products == pytest.approx([3.2e6 * 0.0085] * len(products), rel=1e-4)
    assert result.spread[G]['relative'] > 0.5   # G alone is not identified
    assert result.result.rms_level_error_db == min(o.result.rms_level_error_db for o in result.outcomes)


def test_summarise_needs_one_fitted_start():
    with pytest.raises(FitError, match='no start could be fitted.*bad start'):
        summarise([StartOutcome(0, {G: 1.0}, None, 'bad start')], [G])


def _stiffness_csv(tmp_path, name: str, config, log_range: tuple[str, str, str]) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(['stiffness', '--config', str(config), '--quantity', 'sidewall_vertical_input', '--log-range',
                     *log_range, '--format', 'csv']) == 0
    path = tmp_path / name
    path.write_text(out.getvalue())
    return str(path)


@pytest.fixture(scope='module')
def two_runs(tmp_path_factory):
    """Two "runs" of one tyre (axial stiffness 6e6 N/m), measured on different frequency grids."""
    tmp_path = tmp_path_factory.mktemp('runs')
    truth = tmp_path / 'truth.yaml'
    truth.write_text(DEFAULT_CONFIG.read_text().replace('axial_stiffness_n_per_m: 4.5e6',
                                                        'axial_stiffness_n_per_m: 6.0e6'))
    return (_stiffness_csv(tmp_path, 'run1.csv', truth, ('5', '800', '40')),
            _stiffness_csv(tmp_path, 'run2.csv', truth, ('7', '600', '30')))


def test_fit_one_tyre_to_several_runs(tmp_path, two_runs):
    run1, run2 = two_runs
    out = tmp_path / 'fitted.yaml'
    proc = run_cli('fit', '--config', str(DEFAULT_CONFIG), '--measured', 'sidewall_vertical_input', run1,
                   '--measured', 'sidewall_vertical_input', run2, '--parameter', 'sidewall.axial_stiffness_n_per_m',
                   '--out', str(out), '--quiet')
    assert proc.returncode == 0, proc.stderr
    # Both runs are in the fit (a repeated --measured used to replace the first), each with its own error.
    assert f'rms level error of sidewall_vertical_input ({run1}): 0.000 dB' in proc.stdout
    assert f'rms level error of sidewall_vertical_input ({run2}): 0.000 dB' in proc.stdout
    assert load_tyre_yaml(out).sidewall.axial_stiffness_n_per_m == pytest.approx(6.0e6, rel=1e-4)


@pytest.mark.long
@pytest.mark.slow
def test_multistart_cli_on_local_dask_is_reproducible(tmp_path, two_runs, capsys):
    """The CLI on a 2-worker LocalCluster prints exactly what the same seeded fits give run one after another."""
    run1, run2 = two_runs
    names = ['sidewall.axial_stiffness_n_per_m', 'sidewall.shear_modulus_pa']
    bounds = {'sidewall.shear_modulus_pa': (1e6, 1e7), 'sidewall.axial_stiffness_n_per_m': (1e6, 2e7)}
    args = ['fit', '--config', str(DEFAULT_CONFIG), '--measured', 'sidewall_vertical_input', run1,
            'sidewall_vertical_input', run2, '--parameter', *names, '--starts', '4', '--seed', '5']
    for name, (low, high) in bounds.items():
        args += ['--bound', name, str(low), str(high)]
    two = run_cli(*args, '--workers', '2', '--out', str(tmp_path / 'a.yaml'), timeout=300)
    assert two.returncode == 0, two.stderr
    assert 'on 2 Dask worker(s)' in two.stderr
    q = 'sidewall_vertical_input'
    measurements = [Measurement(q, *read_spectrum_csv(p), label=f'{q} ({p})') for p in (run1, run2)]
    serial = run_multistart(load_tyre_yaml(DEFAULT_CONFIG), measurements, names, starts=4, seed=5, bounds=bounds)
    capsys.readouterr()
    print_multistart(serial, names)
    assert two.stdout == capsys.readouterr().out + f'wrote {tmp_path / "a.yaml"}\n'   # same starts, same fits
    assert 'multi-start: 4 starts, 4 fitted, 0 failed' in two.stdout
    fitted = load_tyre_yaml(tmp_path / 'a.yaml')
    assert fitted.sidewall.axial_stiffness_n_per_m == pytest.approx(6.0e6, rel=1e-4)
    assert fitted.sidewall.shear_modulus_pa == pytest.approx(2.5e6, rel=1e-3)


@pytest.mark.parametrize(('extra', 'text'), [
    (['--starts', '0'], 'expected a whole number >= 1'),
    (['--bound', 'sidewall.length_m', '0.1', '0.2'], 'not one of the fitted parameters'),
    (['--bound', 'sidewall.axial_stiffness_n_per_m', '2e6', '1e6'], 'needs LOW < HIGH'),
    (['--workers', '1', '--scheduler', 'tcp://127.0.0.1:1'], 'not allowed with argument'),
    (['--starts', '2', '--scheduler', 'nohost'], 'expected a Dask scheduler address'),
])
def test_bad_multistart_arguments_exit_2(two_runs, extra, text, capsys):
    try:
        code = main(['fit', '--measured', 'sidewall_vertical_input', two_runs[0], '--parameter',
                     'sidewall.axial_stiffness_n_per_m', '--quiet', *extra])
    except SystemExit as exc:   # argparse
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and 'Traceback' not in err, err
    assert text in err and len(err.strip().splitlines()) == 1, err
