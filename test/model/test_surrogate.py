"""The certified Chebyshev-panel surrogate (model/surrogate.py).

The certificate is checked against the exact model at random frequencies the
build never saw, for the default tyre and for random tyres within the parameter
ranges (not tuned on); the fitting machinery is checked on functions with known
error (a pole near the band, a jump).
"""

from __future__ import annotations

import numpy as np
import pytest

from tyre_wave_ros.model import ParameterError, TyreParameters, default_tyre, quantities
from tyre_wave_ros.model import surrogate as sg


def _rel_err(approx, exact):
    return np.abs(approx - exact) / np.abs(exact)


@pytest.fixture(scope='module')
def default_surrogate():
    with sg.single_blas_thread():
        return sg.build_surrogate(default_tyre())


def test_fit_bound_holds_for_a_pole_near_the_band():
    # 1/(f - p) with a pole 0.5 Hz from the real axis at 100 Hz: the certificate (tail x 8 and
    # checks between nodes, relative to the smallest sampled modulus) must be >= the true error.
    fam = sg.Family('pole', ('pole',), lambda tyre, f: (1.0 / (f - (100.0 + 0.5j)))[:, None], ((0, False),))
    built = sg.build_family(fam, default_tyre(), 300.0, 1e-9)
    f = np.random.default_rng(3).uniform(0.0, 300.0, 20000)
    values, bound = built.evaluate(0, f)
    err = _rel_err(values, 1.0 / (f - (100.0 + 0.5j)))
    assert bound <= 1e-9
    assert err.max() <= bound
    idx = built.panels(f)
    assert np.all(err <= built.bound[idx, 0] * 1.0 + 1e-15)       # per panel, too
    widths = np.diff(built.edges_hz)
    assert widths.min() < 2.0 < widths.max()                          # refined near the pole only


def test_a_jump_is_left_uncertified_and_served_exactly():
    fam = sg.Family('step', ('step',), lambda tyre, f: np.where(f < 123.4567, 1.0, 2.0)[:, None] + 0j,
                    ((0, False),))
    built = sg.build_family(fam, default_tyre(), 300.0, 1e-7)
    bad = np.flatnonzero(~built.certified)
    assert bad.size >= 1
    assert all(built.edges_hz[i] <= 123.4567 <= built.edges_hz[i + 1] for i in bad)
    assert built.panels(np.array([123.4567]))[0] == -1
    with pytest.raises(sg.SurrogateError, match='not covered'):
        built.evaluate(0, np.array([100.0, 123.4567]))


@pytest.mark.slow
def test_default_tyre_every_family_meets_its_certificate(default_surrogate):
    # 4000 random frequencies in 0.5 Hz - 3 kHz (the bench uses 20 000 and four tyres).
    f = np.random.default_rng(11).uniform(0.5, 3000.0, 4000)
    tyre = default_tyre()
    assert default_surrogate.uncertified_panels == 0
    assert default_surrogate.certified_bound <= tyre.surrogate.tolerance
    for name, fam in sg.FAMILIES.items():
        exact = fam.exact(tyre, f)
        for i, q in enumerate(fam.quantities):
            values, bound = default_surrogate.evaluate(q, f)
            err = _rel_err(values, exact[:, i]).max()
            assert err <= bound <= tyre.surrogate.tolerance, f'{name}/{q}: error {err:.3g}, bound {bound:.3g}'


def test_zeros_at_0hz_mobility_and_acoustic_terms(default_surrogate):
    # Mobilities are i omega x compliance and the free acoustic force ~ omega**2: both 0 at 0 Hz,
    # relative error still within the bound right down to 1e-4 Hz.
    tyre = default_tyre()
    f = np.array([0.0, 1e-4, 5e-4, 1e-3, 2e-3, 0.01, 0.5, 3.0])
    for q in ('belt_radial_line_input_mobility', 'hub_force_free_acoustic', 'hub_force_forced_acoustic',
              'sidewall_wavenumber_root2', 'hub_force_per_displacement'):
        exact, _ = quantities.evaluate(q, tyre, f, method='exact')
        values, bound = default_surrogate.evaluate(q, f)
        zero = exact == 0
        assert np.all(values[zero] == 0), q
        # below the model's static frequency (1e-3 Hz) the surrogate takes the static value: (1e-3/50)**2
        assert np.all(_rel_err(values[~zero], exact[~zero]) <= max(bound, 1e-9)), q


def test_one_column_and_several_columns_evaluate_alike(default_surrogate):
    # One quantity is summed by Clenshaw's recurrence, several by Chebyshev rows and a batched product:
    # two independent ways to the same interpolant, equal to rounding at panel edges, 0 Hz and the band end.
    fam = default_surrogate.families['tyre']
    rng = np.random.default_rng(5)
    top = fam.max_frequency_hz
    f = np.concatenate([[0.0, top], fam.edges_hz[1:-1:7], rng.uniform(0.0, top, 3000)])
    columns = tuple(range(fam.coefficients.shape[2]))
    together, bounds = fam.evaluate_columns(f, columns)
    for j in columns:
        alone, bound = fam.evaluate_columns(f, (j,))
        scale = np.max(np.abs(together[:, j]))
        assert np.max(np.abs(alone[:, 0] - together[:, j])) <= 1e-13 * scale, j
        assert bound[0] == bounds[j]


def test_panel_lookup_fast_path_matches_the_general_rule(default_surrogate):
    fam = default_surrogate.families['tyre']
    top = fam.max_frequency_hz
    f = np.array([0.0, 1e-9, *fam.edges_hz[1:-1:50], top * 0.5, top])
    idx = fam.panels(f)
    assert np.all((fam.edges_hz[idx] <= f) & (f <= fam.edges_hz[idx + 1]))
    assert idx[-1] == fam.certified.size - 1                          # the band's upper edge: last panel
    # Outside the band, NaN, or an uncertified panel: -1 for that frequency only.
    odd = fam.panels(np.array([-1e-9, 10.0, top * (1 + 1e-12), np.nan]))
    assert odd.tolist() == [-1, fam.panels(np.array([10.0]))[0], -1, -1]
    step = sg.build_family(sg.Family('step', ('step',), lambda tyre, x: np.where(x < 123.4567, 1.0, 2.0)[:, None]
                                     + 0j, ((0, False),)), default_tyre(), 300.0, 1e-7)
    assert step.panels(np.array([100.0, 123.4567, 200.0]))[1] == -1
    assert np.all(step.panels(np.array([100.0, 200.0])) >= 0)


def test_registry_methods(default_surrogate):
    tyre = default_tyre()
    sg.store(default_surrogate)
    f = [10.0, 228.0, 2999.0]
    exact = quantities.evaluate_detailed('hub_force_per_displacement', tyre, f, method='exact')
    auto = quantities.evaluate_detailed('hub_force_per_displacement', tyre, f, method='auto')
    assert (exact.method, exact.error_bound) == ('exact', None)
    assert auto.method == 'surrogate' and 0 < auto.error_bound <= 1e-7
    assert np.all(_rel_err(auto.values, exact.values) <= auto.error_bound)
    # Outside the band: auto answers exactly, surrogate says which frequency and which parameter.
    above = quantities.evaluate_detailed('hub_force_per_displacement', tyre, [10.0, 3500.0], method='auto')
    assert above.method == 'exact'
    with pytest.raises(quantities.QuantityError, match=r'frequencies_hz\[1\] = 3500 Hz.*surrogate.max_frequency_hz'):
        quantities.evaluate('hub_force_per_displacement', tyre, [10.0, 3500.0], method='surrogate')
    with pytest.raises(quantities.QuantityError, match="method 'fast' is not known"):
        quantities.evaluate('hub_force_per_displacement', tyre, f, method='fast')
    # A tyre with the surrogate disabled is always exact under auto.
    off = tyre.replace(surrogate__enabled=False)
    assert quantities.evaluate_detailed('hub_force_per_displacement', off, f, method='auto').method == 'exact'


def _random_tyre(rng: np.random.Generator) -> TyreParameters:
    """Return a tyre with its main physical parameters drawn log-uniformly within 0.5x-2x of the defaults."""
    names = ('pressure_pa', 'sidewall.thickness_m', 'sidewall.shear_modulus_pa', 'sidewall.axial_stiffness_n_per_m',
             'sidewall.mass_per_area_kg_per_m2', 'belt.mass_per_area_kg_per_m2',
             'belt.bending_stiffness_circumferential_n_m', 'belt.axial_stiffness_circumferential_n_per_m',
             'belt.shear_modulus_circumferential_pa')
    base = default_tyre().to_flat()
    values = {n: base[n] * float(np.exp(rng.uniform(np.log(0.5), np.log(2.0)))) for n in names}
    values['sidewall.loss_factor_shear'] = float(rng.uniform(0.03, 0.3))
    values['belt.loss_factor_bending_shear'] = float(rng.uniform(0.03, 0.3))
    return default_tyre().replace(**{k.replace('.', '__'): v for k, v in values.items()})


@pytest.mark.slow
@pytest.mark.parametrize('seed', [101, 202])
def test_certificate_holds_for_random_tyres_not_tuned_on(seed):
    rng = np.random.default_rng(seed)
    try:
        tyre = _random_tyre(rng)
    except ParameterError:           # e.g. a compressive belt tension: draw again
        tyre = _random_tyre(rng)
    with sg.single_blas_thread():
        built = sg.build_surrogate(tyre, families=('tyre',))
    f = rng.uniform(0.5, 3000.0, 3000)
    covered = built.families['tyre'].panels(f) >= 0
    exact = sg.FAMILIES['tyre'].exact(tyre, f[covered])
    for i, q in enumerate(sg.FAMILIES['tyre'].quantities):
        values, bound = built.evaluate(q, f[covered])
        err = _rel_err(values, exact[:, i]).max()
        assert err <= bound <= tyre.surrogate.tolerance, f'seed {seed} {q}: error {err:.3g}, bound {bound:.3g}'
    assert covered.mean() > 0.99


def test_surrogate_parameters_are_validated():
    with pytest.raises(ParameterError, match='surrogate.tolerance'):
        default_tyre().replace(surrogate__tolerance=0.5)
    with pytest.raises(ParameterError, match='surrogate.max_frequency_hz'):
        default_tyre().replace(surrogate__max_frequency_hz=0.0)


def test_hub_force_cache_auto_builds_only_when_it_pays():
    from tyre_wave_ros.model.evaluation import HubForceCache
    from tyre_wave_ros.model.hubforce import hub_force_transfer

    tyre = default_tyre().replace(pressure_pa=2.2e5)
    cache = HubForceCache(method='auto')
    small = cache.get(tyre, np.array([10.0, 100.0]))
    np.testing.assert_array_equal(small.total, hub_force_transfer(tyre, np.array([10.0, 100.0])).total)
    assert sg.lookup(tyre) is None          # 2 frequencies: no build


def test_cli_method_surrogate_json_and_error(capsys):
    import json

    from tyre_wave_ros.cli.main import main

    f = ['0', '10', '385.5', '2999']
    assert main(['stiffness', '--quantity', 'sidewall_vertical_transfer', '--frequencies-hz', *f,
                 '--method', 'surrogate', '--format', 'json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['method'] == 'surrogate' and 0 < out['error_bound'] <= 1e-7
    exact, _ = quantities.evaluate('sidewall_vertical_transfer', default_tyre(), [float(x) for x in f])
    got = np.asarray(out['real']) + 1j * np.asarray(out['imag'])
    assert np.all(_rel_err(got, exact) <= out['error_bound'])
    assert main(['stiffness', '--quantity', 'sidewall_vertical_transfer', '--frequencies-hz', '10', '3500',
                 '--method', 'surrogate']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and '3500 Hz' in err[0] and 'surrogate.max_frequency_hz' in err[0]
    assert main(['stiffness', '--quantity', 'sidewall_vertical_transfer', '--frequencies-hz', '10',
                 '--method', 'exact', '--format', 'json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['method'] == 'exact' and 'error_bound' not in out


@pytest.mark.slow
def test_hub_force_cache_auto_builds_once_new_grids_pay_for_it():
    # validate's cache: exact for the first 20 000 new frequencies of a tyre, then the surrogate.
    from tyre_wave_ros.model.evaluation import HubForceCache
    from tyre_wave_ros.model.hubforce import hub_force_transfer

    tyre = default_tyre().replace(pressure_pa=2.3e5)
    cache = HubForceCache(method='auto')
    first = np.linspace(0.0, 2999.0, sg.AUTO_BUILD_MIN_FREQUENCIES)
    cache.get(tyre, first)
    assert sg.lookup(tyre) is not None and 'tyre' in sg.lookup(tyre).families
    grid = np.linspace(3.3, 2998.7, 512)
    got = cache.get(tyre, grid).total
    exact = hub_force_transfer(tyre, grid).total
    bound = sg.lookup(tyre).families['tyre'].bound.max()
    assert 0 < np.max(_rel_err(got, exact)) <= bound <= 1e-7


def test_a_build_pauses_while_the_node_computes_an_exact_answer(monkeypatch):
    """SurrogateService.foreground(): the worker stops at its next chunk of samples until the exact work ends.

    In one process both share the GIL; measured (quiet machine, new 1024-frequency grids, one process): an
    exact answer during a build took a median 68-90 ms without the pause and 26-30 ms with it (13 ms alone).
    Deterministic here: the worker is seen waiting, and no sample is computed while it waits.
    """
    import threading

    import tyre_wave_ros.ros.surrogate_service as service_module
    from tyre_wave_ros.model import surrogate as sg

    calls = []
    exact = sg._exact_smooth
    monkeypatch.setattr(sg, '_exact_smooth', lambda *a: calls.append(1) or exact(*a))
    monkeypatch.setattr(service_module, 'MAX_PAUSE_S', 60.0)     # no time-out: only foreground's end resumes
    service = service_module.SurrogateService(families=('sidewall',))
    paused = threading.Event()

    class SeenEvent(threading.Event):
        def wait(self, timeout=None):
            if not self.is_set():
                paused.set()
            return super().wait(timeout)

    service._idle = SeenEvent()
    service._idle.set()
    try:
        with service.foreground():
            service.rebuild(default_tyre())
            assert paused.wait(30), 'the build never reached a chunk boundary'
            before = len(calls)
            assert not service.wait_ready(0.3)            # paused: not ready, and
            assert len(calls) == before                   # not a single exact sample meanwhile
        assert service.wait_ready(60)                     # resumed when the exact work ended
        assert len(calls) > before
    finally:
        service.close()


def test_a_build_waits_for_the_exact_work_that_follows_the_change(monkeypatch):
    """A request right after a parameter change is answered alone; steady exact work delays a build only so long.

    bench/bench_surrogate_node.py measures the delays of requests and spectra during a build: a build that
    waits for BUILD_QUIET_S of no exact work leaves the first request after the change alone on the CPU.
    """
    import time

    import tyre_wave_ros.ros.surrogate_service as service_module
    from tyre_wave_ros.model import surrogate as sg

    starts = []
    exact = sg._exact_smooth
    monkeypatch.setattr(sg, '_exact_smooth', lambda *a: starts.append(time.perf_counter()) or exact(*a))
    service = service_module.SurrogateService(families=('sidewall_wavenumber',))
    try:
        # Exact work for 0.3 s right after the change: the build starts BUILD_QUIET_S after it ended.
        service.rebuild(default_tyre())
        with service.foreground():
            time.sleep(0.3)
        ended = time.perf_counter()
        assert service.wait_ready(60)
        assert starts and starts[0] >= ended + service_module.BUILD_QUIET_S - 1e-3
        # Exact work without a break: the build starts BUILD_START_MAX_S after the change all the same (its
        # chunks then pause at most MAX_PAUSE_S each), long before the exact work ends.
        starts.clear()
        asked = time.perf_counter()
        service.rebuild(default_tyre().replace(pressure_pa=1.7e5))
        with service.foreground():
            time.sleep(2.0)
            first = starts[0] if starts else None
        assert first is not None, 'no sample in 2 s of steady exact work'
        assert asked + service_module.BUILD_START_MAX_S - 1e-3 <= first < asked + 1.6
        assert service.wait_ready(60)
    finally:
        service.close()
