"""The exact model with the width-average lengths batched into one block solve, against the landed path.

The reference is :mod:`helpers.exact_reference` (one block solve per arc length, 3x3 products row
by row).  The batched path does the same floating-point operations on every (frequency, length)
entry, only in fewer numpy calls, so the two agree to rounding (here: to 1e-12 relative, entry by
entry) on random tyres, on short grids (one to a few frequencies, 0 Hz included, where the
lengths share one solve), on grids that split the lengths into several groups, and on long grids.
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest

from helpers.exact_reference import landed_exact
from helpers.paths import DEFAULT_CONFIG
from tyre_wave_ros.model import ParameterError, load_tyre_yaml
from tyre_wave_ros.model.averaging import width_averaged_stiffness
from tyre_wave_ros.model.hubforce import HubForceTransfer, hub_force_transfer

RTOL = 1e-12
_BASE = load_tyre_yaml(DEFAULT_CONFIG)
_SCALED = ('pressure_pa', 'sidewall.thickness_m', 'sidewall.shear_modulus_pa', 'sidewall.axial_stiffness_n_per_m',
           'sidewall.mass_per_area_kg_per_m2', 'belt.mass_per_area_kg_per_m2',
           'belt.bending_stiffness_circumferential_n_m', 'contact.length_m')


def _random_tyres(count: int, seed: int) -> list:
    """Return the default tyre and ``count`` tyres with the ``_SCALED`` fields scaled by 0.5-2 (valid ones)."""
    rng = np.random.default_rng(seed)
    base = _BASE.to_flat()
    out = [_BASE]
    while len(out) < count + 1:
        values = {n.replace('.', '__'): base[n] * float(np.exp(rng.uniform(np.log(0.5), np.log(2.0))))
                  for n in _SCALED}
        values['sidewall__loss_factor_shear'] = float(rng.uniform(0.03, 0.3))
        try:
            out.append(_BASE.replace(**values))
        except ParameterError:
            continue
    return out


TYRES = _random_tyres(3, 2028)
MODELS = ('belt_wavenumber_averaged', 'belt_wavenumber', 'plain')


def _grids(rng: np.random.Generator) -> list[np.ndarray]:
    """0 Hz alone, 1-3 frequencies (with 0 Hz and 1 mHz), 17 random, 150 and 300 (lengths in groups), 1500."""
    return [np.array([0.0]), np.array([250.0]), np.array([0.0, 1e-3, 80.0]), rng.uniform(0.0, 3000.0, 17),
            np.sort(rng.uniform(0.0, 3000.0, 150)), np.concatenate([[0.0], rng.uniform(0.1, 3000.0, 299)]),
            np.linspace(0.0, 3000.0, 1500)]


def _assert_same(new: np.ndarray, old: np.ndarray) -> None:
    scale = np.maximum(np.abs(old), 1e-300)
    assert np.all(np.isfinite(new) == np.isfinite(old))
    ok = np.isfinite(old)
    assert np.max(np.abs(new[ok] - old[ok]) / scale[ok], initial=0.0) <= RTOL


@pytest.mark.parametrize('tyre_index', range(len(TYRES)))
def test_hub_force_matches_landed(tyre_index):
    tyre = TYRES[tyre_index]
    rng = np.random.default_rng(tyre_index)
    for model in MODELS:
        t = tyre.replace(coupling__belt_sidewall_stiffness=model, coupling__hub_sidewall_stiffness=model)
        for f in _grids(rng):
            new = hub_force_transfer(t, f)
            with landed_exact():
                old = hub_force_transfer(t, f)
            for fl in fields(HubForceTransfer):
                if fl.name != 'includes_circumferential':
                    _assert_same(getattr(new, fl.name), getattr(old, fl.name))


def test_width_average_full_matrices_match_landed():
    """All four entries of the averaged matrices (not only the vertical ones the belt uses)."""
    rng = np.random.default_rng(5)
    for tyre in TYRES[:2]:
        for f in _grids(rng)[:-1]:                  # up to 300 frequencies: every grouping of the lengths
            k_x = rng.uniform(0.0, 20.0, f.size) * (f > 50.0)
            for kx in (None, k_x):
                new = width_averaged_stiffness(tyre.sidewall, f, kx)
                with landed_exact():
                    old = width_averaged_stiffness(tyre.sidewall, f, kx)
                _assert_same(new.input_n_per_m2, old.input_n_per_m2)
                _assert_same(new.transfer_n_per_m2, old.transfer_n_per_m2)


def test_reference_is_really_substituted():
    """The context manager swaps the live functions and restores them (else the test compares new with new)."""
    from tyre_wave_ros.model.sidewall import blocks, stiffness

    live = blocks._mul3, stiffness._stiffness_lengths
    with landed_exact():
        assert (blocks._mul3, stiffness._stiffness_lengths) != live
    assert (blocks._mul3, stiffness._stiffness_lengths) == live
