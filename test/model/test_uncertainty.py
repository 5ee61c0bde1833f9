"""Uncertainty of fitted parameters and prediction bands: covariance, coverage, identifiability, delta vs Monte Carlo.

The synthetic measurements are the exact model of a known tyre (the schema's
default) with Gaussian noise of known standard deviation on the level in dB,
the noise model the fit's residuals assume.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import curve_fit, least_squares

from tyre_wave_ros.model import quantities
from tyre_wave_ros.model.fitting import Measurement, fit_tyre, level_error_db
from tyre_wave_ros.model.parameters import default_tyre, dump_tyre_yaml, load_tyre_yaml
from tyre_wave_ros.model.prediction_bands import (
    NONLINEARITY_LIMIT,
    QuantityResponse,
    delta_bands,
    draw_parameters,
    energy_band_limits,
    linearise,
    monte_carlo_bands,
    run_monte_carlo,
)
from tyre_wave_ros.model.uncertainty import (
    DB_PER_NEPER,
    MAX_RELATIVE_STD,
    UNCERTAINTY_BLOCK,
    ParameterUncertainty,
    UncertaintyError,
    coherence_std_db,
    covariance_from_jacobian,
    read_uncertainty,
    uncertainty_yaml,
)

#: Over 10 s in all: make test leaves it to .ci/run (and make test-all).
pytestmark = pytest.mark.long

SIDEWALL = 'sidewall_vertical_input'
HUB = 'hub_force_per_displacement'
PAIR = ['pressure_pa', 'sidewall.shear_modulus_pa']
F = np.geomspace(10.0, 600.0, 16)
TRUTH = default_tyre()
START = TRUTH.replace(pressure_pa=2.2e5, sidewall__shear_modulus_pa=2.2e6)


def _measure(quantity: str, f: np.ndarray, noise_db: float, seed: int, absolute: bool = False) -> Measurement:
    rng = np.random.default_rng(seed)
    values = quantities.evaluate(quantity, TRUTH, f)[0] * 10 ** (rng.normal(0.0, noise_db, f.size) / 20)
    return Measurement(quantity, f, values, std_db=np.full(f.size, noise_db) if absolute else None)


# --- the covariance at the optimum ---------------------------------------------------------------------------------

def test_covariance_is_curve_fits_pcov():
    """The same SVD cut and residual-variance scaling as scipy.optimize.curve_fit, on its own problem."""
    rng = np.random.default_rng(3)
    x = np.linspace(0.0, 4.0, 30)

    def model(x, a, b):
        return a * np.exp(-b * x)

    y = model(x, 2.5, 1.3) + rng.normal(0.0, 0.05, x.size)
    popt, pcov = curve_fit(model, x, y, p0=[1.0, 1.0], method='trf')
    res = least_squares(lambda p: model(x, *p) - y, [1.0, 1.0], method='trf')
    unc = covariance_from_jacobian(res.jac, res.fun, ['a', 'b'], [False, False], popt, [0.0, 0.0], [10.0, 10.0],
                                   absolute_errors=False)
    np.testing.assert_allclose(unc.covariance, pcov, rtol=1e-6)
    assert unc.degrees_of_freedom == 28 and unc.determined == (True, True)
    # With absolute errors (the residuals divided by sigma): no rescaling, as curve_fit(absolute_sigma=True).
    sigma = np.full(x.size, 0.05)
    _, pcov_abs = curve_fit(model, x, y, p0=[1.0, 1.0], sigma=sigma, absolute_sigma=True, method='trf')
    res = least_squares(lambda p: (model(x, *p) - y) / sigma, [1.0, 1.0], method='trf')
    unc = covariance_from_jacobian(res.jac, res.fun, ['a', 'b'], [False, False], res.x, [0.0, 0.0], [10.0, 10.0],
                                   absolute_errors=True)
    np.testing.assert_allclose(unc.covariance, pcov_abs, rtol=1e-6)
    assert unc.residual_variance == 1.0


def test_fit_reports_its_covariance_with_correlation_and_condition():
    measured = _measure(SIDEWALL, F, 0.1, seed=1)
    result = fit_tyre(START, [measured], PAIR)
    unc = result.uncertainty
    assert unc.names == tuple(PAIR) and unc.log_scale == (True, True)
    assert unc.values == tuple(result.fitted[n] for n in PAIR)
    corr = unc.correlation
    assert corr[0, 0] == pytest.approx(1.0) and corr[0, 1] == pytest.approx(corr[1, 0])
    assert -1.0 < corr[0, 1] < -0.5            # pressure and shear modulus both stiffen: they trade off
    assert 1.0 < unc.condition_number < 1e6
    # Scaled by the residual variance: the sum of the squared level errors over 16 points - 2 parameters.
    errors = level_error_db(quantities.evaluate(SIDEWALL, result.tyre, F)[0], measured.values)
    assert unc.degrees_of_freedom == 14 and not unc.absolute_errors
    assert unc.residual_variance == pytest.approx(float(errors @ errors) / 14, rel=1e-9)
    sd = unc.standard_deviations
    assert sd[0] == pytest.approx(result.fitted['pressure_pa'] * math.sqrt(unc.covariance[0, 0]))


# --- coverage on synthetic data ------------------------------------------------------------------------------------

@pytest.mark.long
@pytest.mark.slow
def test_intervals_and_bands_cover_the_truth_at_the_stated_rate():
    """200 noisy measurements of a known tyre, one fit each: the 95 % intervals and bands hold the truth 90-99 %.

    Two parameters, 16 frequencies, 0.1 dB of noise (the model is near-linear over the spread there), the
    exact model as the fits use it, the variance estimated from the residuals (curve_fit's default; the
    absolute case is the same covariance unscaled, test_covariance_is_curve_fits_pcov).
    """
    truth_x = np.log([TRUTH.to_flat()[n] for n in PAIR])
    fp = np.geomspace(10.0, 600.0, 7)
    true = quantities.evaluate(SIDEWALL, TRUTH, fp)[0]
    true_level, true_phase = DB_PER_NEPER * np.log(np.abs(true)), np.angle(true)
    inside = np.zeros(len(PAIR))
    level_in, phase_in = np.zeros(fp.size), np.zeros(fp.size)
    fits = 200
    for seed in range(fits):
        result = fit_tyre(START, [_measure(SIDEWALL, F, 0.1, seed)], PAIR)
        unc = result.uncertainty
        assert unc.determined == (True, True) and not unc.absolute_errors
        for j, name in enumerate(PAIR):
            lo, hi = unc.intervals(0.95)[name]
            inside[j] += lo <= math.exp(truth_x[j]) <= hi
        bands = delta_bands(QuantityResponse(SIDEWALL, fp), result.tyre, unc, 0.95)
        level_in += (bands.level_lower_db <= true_level) & (true_level <= bands.level_upper_db)
        phase = bands.phase_rad + np.angle(np.exp(1j * (true_phase - bands.phase_rad)))  # unwrapped about it
        phase_in += (bands.phase_lower_rad <= phase) & (phase <= bands.phase_upper_rad)
    for rate in (inside / fits, level_in / fits, phase_in / fits):
        assert np.all((0.90 <= rate) & (rate <= 0.99)), rate


# --- what the data cannot see ---------------------------------------------------------------------------------------

def test_parameter_acting_only_above_the_band_is_not_determined():
    """The cavity's loss factor acts at its resonances (hundreds of Hz): a fit on 10-40 Hz cannot see it.

    Its Jacobian column is small but not zero (the SVD keeps it): the relative standard deviation flags it.
    """
    names = ['pressure_pa', 'cavity.loss_factor']

    def fit(f: np.ndarray) -> ParameterUncertainty:
        measured = Measurement(HUB, f, quantities.evaluate(HUB, TRUTH.replace(pressure_pa=2.2e5), f)[0],
                               std_db=np.full(f.size, 0.5))
        return fit_tyre(TRUTH, [measured], names).uncertainty

    unc = fit(np.geomspace(10.0, 40.0, 12))
    assert unc.not_determined == ('cavity.loss_factor',)
    assert unc.determined == (True, False) and unc.unseen == (False, False)
    # not a small error: its relative standard deviation is huge
    assert unc.relative_standard_deviations[1] > 100 * MAX_RELATIVE_STD
    lo, hi = unc.intervals(0.95)['cavity.loss_factor']
    assert hi - lo > 2.0          # the 95 % interval is wider than the loss factor's whole allowed range
    # The same parameter over a band with its resonances is determined (the flag is not given to everything).
    assert fit(np.geomspace(10.0, 1000.0, 60)).determined == (True, True)


def test_parameter_without_any_effect_is_unseen_with_an_unbounded_error():
    """A belt parameter in a side-wall quantity: its Jacobian column is zero; curve_fit would give it variance 0."""
    names = ['pressure_pa', 'belt.bending_stiffness_transverse_n_m']
    result = fit_tyre(START, [_measure(SIDEWALL, F, 0.1, seed=4)], names)
    unc = result.uncertainty
    assert unc.unseen == (False, True) and unc.not_determined == ('belt.bending_stiffness_transverse_n_m',)
    assert math.isinf(unc.standard_deviations[1]) and math.isinf(unc.condition_number)
    assert unc.intervals(0.95)[names[1]] == (0.0, math.inf)
    assert np.isnan(unc.correlation[0, 1]) and np.isfinite(unc.standard_deviations[0])
    bands = delta_bands(QuantityResponse(SIDEWALL, F[:3]), result.tyre, unc, 0.95)
    assert any('do not determine belt.bending_stiffness_transverse_n_m' in w for w in bands.warnings)


# --- delta method against Monte Carlo ------------------------------------------------------------------------------

@pytest.mark.long
@pytest.mark.slow
def test_delta_and_monte_carlo_bands_agree_where_near_linear_and_warn_where_not():
    """0.1 dB of noise: near-linear, the bands agree within 10 % of their width; 3 dB: both methods warn.

    Two Monte Carlo runs of 2000 tyres on 8 frequencies.
    """
    fp = np.geomspace(10.0, 300.0, 8)
    response = QuantityResponse(SIDEWALL, fp)
    result = fit_tyre(TRUTH, [_measure(SIDEWALL, F, 0.1, seed=3, absolute=True)], PAIR)
    delta = delta_bands(response, result.tyre, result.uncertainty, 0.95, frequency_hz=fp)
    assert np.all(delta.nonlinearity < NONLINEARITY_LIMIT) and delta.warnings == ()
    mc = monte_carlo_bands(run_monte_carlo(response, result.tyre, result.uncertainty, 2000, seed=1),
                           response(result.tyre), 0.95, uncertainty=result.uncertainty, delta=delta,
                           frequency_hz=fp)
    assert mc.samples_used == 2000 and mc.warnings == ()
    for lo, hi, d_lo, d_hi in ((mc.level_lower_db, mc.level_upper_db, delta.level_lower_db, delta.level_upper_db),
                               (mc.phase_lower_rad, mc.phase_upper_rad, delta.phase_lower_rad, delta.phase_upper_rad)):
        width = d_hi - d_lo
        assert np.all(width > 0)
        assert np.all(np.abs(lo - d_lo) <= 0.1 * width) and np.all(np.abs(hi - d_hi) <= 0.1 * width)

    noisy = fit_tyre(TRUTH, [_measure(SIDEWALL, F, 3.0, seed=3, absolute=True)], PAIR)
    delta = delta_bands(response, noisy.tyre, noisy.uncertainty, 0.95, frequency_hz=fp)
    assert any(w.startswith('delta method: the prediction is not near-linear') for w in delta.warnings)
    mc = monte_carlo_bands(run_monte_carlo(response, noisy.tyre, noisy.uncertainty, 2000, seed=1),
                           response(noisy.tyre), 0.95, delta=delta, frequency_hz=fp)
    off = np.maximum(np.abs(mc.level_lower_db - delta.level_lower_db), np.abs(mc.level_upper_db - delta.level_upper_db))
    assert np.any(off > 0.1 * (delta.level_upper_db - delta.level_lower_db))     # they do disagree here
    assert any(w.startswith('Monte Carlo and delta-method bands differ by more than 10 %') for w in mc.warnings)


def test_monte_carlo_is_the_same_whatever_order_the_chunks_finish_in():
    result = fit_tyre(TRUTH, [_measure(SIDEWALL, F, 0.3, seed=5)], PAIR)
    response = QuantityResponse(SIDEWALL, F[:4])
    one = run_monte_carlo(response, result.tyre, result.uncertainty, 40, seed=9, per_task=7)
    backwards = run_monte_carlo(response, result.tyre, result.uncertainty, 40, seed=9, per_task=7,
                                mapper=lambda fn, tasks: [fn(t) for t in reversed(tasks)])
    np.testing.assert_array_equal(one.values, backwards.values)
    np.testing.assert_array_equal(one.draws, draw_parameters(result.uncertainty, 40, 9))
    other = run_monte_carlo(response, result.tyre, result.uncertainty, 40, seed=10, per_task=7)
    assert not np.array_equal(one.values, other.values)


def test_draws_follow_the_covariance():
    """Normal draws with absolute errors; Student t (heavier tails, variance nu / (nu - 2)) with an estimated one."""
    result = fit_tyre(TRUTH, [_measure(SIDEWALL, F, 0.3, seed=6, absolute=True)], PAIR)
    unc = result.uncertainty
    draws = draw_parameters(unc, 20000, seed=0)
    np.testing.assert_allclose(np.cov(draws.T), unc.covariance, rtol=0.05, atol=0.05 * np.abs(unc.covariance).max())
    estimated = fit_tyre(TRUTH, [_measure(SIDEWALL, F, 0.3, seed=6)], PAIR).uncertainty
    nu = estimated.degrees_of_freedom
    draws = draw_parameters(estimated, 20000, seed=0)
    np.testing.assert_allclose(np.var(draws[:, 0]), estimated.covariance[0, 0] * nu / (nu - 2), rtol=0.08)
    with pytest.raises(UncertaintyError, match='at least 2 samples'):
        draw_parameters(unc, 1, 0)


# --- the library's derivatives -------------------------------------------------------------------------------------

def test_derivatives_are_those_of_the_model_and_checked_against_a_finer_step():
    result = fit_tyre(START, [_measure(SIDEWALL, F, 0.1, seed=7)], PAIR)
    unc, fp = result.uncertainty, F[::3]
    lin = linearise(QuantityResponse(SIDEWALL, fp), result.tyre, unc)
    assert np.all(lin.step_change < 1e-3)
    # An independent derivative: a central difference of a much smaller step by hand.
    h = 1e-6
    for j, name in enumerate(PAIR):
        x = result.fitted[name]
        up = quantities.evaluate(SIDEWALL, result.tyre.replace(**{name.replace('.', '__'): x * math.exp(h)}), fp)[0]
        down = quantities.evaluate(SIDEWALL, result.tyre.replace(**{name.replace('.', '__'): x * math.exp(-h)}),
                                   fp)[0]
        np.testing.assert_allclose(lin.level_jacobian_db[:, j], DB_PER_NEPER * np.log(np.abs(up / down)) / (2 * h),
                                   rtol=1e-4, atol=1e-6)
        np.testing.assert_allclose(lin.phase_jacobian_rad[:, j], np.angle(up / down) / (2 * h), rtol=1e-4, atol=1e-7)


def test_a_parameter_on_its_bound_gets_a_one_sided_derivative():
    """A loss factor fitted to 0 (its lower bound): no step may go below it."""
    tyre = TRUTH.replace(sidewall__loss_factor_shear=0.0)
    unc = ParameterUncertainty(names=('sidewall.loss_factor_shear',), log_scale=(False,), values=(0.0,),
                               covariance=np.array([[1e-4]]), unseen=(False,), determined=(True,), at_bound=(True,),
                               absolute_errors=True, degrees_of_freedom=10, residual_variance=1.0,
                               condition_number=1.0, lower=(0.0,), upper=(2.0,))
    lin = linearise(QuantityResponse(SIDEWALL, F[:4]), tyre, unc)
    step = 1e-5
    up = quantities.evaluate(SIDEWALL, tyre.replace(sidewall__loss_factor_shear=step), F[:4])[0]
    base = quantities.evaluate(SIDEWALL, tyre, F[:4])[0]
    np.testing.assert_allclose(lin.phase_jacobian_rad[:, 0], np.angle(up / base) / step, rtol=1e-3)
    bands = delta_bands(QuantityResponse(SIDEWALL, F[:4]), tyre, unc, 0.95)
    assert any('sits on a bound' in w for w in bands.warnings)


def test_band_levels_move_with_the_energy_weighted_bins():
    result = fit_tyre(TRUTH, [_measure(HUB, F, 0.2, seed=8)], PAIR)
    unc = result.uncertainty
    f = np.linspace(20.0, 200.0, 40)
    response = QuantityResponse(HUB, f)
    lin = linearise(response, result.tyre, unc)
    energy = np.abs(lin.values) ** 2 * np.linspace(1.0, 3.0, f.size)       # any per-bin energy
    members = [np.arange(0, 15), np.arange(15, 40), np.zeros(0, dtype=np.intp)]
    nominal, lower, upper = energy_band_limits(lin, unc, 0.95, energy, members)
    np.testing.assert_allclose(nominal[:2], [10 * np.log10(energy[m].sum()) for m in members[:2]])
    assert np.isnan(nominal[2]) and np.isnan(lower[2])

    def band_level(x: np.ndarray, m: np.ndarray) -> float:
        from tyre_wave_ros.model.prediction_bands import perturbed_tyre

        h = response(perturbed_tyre(result.tyre, unc.names, unc.log_scale, x))
        return float(10 * np.log10((energy[m] * np.abs(h[m] / lin.values[m]) ** 2).sum()))

    x0, step = unc.fit_values, 1e-5
    for b in (0, 1):
        jac = np.array([(band_level(x0 + step * e, members[b]) - band_level(x0 - step * e, members[b])) / (2 * step)
                        for e in np.eye(2)])
        half = unc.critical_value(0.95) * math.sqrt(jac @ unc.covariance @ jac)
        assert upper[b] - nominal[b] == pytest.approx(half, rel=1e-4)
        assert nominal[b] - lower[b] == pytest.approx(half, rel=1e-4)
    mc = run_monte_carlo(response, result.tyre, unc, 400, seed=0)
    _, mc_lower, mc_upper = energy_band_limits(lin, unc, 0.95, energy, members, mc)
    assert np.all(mc_lower[:2] < nominal[:2]) and np.all(nominal[:2] < mc_upper[:2]) and np.isnan(mc_lower[2])


# --- the params file's block, and the measurements' errors ---------------------------------------------------------

def test_uncertainty_block_round_trips_and_the_tyre_loader_ignores_it(tmp_path):
    result = fit_tyre(START, [_measure(SIDEWALL, F, 0.1, seed=1)], PAIR + ['belt.radius_m'])
    path = tmp_path / 'fitted.yaml'
    dump_tyre_yaml(result.tyre, path)
    with path.open('a', encoding='utf-8') as stream:
        stream.write(uncertainty_yaml(result.uncertainty))
    back = read_uncertainty(path)
    for field in ('names', 'log_scale', 'values', 'unseen', 'determined', 'at_bound', 'absolute_errors',
                  'degrees_of_freedom', 'residual_variance', 'condition_number', 'lower', 'upper'):
        assert getattr(back, field) == getattr(result.uncertainty, field), field
    np.testing.assert_array_equal(back.covariance, result.uncertainty.covariance)
    assert load_tyre_yaml(path) == result.tyre
    assert back.mismatches(result.tyre) == [] and back.mismatches(TRUTH)


@pytest.mark.parametrize(('edit', 'needle'), [
    (lambda b: b.pop('covariance'), "field 'covariance' is missing"),
    (lambda b: b.update(covariance=[1.0, 2.0, 3.0]), "'covariance' must be a list of 4"),
    (lambda b: b.update(covariance=[1.0, 2.0, 2.0, 1.0]), 'not positive semi-definite'),
    (lambda b: b.update(covariance=[1.0, 0.5, 0.0, 1.0]), 'symmetric'),
    (lambda b: b.update(parameters=['pressure_pa', 'no.such_parameter']), 'no.such_parameter'),
    (lambda b: b.update(fit_scales=['log', 'cubic']), "'log' or 'linear'"),
    (lambda b: b.update(degrees_of_freedom=1.5), 'degrees_of_freedom must be a whole number'),
])
def test_malformed_block_is_one_clear_error(tmp_path, edit, needle):
    import yaml

    result = fit_tyre(START, [_measure(SIDEWALL, F, 0.1, seed=1)], PAIR)
    block = result.uncertainty.to_block()
    edit(block)
    path = tmp_path / 'bad.yaml'
    dump_tyre_yaml(result.tyre, path)
    with path.open('a', encoding='utf-8') as stream:
        stream.write(yaml.safe_dump({UNCERTAINTY_BLOCK: {'ros__parameters': block}}))
    with pytest.raises(UncertaintyError, match=needle) as info:
        read_uncertainty(path)
    assert str(path) in str(info.value) and '\n' not in str(info.value)


def test_file_without_a_block_says_how_to_make_one(tmp_path):
    path = tmp_path / 'plain.yaml'
    dump_tyre_yaml(TRUTH, path)
    with pytest.raises(UncertaintyError, match='tyre-wave fit --out'):
        read_uncertainty(path)


def test_coherence_gives_the_bendat_piersol_random_error():
    # eps = sqrt(1 - g2) / (|g| sqrt(2 n_d)): g2 = 0.9, n_d = 50 -> sqrt(0.1) / (sqrt(0.9) * 10) = 0.0333
    np.testing.assert_allclose(coherence_std_db([0.9, 0.99], 50), DB_PER_NEPER * np.array(
        [math.sqrt(0.1) / (math.sqrt(0.9) * 10.0), math.sqrt(0.01) / (math.sqrt(0.99) * 10.0)]))
    np.testing.assert_allclose(coherence_std_db([0.5, 0.5], [2, 8]), DB_PER_NEPER * np.array([0.5, 0.25]))
    for bad, needle in (([1.0], r'coherence\[0\] = 1.0'), ([0.5, -0.1], r'coherence\[1\]'), ([0.5], None)):
        with pytest.raises(UncertaintyError, match=needle or r'averages\[0\]'):
            coherence_std_db(bad, 50 if needle else 0.5)


def test_measurement_errors_weigh_the_fit_and_make_the_covariance_absolute():
    base = _measure(SIDEWALL, F, 0.1, seed=11)
    # The same data, once with a small and once with a ten times larger standard error: ten times the deviation.
    small = fit_tyre(START, [Measurement(SIDEWALL, F, base.values, std_db=np.full(F.size, 0.1))], PAIR).uncertainty
    large = fit_tyre(START, [Measurement(SIDEWALL, F, base.values, std_db=np.full(F.size, 1.0))], PAIR).uncertainty
    assert small.absolute_errors and large.absolute_errors
    np.testing.assert_allclose(large.fit_standard_deviations, 10 * small.fit_standard_deviations, rtol=1e-3)
    from tyre_wave_ros.model.fitting import FitError

    with pytest.raises(FitError, match='give every measurement a std_db'):
        fit_tyre(START, [base, Measurement(SIDEWALL, F, base.values, std_db=np.full(F.size, 0.1))], PAIR)
    with pytest.raises(FitError, match=r'std_db\[2\] = 0.0'):
        Measurement(SIDEWALL, F, base.values, std_db=np.where(np.arange(F.size) == 2, 0.0, 0.1))
