"""Side-wall boundary problem and dynamic stiffness (Eqs. 13-34): independent checks."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from helpers.paths import DEFAULT_CONFIG, TABLE1_CONFIG
from tyre_wave_ros.model import load_tyre_yaml
from tyre_wave_ros.model.sidewall import (
    SidewallSingularError,
    sidewall_moduli,
    sidewall_stiffness_matrices,
    sidewall_wavenumbers,
    state_space_stiffness_matrices,
)

F_SWEEP = np.geomspace(0.1, 1e4, 1500)


@pytest.fixture(scope='module')
def table1():
    return load_tyre_yaml(TABLE1_CONFIG)


def _lossless(tyre):
    return tyre.replace(sidewall__loss_factor_shear=0.0, sidewall__loss_factor_bending=0.0,
                        sidewall__loss_factor_axial=0.0, sidewall__loss_factor_tension=0.0)


def _rel(a, b):
    """Largest error relative to the largest entry of each 2x2 matrix."""
    return float(np.max(np.abs(a - b) / np.abs(b).max(axis=(-2, -1), keepdims=True)))


# ---------------------------------------------------------------------------
# Second method: the ODEs integrated with solve_ivp (multiple shooting), no wavenumbers.
# ---------------------------------------------------------------------------

def _ode_stiffness(sw, f_hz, n_sub):
    """Input and transfer stiffness from direct integration of the six first-order ODEs.

    y = (w, w', u, u', beta, beta'); equations written out here from the paper's Eqs. (25)-(29) and the
    moment balance whose determinant is Eq. (2) (see wave_equation.py). The side-wall is cut in n_sub
    pieces; the transfer matrix of one piece is integrated with DOP853 (the system is autonomous, so
    every piece has the same one); continuity plus the six boundary conditions are solved at once.
    """
    m = sidewall_moduli(sw)
    a, s, b, ax, nt, pr = m.radius_m, m.shear, m.bending, m.axial, m.tension, m.pressure_radius
    om2 = (2 * np.pi * f_hz) ** 2
    mu, inertia = m.mass_per_area, m.rotational_inertia

    def rhs(_s, yy):
        y = yy.reshape(6, 6)
        w, dw, u, du, be, dbe = y
        nd = ax * (du + w / a)                              # Eq. (29)
        d2w = (s * dbe + nt * du / a + nd / a - pr * w / a ** 2 - mu * om2 * w) / (s + nt)   # radial, pr = P a
        d2u = -dw / a - mu * om2 * u / ax                   # longitudinal
        d2b = -dw / a ** 2 - (s / b) * (dw - be) - inertia * om2 * be / b               # moment
        return np.stack([dw, d2w, du, d2u, dbe, d2b]).reshape(-1)

    h = m.length_m / n_sub
    sol = solve_ivp(rhs, (0.0, h), np.eye(6, dtype=complex).reshape(-1), method='DOP853',
                    rtol=1e-13, atol=1e-13)
    trans = sol.y[:, -1].reshape(6, 6)
    size = 6 * (n_sub + 1)
    big = np.zeros((size, size), dtype=complex)
    for i in range(n_sub):
        big[6 * i:6 * i + 6, 6 * i:6 * i + 6] = trans
        big[6 * i:6 * i + 6, 6 * i + 6:6 * i + 12] = -np.eye(6)
    e = np.eye(6)
    rot0 = {'free': e[5], 'clamped': e[4]}[sw.belt_end_condition]          # beta'(0) = 0 or beta(0) = 0
    rotl = {'clamped': e[4], 'pinned': e[5]}[sw.hub_end_condition]          # beta(l) = 0 or beta'(l) = 0
    big[6 * n_sub:6 * n_sub + 3, 0:6] = [e[0], e[2], rot0]
    big[6 * n_sub + 3:, 6 * n_sub:] = [rotl, e[0], e[2]]
    c1, s1 = np.cos(m.contact_angle_rad), np.sin(m.contact_angle_rad)
    c2, s2 = np.cos(m.hub_angle_rad), np.sin(m.hub_angle_rad)
    phi1 = np.array([[-c1, s1], [s1, c1]])
    phi2 = np.array([[c2, s2], [s2, -c2]])
    r = np.zeros((size, 2), dtype=complex)
    r[6 * n_sub:6 * n_sub + 2] = phi1
    y = np.linalg.solve(big, r)
    forces = np.array([[0, s + nt, -nt / a, 0, -s, 0], [ax / a, 0, 0, ax, 0, 0]])   # F, N on the state
    k_in = -phi1 @ forces @ y[:6]
    k_tr = phi2 @ forces @ y[6 * n_sub:]
    return k_in, k_tr


@pytest.mark.parametrize('f_hz', [0.5, 50.0, 220.0, 400.0, 1000.0, 3000.0])
@pytest.mark.parametrize('ends', [('free', 'clamped'), ('clamped', 'pinned')])
def test_wave_solution_matches_direct_ode_integration(table1, f_hz, ends):
    # Two independent solutions of the same boundary-value problem; 1e-8 relative (the brief's bar).
    # Measured agreement is 1e-14..2e-13 (Table 1): DOP853 at rtol 1e-13 over pieces growing at most e^2.
    tyre = table1.replace(sidewall__belt_end_condition=ends[0], sidewall__hub_end_condition=ends[1])
    sw = tyre.sidewall
    kmax = np.abs(sidewall_wavenumbers(sw, [f_hz])).max()
    n_sub = max(8, int(np.ceil(kmax * sw.length_m / 2)))
    k_in, k_tr = _ode_stiffness(sw, f_hz, n_sub)
    wave = sidewall_stiffness_matrices(sw, [f_hz])
    assert _rel(wave.input_n_per_m2[0], k_in) < 1e-8
    assert _rel(wave.transfer_n_per_m2[0], k_tr) < 1e-8


@pytest.mark.parametrize('cfg', [TABLE1_CONFIG, DEFAULT_CONFIG])
def test_wave_solution_matches_state_space_over_band(cfg):
    # Third method (matrix exponentials, used for 0 Hz): agreement to 1e-9 over 0.1 Hz - 10 kHz,
    # also with elastic rotational springs at both ends (the rows of the wave solution and the
    # state-space solution share only the spring law B beta' = +-k beta).
    tyre = load_tyre_yaml(cfg).replace(sidewall__belt_end_condition='elastic',
                                       sidewall__belt_end_rotational_stiffness_n_per_rad=30.0,
                                       sidewall__hub_end_condition='elastic',
                                       sidewall__hub_end_rotational_stiffness_n_per_rad=300.0)
    f = np.geomspace(0.1, 1e4, 12)
    for t in (tyre, load_tyre_yaml(cfg)):
        wave = sidewall_stiffness_matrices(t.sidewall, f)
        ss = state_space_stiffness_matrices(t.sidewall, f)
        assert _rel(wave.input_n_per_m2, ss.input_n_per_m2) < 1e-9
        assert _rel(wave.transfer_n_per_m2, ss.transfer_n_per_m2) < 1e-9


def test_elastic_end_spans_free_to_clamped(table1):
    # A rotational spring interpolates: k = 0 is the zero-moment end, k -> infinity the clamped end.
    f = np.array([10.0, 300.0, 2000.0])
    free = sidewall_stiffness_matrices(table1.sidewall, f).input_n_per_m2
    clamped = sidewall_stiffness_matrices(table1.replace(sidewall__belt_end_condition='clamped').sidewall,
                                          f).input_n_per_m2

    def spring(k):
        return sidewall_stiffness_matrices(table1.replace(
            sidewall__belt_end_condition='elastic',
            sidewall__belt_end_rotational_stiffness_n_per_rad=k).sidewall, f).input_n_per_m2

    assert _rel(spring(0.0), free) < 1e-12
    assert _rel(spring(1e9), clamped) < 1e-6    # residual ~ B k_3 / k_spring ~ 1e-7


# ---------------------------------------------------------------------------
# Hand-derived limits
# ---------------------------------------------------------------------------

def _membrane(sw, axial):
    """Return the static stiffness of a pressurised membrane arc (no bending, no shear), derived by hand.

    Longitudinal: N' = 0, N = n0 = A (u' + w/a). Radial: N_s (w'' - u'/a) + P w/a - n0/a = 0, so
    w'' + lam^2 w = n0 (1 + N_s/A) / (a N_s), lam^2 = 1/a^2 + P/(a N_s); w = C1 cos + C2 sin + W0.
    Conditions w(0) = w1, u(0) = u1, w(l) = 0, u(l) = 0 fix C1, C2, n0; F = N_s (w' - u/a).
    """
    a, ln, p = sw.radius_m, sw.length_m, sw.pressure_pa
    ns = p * a
    lam = np.sqrt(1 / a ** 2 + p / (a * ns))
    c, s = np.cos(lam * ln), np.sin(lam * ln)
    g = (1 + ns / axial) / (a * ns * lam ** 2)
    p1, p2 = sw.contact_angle_rad, sw.hub_angle_rad
    phi1 = np.array([[-np.cos(p1), np.sin(p1)], [np.sin(p1), np.cos(p1)]])
    phi2 = np.array([[np.cos(p2), np.sin(p2)], [np.sin(p2), -np.cos(p2)]])
    k_in, k_tr = np.zeros((2, 2)), np.zeros((2, 2))
    for j in range(2):
        w1, u1 = phi1[:, j]
        mat = np.array([[1, 0, g], [c, s, g], [-s / (lam * a), -(1 - c) / (lam * a), ln / axial - g * ln / a]])
        c1, c2, n0 = np.linalg.solve(mat, [w1, 0, -u1])
        k_in[:, j] = -phi1 @ [ns * (c2 * lam - u1 / a), n0]
        k_tr[:, j] = phi2 @ [ns * lam * (-c1 * s + c2 * c), n0]
    return k_in, k_tr


def _thin(tyre, eps, r_bar):
    """Return the same side-wall with S = eps N_s and R = a^2 S / B = r_bar, lossless."""
    sw = tyre.sidewall
    th = 2 * sw.radius_m / np.sqrt(r_bar)        # R = 4 a^2 / t^2 for B = G t^3 / 4
    return _lossless(tyre.replace(sidewall__thickness_m=th,
                                  sidewall__shear_modulus_pa=eps * sw.tension_n_per_m / th))


@pytest.mark.parametrize('cfg', [TABLE1_CONFIG, DEFAULT_CONFIG])
def test_static_limit_equals_hand_derived_membrane(cfg):
    # With S = 1e-4 N_s and R = 1e6 the model's 0 Hz stiffness must approach the membrane; the
    # neglected terms are O(eps) and O(R^-1/2); measured 2e-7 (converging as eps^1.5), bound 1e-5.
    thin = _thin(load_tyre_yaml(cfg), 1e-4, 1e6)
    k = sidewall_stiffness_matrices(thin.sidewall, [0.0])
    k_in, k_tr = _membrane(thin.sidewall, thin.sidewall.axial_stiffness_n_per_m)
    assert _rel(k.input_n_per_m2[0], k_in) < 1e-5
    assert _rel(k.transfer_n_per_m2[0], k_tr) < 1e-5


def test_inextensible_arc_limit(table1):
    # Paper 2.6.1: "2e6 N/m^2 from the expression for an inelastic side-wall". The hand membrane with
    # A -> infinity gives 2.23e6 for Table 1 (11 % above the quoted 2e6); the model with A x 1e6 and
    # S, B -> 0 reaches it (bound 1e-4: eps = 1e-4 terms plus N/A = 2e-7).
    thin = _thin(table1, 1e-4, 1e6).replace(sidewall__axial_stiffness_n_per_m=1e11)
    k_inf, _ = _membrane(thin.sidewall, np.inf)
    assert k_inf[0, 0] == pytest.approx(2e6, rel=0.15)
    k = sidewall_stiffness_matrices(thin.sidewall, [0.0]).input_n_per_m2[0]
    assert _rel(k, k_inf) < 1e-4
    # and the stretching side-wall of Table 1 is softer, as the paper says (1.69e6 < 2.23e6)
    assert sidewall_stiffness_matrices(table1.sidewall, [0.0]).vertical_input[0].real < 0.8 * k_inf[0, 0]


# ---------------------------------------------------------------------------
# Physical properties
# ---------------------------------------------------------------------------

@pytest.mark.parametrize('cfg', [TABLE1_CONFIG, DEFAULT_CONFIG])
def test_stiffness_real_without_damping(cfg):
    # All eta = 0: every stiffness is real (|Im| < 1e-9 |K|: rounding, amplified near resonances).
    # The printed sign of Eq. (32) gives |Im K|/|K| up to 0.97 here (docs/sidewall.md).
    t = _lossless(load_tyre_yaml(cfg))
    f = np.concatenate([[0.0], F_SWEEP[::10]])
    k = sidewall_stiffness_matrices(t.sidewall, f)
    for mat in (k.input_n_per_m2, k.transfer_n_per_m2):
        assert np.max(np.abs(mat.imag) / np.abs(mat).max(axis=(1, 2), keepdims=True)) < 1e-9


@pytest.mark.parametrize('cfg', [TABLE1_CONFIG, DEFAULT_CONFIG])
def test_input_stiffness_is_passive_with_damping(cfg):
    # exp(+i w t) and complex moduli: the driving-point stiffnesses have Im K > 0 (dissipation).
    k = sidewall_stiffness_matrices(load_tyre_yaml(cfg).sidewall, np.concatenate([[0.0], F_SWEEP]))
    assert np.all(k.vertical_input.imag > 0)
    assert np.all(k.horizontal_input.imag > 0)


def test_no_overflow_or_nan_over_band(table1):
    for cfg in (TABLE1_CONFIG, DEFAULT_CONFIG):
        k = sidewall_stiffness_matrices(load_tyre_yaml(cfg).sidewall, np.concatenate([[0.0], F_SWEEP]))
        assert np.all(np.isfinite(k.input_n_per_m2)) and np.all(np.isfinite(k.transfer_n_per_m2))


def test_vectorised_equals_per_frequency(table1):
    # Row-wise operations only: the batched result equals the one-frequency result to rounding.
    f = np.array([0.0, 0.1, 7.0, 220.0, 410.0, 2500.0, 1e4])
    k = sidewall_stiffness_matrices(table1.sidewall, f)
    for i, fi in enumerate(f):
        one = sidewall_stiffness_matrices(table1.sidewall, [fi])
        np.testing.assert_allclose(one.input_n_per_m2[0], k.input_n_per_m2[i], rtol=1e-13, atol=0)
        np.testing.assert_allclose(one.transfer_n_per_m2[0], k.transfer_n_per_m2[i], rtol=1e-13, atol=0)


def test_static_value_is_the_low_frequency_limit(table1):
    # 0 Hz (state-space) vs 1e-3 Hz (wave solution, or its fallback): the difference is O(f^2), 1e-6.
    k = sidewall_stiffness_matrices(table1.sidewall, [0.0, 1e-3, 0.1])
    assert _rel(k.input_n_per_m2[1], k.input_n_per_m2[0]) < 1e-6
    assert _rel(k.transfer_n_per_m2[1], k.transfer_n_per_m2[0]) < 1e-6
    assert _rel(k.input_n_per_m2[2], k.input_n_per_m2[0]) < 1e-3


def test_singular_system_is_reported(table1):
    # Two coincident wavenumber pairs make two pairs of columns of Eq. (23) equal: singular.
    f = np.array([100.0, 200.0])
    k = sidewall_wavenumbers(table1.sidewall, f)
    k[:, 1] = k[:, 0]
    with pytest.raises(SidewallSingularError, match='singular at 100 Hz'):
        sidewall_stiffness_matrices(table1.sidewall, f, wavenumbers=k)


def test_accessors_and_shapes(table1):
    k = sidewall_stiffness_matrices(table1.sidewall, [1.0, 2.0, 3.0])
    assert k.input_n_per_m2.shape == k.transfer_n_per_m2.shape == (3, 2, 2)
    np.testing.assert_array_equal(k.vertical_input, k.input_n_per_m2[:, 0, 0])
    np.testing.assert_array_equal(k.horizontal_transfer, k.transfer_n_per_m2[:, 1, 1])
    with pytest.raises(ValueError, match='frequency_hz'):
        sidewall_stiffness_matrices(table1.sidewall, [-1.0])


def test_registered_quantities_match_model(table1):
    from tyre_wave_ros.model import quantities

    f = np.array([0.0, 10.0, 500.0])
    k = sidewall_stiffness_matrices(table1.sidewall, f)
    for name, ref in [('sidewall_vertical_input', k.vertical_input),
                      ('sidewall_vertical_transfer', k.vertical_transfer),
                      ('sidewall_horizontal_input', k.horizontal_input),
                      ('sidewall_horizontal_transfer', k.horizontal_transfer)]:
        values, unit = quantities.evaluate(name, table1, f)
        assert unit == 'N/m^2'
        np.testing.assert_array_equal(values, ref)
    roots = sidewall_wavenumbers(table1.sidewall, f)
    for p in range(3):
        values, unit = quantities.evaluate(f'sidewall_wavenumber_root{p + 1}', table1, f)
        assert unit == '1/m'
        np.testing.assert_array_equal(values, roots[:, p])


def test_nearly_coincident_roots_warn(table1):
    # Roots 1 and 2 a relative 1e-9 apart: the estimated reciprocal condition number is ~3e-10,
    # below WARN_RCOND = 1e-8 and above SINGULAR_RCOND = 1e-13: a warning, not an error.
    from tyre_wave_ros.model.sidewall import SidewallConditioningWarning

    f = np.array([100.0, 200.0])
    k = sidewall_wavenumbers(table1.sidewall, f)
    k[:, 1] = k[:, 0] * (1 + 1e-9)
    with pytest.warns(SidewallConditioningWarning, match='ill-conditioned at 100 Hz'):
        sidewall_stiffness_matrices(table1.sidewall, f, wavenumbers=k)


def test_long_grids_in_chunks_equal_one_pass():
    """A grid longer than CHUNK_FREQUENCIES is evaluated in chunks; the result must not depend on it."""
    from tyre_wave_ros.model.sidewall import stiffness as sidewall_module

    sw = load_tyre_yaml(TABLE1_CONFIG).sidewall
    f = np.concatenate([[0.0], np.geomspace(0.1, 1e4, 2500)])
    chunked = sidewall_module.sidewall_stiffness_matrices(sw, f)
    single = sidewall_module.sidewall_stiffness_matrices_unchunked(sw, f, None, None, None)
    assert f.size > sidewall_module.CHUNK_FREQUENCIES
    np.testing.assert_array_equal(chunked.frequency_hz, f)
    np.testing.assert_allclose(chunked.input_n_per_m2, single.input_n_per_m2, rtol=1e-13, atol=0)
    np.testing.assert_allclose(chunked.transfer_n_per_m2, single.transfer_n_per_m2, rtol=1e-13, atol=0)
