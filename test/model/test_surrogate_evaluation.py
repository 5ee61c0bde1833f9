"""The surrogate's evaluation: panel rows by Horner's rule (long sorted grids) and Clenshaw, against the landed one.

The reference is :mod:`helpers.surrogate_reference` (panel lookup by ``searchsorted``, complex
Clenshaw, Chebyshev rows for several columns).  Long sorted grids are now evaluated in rows with
the monomial form where its rounding is below ``HORNER_ROUNDING_SHARE`` of every panel's bound:
the values agree with the reference to 1e-12 relative and the certificate holds there against
the exact model; short or unsorted grids take the landed path and agree to rounding; the bounds
reported are exactly the reference's.
"""

from __future__ import annotations

import numpy as np
import pytest

from helpers.surrogate_reference import evaluate_columns_reference, panels_reference
from tyre_wave_ros.model import default_tyre
from tyre_wave_ros.model import surrogate as sg


@pytest.fixture(scope='module')
def built():
    with sg.single_blas_thread():
        return sg.build_surrogate(default_tyre(), families=('tyre', 'sidewall_wavenumber'))


def _fresh(fam: sg.FamilySurrogate, bound_scale: float | np.ndarray = 1.0) -> sg.FamilySurrogate:
    """Return a copy of ``fam`` without cached layouts (optionally with its bounds scaled)."""
    return sg.FamilySurrogate(fam.family, fam.edges_hz, fam.coefficients, fam.bound * bound_scale, fam.certified,
                              fam.samples, fam.build_time_s, fam.zeros)


def _sorted_grids(top: float) -> list[np.ndarray]:
    rng = np.random.default_rng(11)
    return [np.linspace(0.0, top, 65536),                                 # rows aligned with the dyadic edges
            np.linspace(0.0, top, 5001),                                  # rows across edges, a short tail
            np.sort(rng.uniform(0.0, top, 4099)),
            np.sort(np.concatenate([rng.uniform(0.0, top, 3000), np.full(40, 0.5 * top), [0.0, top]]))]


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    scale = np.abs(b)
    ok = scale > 0
    assert np.all(a[~ok] == 0)
    return float(np.max(np.abs(a[ok] - b[ok]) / scale[ok]))


@pytest.mark.parametrize('family', ['tyre', 'sidewall_wavenumber'])
def test_rows_agree_with_the_landed_evaluation(built, family):
    fam = _fresh(built.families[family])
    top = fam.max_frequency_hz
    columns = tuple(range(fam.coefficients.shape[2]))
    for f in _sorted_grids(top):
        assert fam.covers_sorted(f)
        for cols in [(j,) for j in columns] + [columns]:
            new, new_bound = fam.evaluate_columns(f, cols)
            old, old_bound = evaluate_columns_reference(fam, f, cols)
            assert np.array_equal(new_bound, old_bound)
            for j in range(len(cols)):
                assert _rel(new[:, j], old[:, j]) <= 1e-12, (cols, j)
    assert all(ok.all() for _, ok in fam._monomials.values())               # the rows path really ran


def test_rows_meet_the_certificate_against_the_exact_model(built):
    fam = built.families['tyre']
    tyre = built.tyre
    f = np.sort(np.random.default_rng(4).uniform(0.5, fam.max_frequency_hz, 4096))
    exact = sg.FAMILIES['tyre'].exact(tyre, f)
    values, _ = fam.evaluate_columns(f, range(exact.shape[1]))
    per_panel = fam.bound[panels_reference(fam, f)]
    err = np.abs(values - exact) / np.abs(exact)
    assert np.all(err <= per_panel)


def test_rows_certificate_for_a_pole_near_the_band():
    """A tight tolerance (1e-9) where the bound is close to the rounding floor: the rows path keeps it."""
    pole = 100.0 + 0.5j
    fam = sg.build_family(sg.Family('pole', ('pole',), lambda tyre, f: (1.0 / (f - pole))[:, None],
                                    ((0, False),)), default_tyre(), 300.0, 1e-9)
    f = np.sort(np.random.default_rng(3).uniform(0.0, 300.0, 20000))
    assert fam.covers_sorted(f) and fam._monomial((0,))[1].all()
    values, bound = fam.evaluate(0, f)
    err = np.abs(values - 1.0 / (f - pole)) * np.abs(f - pole)
    assert err.max() <= bound <= 1e-9
    assert np.all(err <= fam.bound[panels_reference(fam, f), 0])


def test_guard_falls_back_to_clenshaw(built):
    """Bounds far below the monomial form's rounding on some panels: those panels are served by Clenshaw."""
    base = built.families['tyre']
    scale = np.where(np.arange(base.certified.size) % 3 == 0, 1e-9, 1.0)[:, None]
    fam = _fresh(base, bound_scale=scale)
    f = np.linspace(0.0, fam.max_frequency_hz, 8192)
    new, new_bound = fam.evaluate_columns(f, (0,))
    refused = ~fam._monomials[(0,)][1]
    assert np.array_equal(refused, scale[:, 0] < 1)
    old, old_bound = evaluate_columns_reference(fam, f, (0,))
    assert np.array_equal(new_bound, old_bound)
    on_refused = refused[panels_reference(fam, f)]
    assert on_refused.sum() > 1000
    assert np.array_equal(new[on_refused], old[on_refused])                  # Clenshaw there: the same numbers
    assert _rel(new[~on_refused, 0], old[~on_refused, 0]) <= 1e-12


def test_short_unsorted_and_uncovered_grids(built):
    fam = _fresh(built.families['tyre'])
    top = fam.max_frequency_hz
    rng = np.random.default_rng(8)
    for f in (rng.uniform(0.0, top, 5000), np.linspace(0.0, top, 2047), np.array([0.0, top])):
        assert not fam.covers_sorted(f)
        new, new_bound = fam.evaluate_columns(f, (0, 3))
        old, old_bound = evaluate_columns_reference(fam, f, (0, 3))
        assert np.array_equal(new_bound, old_bound)
        assert np.max(np.abs(new - old)) <= 1e-13 * np.max(np.abs(old))
    for bad in (np.linspace(0.0, top * 1.001, 4096), np.linspace(-1.0, top, 4096),
                np.concatenate([np.linspace(0.0, top, 4095), [np.nan]])):
        assert not fam.covers_sorted(bad)
        with pytest.raises(sg.SurrogateError, match='not covered'):
            fam.evaluate_columns(bad, (0,))
        assert built.try_evaluate('hub_force_per_displacement', bad) is None


def test_sorted_panel_lookup_matches_searchsorted(built):
    fam = built.families['tyre']
    top = fam.max_frequency_hz
    edges = fam.edges_hz
    f = np.sort(np.concatenate([edges, np.nextafter(edges, -np.inf), np.nextafter(edges, np.inf),
                                np.random.default_rng(2).uniform(-1.0, top + 1.0, 3000), [-np.inf, np.inf]]))
    assert np.array_equal(fam.panels(f), panels_reference(fam, f))
