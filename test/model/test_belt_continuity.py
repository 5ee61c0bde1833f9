"""Continuity of the dominant belt wavenumber k_x and of every transfer function.

The jump criterion (:func:`jump_excess`): on a uniform grid the third difference
``H[i+1] - 3 H[i] + 3 H[i-1] - H[i-2]`` is the step ``H[i+1] - H[i]`` minus its
prediction by the quadratic through the three previous points.  A jump J between
two neighbours puts J into the three windows holding both of them; a smooth
function puts ``h**3 H'''`` into every window, alike in the windows four points
to either side.  So a step "beyond what the smooth neighbours show" is
``|d3[j]| - 2 max(|d3[j-4]|, |d3[j+4]|)``, taken relative to the largest modulus
in the window (a transfer crossing zero is measured against its neighbours).
It must not exceed 1e-4.  The discrete rule used before gave 0.8 to 1.9 here
(0.7-0.9 % steps at the belt cut-on, 9.5 % at 107.7 Hz for Table 1); the
continuous rule gives below 1e-6 (measured, docs/belt.md).
"""

from __future__ import annotations

import numpy as np
import pytest

from tyre_wave_ros.model import belt as bm
from tyre_wave_ros.model import default_tyre, load_tyre_yaml
from tyre_wave_ros.model import hubforce as hf

LIMIT = 1e-4
HUB = ('total', 'contact_patch', 'free_belt', 'forced_acoustic', 'circumferential')
MOBILITY = ('radial_input', 'radial_transfer_180deg', 'tangential_input')


def _tyres():
    d = default_tyre()
    return {'default': d, 'table1': load_tyre_yaml('config/paper_table1_sidewall.yaml'),
            'half_pressure': d.replace(pressure_pa=1.0e5), 'double_pressure': d.replace(pressure_pa=4.0e5)}


TYRES = _tyres()


def jump_excess(values, floor: float = 0.0) -> tuple[float, int]:
    """Largest third difference beyond twice its neighbours' (4 points away), relative; and its index."""
    v = np.asarray(values)
    d3 = np.abs(v[3:] - 3 * v[2:-1] + 3 * v[1:-2] - v[:-3])
    scale = np.maximum(np.max(np.abs(np.stack([v[3:], v[2:-1], v[1:-2], v[:-3]])), axis=0), floor)
    neighbours = np.zeros_like(d3)
    neighbours[4:] = d3[:-4]
    neighbours[:-4] = np.maximum(neighbours[:-4], d3[4:])
    excess = (d3 - 2.0 * neighbours) / np.where(scale > 0, scale, 1.0)
    return float(excess.max()), int(excess.argmax()) + 2


def test_jump_criterion_can_fail():
    # A 1e-3 relative step in a smooth resonance is found; the smooth resonance alone passes.
    f = np.arange(40.0, 60.0, 0.05)
    smooth = 1.0 / (50.0 ** 2 - f ** 2 + 1j * 0.1 * 50.0 ** 2)
    assert jump_excess(smooth)[0] < 1e-6
    stepped = smooth * np.where(f > 51.0, 1.001, 1.0)
    excess, i = jump_excess(stepped)
    assert excess > 5e-4 and abs(f[i] - 51.0) < 0.2


def _kx_on_plain_foundation(tyre, f):
    sw = tyre.sidewall
    ring = bm.ring_properties(tyre.belt, sw)
    b = tyre.belt.width_m
    plain = bm.sidewall_pair(sw, f, 'plain', np.zeros_like(f))
    return bm.dominant_belt_wavenumber(ring, f, 2 * plain[0] / b, 2 * plain[2] / b)


@pytest.mark.parametrize('name', sorted(TYRES))
def test_kx_rule_continuous_on_a_0p05hz_sweep(name):
    # The rule itself on 0.5 Hz - 3 kHz every 0.05 Hz (60 000 frequencies; cheap).  k_x enters only
    # through k_p**2 - k_x**2 (Eq. 38a) with side-wall roots of order 1/l_s, so it is measured
    # against max(|k_x|, 1/l_s).  Measured: at most 8e-5 (where k_x starts from 0 near 52 Hz).
    tyre = TYRES[name]
    f = np.arange(0.5, 3000.0, 0.05)
    k_x = _kx_on_plain_foundation(tyre, f)
    excess, i = jump_excess(k_x, floor=1.0 / tyre.sidewall.length_m)
    assert excess <= LIMIT, f'{name}: k_x step {excess:.3g} at {f[i]:.2f} Hz'
    assert np.all(np.isfinite(k_x)) and np.all(k_x >= 0)


@pytest.mark.slow
@pytest.mark.parametrize('name', sorted(TYRES))
def test_transfers_continuous_on_fine_grids(name):
    # 1e-3 Hz across the belt cut-on (50-57 Hz: the old jump at 50.6 Hz and the new smooth rise of k_x
    # near 52-56 Hz) and across 107.6-107.8 Hz (the old Table 1 jump), plus 0.05 Hz over 0.5-300 Hz:
    # every hub-force component, the three line mobilities and the foundation stiffness.
    # (The whole 0.5 Hz - 3 kHz at 0.05 Hz is too slow for the suite: bench/bench_continuity.py.)
    tyre = TYRES[name]
    for f in (np.arange(50.0, 57.0, 1e-3), np.arange(107.6, 107.8, 1e-3), np.arange(0.5, 300.0, 0.05)):
        hub = hf.hub_force_transfer(tyre, f)
        mob = bm.belt_line_mobilities(tyre, f)
        found = bm.belt_foundation(tyre, f)
        series = {q: getattr(hub, q) for q in HUB} | {q: getattr(mob, q) for q in MOBILITY}
        series |= {'K_r on belt': found.radial_input, 'K_r at hub': found.radial_transfer}
        for q, values in series.items():
            excess, i = jump_excess(values)
            assert excess <= LIMIT, f'{name} {q}: step {excess:.3g} at {f[i]:.4f} Hz'


@pytest.mark.slow
def test_continuous_in_pressure():
    # Continuity in a parameter: 101 pressures 1.9-2.1 bar at the frequencies where the old rule
    # switched (50.65 Hz cut-on, 107.7 Hz for Table 1) and at the 584 Hz longitudinal/flexural crossing.
    f = np.array([50.65, 52.5, 107.7, 584.0])
    for base in (TYRES['default'], TYRES['table1']):
        rows = [hf.hub_force_transfer(base.replace(pressure_pa=p), f).total
                for p in np.linspace(1.9e5, 2.1e5, 101)]
        values = np.array(rows)
        for j in range(f.size):
            excess, _ = jump_excess(values[:, j])
            assert excess <= LIMIT, f'{base.name} at {f[j]} Hz: step {excess:.3g} in pressure'


def test_kx_is_a_pure_function_of_tyre_and_frequency():
    # No dependence on the other frequencies asked for (no root tracking along the grid).
    tyre = TYRES['table1']
    grid = np.array([10.0, 52.3, 107.7, 384.9, 2999.0])
    together = bm.belt_foundation(tyre, grid).belt_wavenumber_per_m
    alone = np.array([bm.belt_foundation(tyre, np.array([x])).belt_wavenumber_per_m[0] for x in grid])
    np.testing.assert_allclose(together, alone, rtol=1e-13, atol=0)


@pytest.mark.parametrize('name', sorted(TYRES))
def test_kx_zero_below_cut_on_so_static_stiffness_unchanged(name):
    # Section 3.3: "the static stiffness does not involve travelling waves": k_x is exactly 0 below
    # the belt cut-on (first non-zero k_x measured at 51.5-52.9 Hz for these four tyres).
    f = np.arange(0.0, 50.0, 0.5)
    assert np.all(bm.belt_foundation(TYRES[name], f).belt_wavenumber_per_m == 0.0)
