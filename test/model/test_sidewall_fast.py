"""The side-wall fast path (roots once, 3x3 block solves) against the landed implementation.

The reference is :mod:`helpers.sidewall_reference`: roots of Eq. (2) recomputed by every
call and one guarded LAPACK 6x6 solve per frequency and arc length.  Both solve the same equations;
they differ by rounding only, which is bounded by about ``eps / rcond`` of the boundary matrix.  Over
0.5 Hz - 3 kHz the estimated reciprocal condition number stays above 2e-4 for these tyres (smallest at
0.5 Hz, where the longitudinal root k_2 l_s -> 0), so both agree to better than 1e-12 relative.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import argrelmin

from helpers import sidewall_reference as ref
from helpers.paths import DEFAULT_CONFIG, TABLE1_CONFIG
from tyre_wave_ros.model import belt, load_tyre_yaml, quantities, sidewall, sidewall_quantities, tyre_quantities
from tyre_wave_ros.model.averaging import sidewall_stiffness, vertical_sidewall_stiffness, width_averaged_stiffness
from tyre_wave_ros.model.belt import foundation as belt_foundation_module
from tyre_wave_ros.model.evaluation import HubForceCache
from tyre_wave_ros.model.sidewall import blocks as sidewall_blocks
from tyre_wave_ros.model.sidewall import wave_solution
from tyre_wave_ros.model.strip import belt_wavenumber_modified_stiffness

RTOL = 1e-12
_BASE = load_tyre_yaml(DEFAULT_CONFIG)
TYRES = {
    'default': _BASE,
    'table1': load_tyre_yaml(TABLE1_CONFIG),
    'half_pressure': _BASE.replace(pressure_pa=0.5 * _BASE.pressure_pa),
    'double_pressure': _BASE.replace(pressure_pa=2.0 * _BASE.pressure_pa),
}


def _grid(sw) -> np.ndarray:
    """Return 0 Hz, 1 mHz (state-space fallback) and 0.5 Hz - 3 kHz, refined near singular frequencies.

    The refinement is around every local minimum of the boundary matrix's reciprocal condition
    number (the side-wall resonances with the belt end held).
    """
    f = np.geomspace(0.5, 3000.0, 2500)
    m = sidewall.sidewall_moduli(sw)
    _, _, rcond = wave_solution.wave_stiffness(m, f, 2 * np.pi * f, sidewall.sidewall_wavenumbers(sw, f), warn=False)
    fine = [np.linspace(f[i - 1], f[i + 1], 41) for i in argrelmin(rcond)[0]]
    assert len(fine) >= 3                           # the grid really visits near-singular frequencies
    return np.concatenate([[0.0, 1e-3], f, *fine])


def _assert_matrices_close(new, old):
    """Each 2x2 matrix to RTOL of its largest entry, and the four diagonal quantities entry by entry."""
    for a, b in ((new.input_n_per_m2, old.input_n_per_m2), (new.transfer_n_per_m2, old.transfer_n_per_m2)):
        scale = np.abs(b).max(axis=(-2, -1), keepdims=True)
        assert np.max(np.abs(a - b) / scale) < RTOL
        for i in range(2):
            np.testing.assert_allclose(a[:, i, i], b[:, i, i], rtol=RTOL, atol=0)


@pytest.fixture(scope='module', params=list(TYRES))
def case(request):
    tyre = TYRES[request.param]
    f = _grid(tyre.sidewall)
    k_x = belt.belt_foundation(tyre, f).belt_wavenumber_per_m     # realistic k_x, 0 below the belt cut-on
    return tyre, f, k_x


def test_plain_stiffness_equals_reference(case):
    tyre, f, _ = case
    sw = tyre.sidewall
    _assert_matrices_close(sidewall.sidewall_stiffness_matrices(sw, f),
                           ref.sidewall_stiffness_matrices_reference(sw, f))
    # arc length override and roots supplied by the caller give the same numbers
    k = sidewall.sidewall_wavenumbers(sw, f)
    _assert_matrices_close(sidewall.sidewall_stiffness_matrices(sw, f, length_m=1.01 * sw.length_m, free_wavenumbers=k),
                           ref.sidewall_stiffness_matrices_reference(sw, f, length_m=1.01 * sw.length_m))


def test_belt_wavenumber_models_equal_reference(case):
    tyre, f, k_x = case
    sw = tyre.sidewall
    assert (k_x == 0).any() and (k_x > 0).any()     # both branches (plain roots and modified roots)
    _assert_matrices_close(belt_wavenumber_modified_stiffness(sw, f, k_x),
                           ref.belt_wavenumber_modified_stiffness_reference(sw, f, k_x))
    _assert_matrices_close(width_averaged_stiffness(sw, f, k_x), ref.width_averaged_stiffness_reference(sw, f, k_x))
    _assert_matrices_close(width_averaged_stiffness(sw, f), ref.width_averaged_stiffness_reference(sw, f))
    for model in ('plain', 'belt_wavenumber', 'belt_wavenumber_averaged'):
        _assert_matrices_close(sidewall_stiffness(sw, f, model, k_x),
                               ref.sidewall_stiffness_reference(sw, f, model, k_x))


def test_substituted_wavenumbers_equal_reference(case):
    tyre, f, _ = case
    sw = tyre.sidewall
    f = f[f > 0]
    k = sidewall.sidewall_wavenumbers(sw, f)
    k_mod = np.sqrt(k * k - 30.0 ** 2)
    k_mod = np.where(k_mod.imag > 0, -k_mod, k_mod)
    _assert_matrices_close(sidewall.sidewall_stiffness_matrices(sw, f, wavenumbers=k_mod, ratio_wavenumbers=k),
                           ref.sidewall_stiffness_matrices_reference(sw, f, wavenumbers=k_mod, ratio_wavenumbers=k))


def test_every_quantity_equals_reference(case, monkeypatch):
    """All registry quantities (hub force, belt mobilities, side-wall) with the new and the landed side-wall."""
    tyre, f, _ = case
    f = f[::3]
    names = quantities.names()

    def evaluate():
        monkeypatch.setattr(tyre_quantities, '_CACHE', HubForceCache())
        return {name: quantities.evaluate(name, tyre, f)[0] for name in names}

    new = evaluate()
    monkeypatch.setattr(belt_foundation_module, 'sidewall_pair', ref.sidewall_pair_reference)
    monkeypatch.setattr(sidewall_quantities, 'sidewall_stiffness_matrices', ref.sidewall_stiffness_matrices_reference)
    old = evaluate()
    for name in names:
        nonzero = old[name] != 0
        np.testing.assert_array_equal(new[name][~nonzero], 0, err_msg=name)
        np.testing.assert_allclose(new[name][nonzero], old[name][nonzero], rtol=RTOL, atol=0, err_msg=name)


def test_block_path_is_taken_and_guard_falls_back():
    """The block guard certifies every frequency of a normal grid and rejects a near-singular problem.

    Two roots 1e-9 apart are not certified and go to the guarded LAPACK solve, which warns.
    """
    sw = TYRES['table1'].sidewall
    f = np.geomspace(0.5, 3000.0, 400)
    m = sidewall.sidewall_moduli(sw)
    blocks = sidewall_blocks.wave_blocks(m, 2 * np.pi * f, sidewall.sidewall_wavenumbers(sw, f))
    _, _, rcond, ok = sidewall_blocks.block_stiffness(blocks, sw.length_m)
    assert ok.all()
    _, _, rcond_lapack = wave_solution.wave_stiffness(m, f, 2 * np.pi * f, sidewall.sidewall_wavenumbers(sw, f),
                                                      warn=False)
    np.testing.assert_allclose(rcond, rcond_lapack, rtol=1e-6)   # the same estimate, so the same decisions
    k = sidewall.sidewall_wavenumbers(sw, np.array([100.0]))
    k[:, 1] = k[:, 0] * (1 + 1e-9)
    blocks = sidewall_blocks.wave_blocks(m, np.array([2 * np.pi * 100.0]), k)
    assert not sidewall_blocks.block_stiffness(blocks, sw.length_m)[3].any()
    with pytest.warns(sidewall.SidewallConditioningWarning, match='ill-conditioned at 100 Hz'):
        sidewall.sidewall_stiffness_matrices(sw, [100.0], wavenumbers=k)


def test_lengths_batch_equals_one_length_at_a_time():
    sw = TYRES['default'].sidewall
    f = np.concatenate([[0.0], np.geomspace(0.5, 3000.0, 300)])
    lengths = sw.length_m * np.array([0.99, 1.0, 1.02])
    k_in, k_tr = sidewall.sidewall_stiffness_lengths(sw, f, lengths)
    for i, length in enumerate(lengths):
        one = sidewall.sidewall_stiffness_matrices(sw, f, length_m=length)
        np.testing.assert_array_equal(k_in[i], one.input_n_per_m2)
        np.testing.assert_array_equal(k_tr[i], one.transfer_n_per_m2)
    with pytest.raises(ValueError, match='lengths_m'):
        sidewall.sidewall_stiffness_lengths(sw, f, [0.1, -0.1])
    with pytest.raises(ValueError, match='free_wavenumbers must have shape'):
        sidewall.sidewall_stiffness_matrices(sw, f, free_wavenumbers=np.zeros((2, 3)))


def test_vertical_only_gives_the_same_vertical_entries(case):
    """The belt foundation's vertical-only evaluation is the [0, 0] entry of the full one, bit for bit."""
    tyre, f, k_x = case
    sw = tyre.sidewall
    for model in ('plain', 'belt_wavenumber', 'belt_wavenumber_averaged'):
        full = sidewall_stiffness(sw, f, model, k_x)
        k_in, k_tr = vertical_sidewall_stiffness(sw, f, model, k_x)
        np.testing.assert_array_equal(k_in, full.input_n_per_m2[:, 0, 0], err_msg=model)
        np.testing.assert_array_equal(k_tr, full.transfer_n_per_m2[:, 0, 0], err_msg=model)
    with pytest.raises(ValueError, match='needs belt_wavenumber_per_m'):
        vertical_sidewall_stiffness(sw, f, 'belt_wavenumber')
    with pytest.raises(ValueError, match='is not known'):
        vertical_sidewall_stiffness(sw, f, 'no_such_model')


@pytest.mark.parametrize('ends', [
    {'sidewall__belt_end_condition': 'clamped'},
    {'sidewall__hub_end_condition': 'pinned'},
    {'sidewall__belt_end_condition': 'elastic', 'sidewall__belt_end_rotational_stiffness_n_per_rad': 30.0,
     'sidewall__hub_end_condition': 'elastic', 'sidewall__hub_end_rotational_stiffness_n_per_rad': 300.0},
])
def test_other_end_conditions_equal_reference(ends):
    """The blocks P, Q, R, S hold the rotational boundary rows (Eqs. 18-20): every end condition."""
    tyre = TYRES['default'].replace(**ends)
    sw = tyre.sidewall
    f = np.concatenate([[0.0], np.geomspace(0.5, 3000.0, 600)])
    _assert_matrices_close(sidewall.sidewall_stiffness_matrices(sw, f),
                           ref.sidewall_stiffness_matrices_reference(sw, f))
    k_x = np.where(f > 50.0, 8.0 + f / 200.0, 0.0)
    _assert_matrices_close(width_averaged_stiffness(sw, f, k_x), ref.width_averaged_stiffness_reference(sw, f, k_x))
