"""Belt ring: dispersion reduces to Eq. (2), six-wave vs Fourier, reciprocity, passivity, rigid-ring limits."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from helpers.paths import DEFAULT_CONFIG
from tyre_wave_ros.model import belt as bm
from tyre_wave_ros.model import load_tyre_yaml, wave_equation

TYRE = load_tyre_yaml(DEFAULT_CONFIG)
RING = bm.ring_properties(TYRE.belt, TYRE.sidewall)
F = np.geomspace(10.0, 2000.0, 60)


def _eq2_roots_z2(ring: bm.RingProperties, omega: float) -> np.ndarray:
    """Eq. (2) transcribed independently (z = k a), roots z**2 for the belt constants."""
    a, ax = ring.radius_m, ring.axial_n_per_m
    s_b, n_b, pa_b = ring.shear_n_per_m / ax, ring.tension_n_per_m / ax, ring.pressure_pa * a / ax
    r_b = a * a * ring.shear_n_per_m / ring.bending_n_m
    zl2 = (a * omega) ** 2 * ring.mass_per_area_kg_per_m2 / ax
    zs2 = (a * omega) ** 2 * ring.rotational_inertia_kg / ring.bending_n_m
    c3 = s_b + n_b
    c2 = -(zl2 + pa_b - n_b * r_b + (s_b + n_b) * (1 + zs2 + zl2))
    c1 = -zl2 * (1 - pa_b - s_b - zl2 + n_b * r_b - zs2 * (s_b + n_b)) + (zs2 - r_b) * (n_b + pa_b + zl2)
    c0 = (1 - pa_b - zl2) * (zs2 - r_b) * zl2
    return np.roots([c3, c2, c1, c0])


def _match(a: np.ndarray, b: np.ndarray) -> float:
    """Largest relative distance between two root sets (each root matched to its nearest)."""
    return max(np.min(np.abs(b - x)) / np.abs(x) for x in a)


@pytest.mark.parametrize('tension_model', ['pressure_radius', 'radial_balance'])
def test_zero_foundation_dispersion_is_eq2(tension_model):
    # Root-finding precision ~1e-12; 1e-9 leaves room for the cubic's conditioning.
    tyre = TYRE.replace(belt__tension_model=tension_model)
    ring = bm.ring_properties(tyre.belt, tyre.sidewall)
    k = bm.wavenumbers(ring, F)
    for i, f in enumerate(F):
        z2 = (k[i] * ring.radius_m) ** 2
        assert _match(z2, _eq2_roots_z2(ring, 2 * np.pi * f)) < 1e-9


def test_zero_foundation_matches_colleague_wave_equation():
    omega = 2 * np.pi * F
    k_ref = wave_equation.solve_wavenumbers(
        RING.radius_m, RING.shear_n_per_m, RING.tension_n_per_m, RING.pressure_pa * RING.radius_m,
        RING.axial_n_per_m, RING.bending_n_m, RING.mass_per_area_kg_per_m2, RING.rotational_inertia_kg, omega)
    k = bm.wavenumbers(RING, F)
    for i in range(F.size):
        assert _match(k[i], k_ref[i]) < 1e-9
    assert np.all(k.imag <= 0)


def test_foundation_roots_are_zeros_of_the_ring_matrix():
    # Independent of the cubic coefficients: det of the 3x3 operator at the roots.
    k_r = 1.0e7 * (1 + 0.1j) * np.ones(F.size)
    k_c = 2.0e6 * (1 + 0.1j) * np.ones(F.size)
    k = bm.wavenumbers(RING, F, k_r, k_c)
    omega = 2 * np.pi * F[:, None]
    det = np.linalg.det(bm.ring_matrix(RING, omega, -1j * k, k_r[:, None], k_c[:, None]))
    # scale: same determinant with |entries| (no cancellation); 1e-9 relative
    mat = bm.ring_matrix(RING, omega, -1j * k, k_r[:, None], k_c[:, None])
    scale = np.abs(mat[..., 0, 0] * mat[..., 1, 1] * mat[..., 2, 2]) + np.abs(
        mat[..., 0, 1] * mat[..., 1, 0] * mat[..., 2, 2]) + np.abs(mat[..., 0, 2] * mat[..., 2, 0] * mat[..., 1, 1])
    assert np.max(np.abs(det) / scale) < 1e-9
    assert np.all(k.imag < 0)


def _tyre_foundation(f):
    found = bm.belt_foundation(TYRE, f)
    return found.per_area(TYRE.belt.width_m)


@pytest.mark.parametrize('load', ['radial', 'tangential'])
@pytest.mark.parametrize('foundation', ['tyre', 'constant'])
def test_six_wave_equals_fourier(load, foundation):
    # The brief's 1e-6; the tail-corrected series reaches ~1e-10, so this is no loose margin.
    f = np.geomspace(10.0, 2000.0, 40)
    if foundation == 'tyre':
        k_r, k_c = _tyre_foundation(f)
    else:
        k_r, k_c = 1.0e7 * (1 + 0.1j) * np.ones(f.size), 2.0e6 * (1 + 0.1j) * np.ones(f.size)
    r = bm.ring_forced_response(RING, f, np.array([0.0, np.pi]), k_r, k_c, load)
    six = r.w_m if load == 'radial' else r.u_m
    at0, atpi = bm.ring_forced_response_fourier(RING, f, k_r, k_c, load, n_max=400)
    assert np.max(np.abs(at0 / six[:, 0] - 1)) < 1e-6
    assert np.max(np.abs(atpi / six[:, 1] - 1)) < 1e-6


def test_fourier_without_tail_converges_slowly():
    # The tail correction is needed: the plain truncated sum is off by far more than 1e-6.
    f = np.array([100.0, 500.0])
    k_r, k_c = 1.0e7 * np.ones(2), 2.0e6 * np.ones(2)
    six = bm.ring_forced_response(RING, f, np.array([0.0]), k_r, k_c).w_m[:, 0]
    plain, _ = bm.ring_forced_response_fourier(RING, f, k_r, k_c, n_max=400, tail=False)
    assert np.max(np.abs(plain / six - 1)) > 1e-4


@pytest.mark.parametrize('load', ['radial', 'tangential'])
def test_mirror_reciprocity(load):
    # Driven-direction transfer from 0 to theta equals that from theta to 0 (= response at -theta).
    theta = np.linspace(0.1, np.pi - 0.1, 7)
    k_r, k_c = _tyre_foundation(F)
    r = bm.ring_forced_response(RING, F, np.concatenate([theta, 2 * np.pi - theta]), k_r, k_c, load)
    x = r.w_m if load == 'radial' else r.u_m
    n = theta.size
    np.testing.assert_allclose(x[:, :n], x[:, n:], rtol=1e-8, atol=1e-12 * np.abs(x).max())


def test_cross_transfer_not_reciprocal():
    # The reconstructed Part-1 ring is not self-adjoint (docs/belt.md): u due to a radial force at
    # theta differs from w due to a tangential force at the mirrored position.  Assert what it gives.
    k_r, k_c = _tyre_foundation(F)
    th = np.array([1.0])
    u_from_radial = bm.ring_forced_response(RING, F, th, k_r, k_c, 'radial').u_m[:, 0]
    w_from_tang = bm.ring_forced_response(RING, F, 2 * np.pi - th, k_r, k_c, 'tangential').w_m[:, 0]
    assert np.max(np.abs(u_from_radial + w_from_tang) / np.abs(u_from_radial)) > 1e-3


def test_rigid_ring_limit():
    # A very stiff ring on a foundation moves as a rigid body: radial line force f per width ->
    # translation X = f / (pi a (k_r + k_c)); tangential -> also rotation u = f / (2 pi a k_c).
    stiff = dataclasses.replace(RING, shear_n_per_m=RING.shear_n_per_m * 1e7, axial_n_per_m=RING.axial_n_per_m * 1e7,
                                bending_n_m=RING.bending_n_m * 1e7, tension_n_per_m=0.0, pressure_pa=0.0)
    f = np.array([0.01])
    k_r, k_c = np.array([1.0e7 + 0j]), np.array([2.0e6 + 0j])
    a = RING.radius_m
    rad = bm.ring_forced_response(stiff, f, np.array([0.0, np.pi]), k_r, k_c, 'radial')
    x = 1.0 / (np.pi * a * (k_r + k_c))
    # Measured: the deviation from the rigid limit falls exactly as 1/(stiffness factor)
    # (1.1e-2 at 1e4, 1.1e-3 at 1e5, ...), i.e. it is the ring's elastic deformation; at 1e7 it is
    # 1.2e-5, so 5e-5 tests the limit with a factor-4 margin.
    np.testing.assert_allclose(rad.w_m[0], [x[0], -x[0]], rtol=5e-5)
    tan = bm.ring_forced_response(stiff, f, np.array([0.0]), k_r, k_c, 'tangential')
    np.testing.assert_allclose(tan.u_m[0, 0], x[0] + 1.0 / (2 * np.pi * a * k_c[0]), rtol=5e-5)


def test_input_mobility_is_passive():
    f = np.linspace(1.0, 2000.0, 400)
    m = bm.belt_line_mobilities(TYRE, f)
    assert np.all(m.radial_input.real > 0)
    assert np.all(m.tangential_input.real > 0)


def test_mobility_static_limit_is_zero_not_nan():
    m = bm.belt_line_mobilities(TYRE, np.array([0.0, 1e-6]))
    assert np.all(np.isfinite(m.radial_input)) and m.radial_input[0] == 0


def test_free_belt_waves_satisfy_edge_conditions():
    f = np.array([20.0, 150.0, 800.0])
    k_r, k_c = _tyre_foundation(f)
    for edge in ('clamped', 'pinned'):
        w = bm.free_belt_waves(RING, f, k_r, k_c, 0.17, edge)
        l_b = w.length_m
        assert l_b == pytest.approx(2 * RING.radius_m * (np.pi - 0.17))
        for c in (0.0, l_b):
            ef, eb = np.exp(-1j * w.k * c), np.exp(-1j * w.k * (l_b - c))
            disp = np.sum(w.forward * ef + w.backward * eb, axis=-1)
            u = np.sum(w.ratio_u * (w.forward * ef - w.backward * eb), axis=-1)
            np.testing.assert_allclose(disp, 1.0, atol=1e-9)
            np.testing.assert_allclose(u, 0.0, atol=1e-9)


def test_radial_balance_tension_by_hand():
    sw, bt = TYRE.sidewall, TYRE.belt
    a_s = sw.length_m / (2 * sw.half_angle_rad)
    expected = bt.radius_m * (sw.pressure_pa - 2 * sw.pressure_pa * a_s * np.sin(sw.contact_angle_rad) / bt.width_m)
    assert bm.belt_tension_n_per_m(bt, sw) == pytest.approx(expected, rel=1e-12)
    assert bm.belt_tension_n_per_m(TYRE.replace(belt__tension_model='pressure_radius').belt, sw) == pytest.approx(
        sw.pressure_pa * bt.radius_m)


def test_line_displacement_response():
    # Imposed w(0) = 1: the force needed is the inverse input compliance, and the response is the
    # force response scaled by it (so w(0) = 1 exactly, and w(pi) = G(pi)/G(0)).
    f = np.array([30.0, 300.0])
    k_r, k_c = _tyre_foundation(f)
    disp, force = bm.ring_displacement_response(RING, f, np.array([0.0, np.pi]), k_r, k_c)
    np.testing.assert_allclose(disp.w_m[:, 0], 1.0, rtol=1e-12)
    ref = bm.ring_forced_response(RING, f, np.array([0.0, np.pi]), k_r, k_c)
    np.testing.assert_allclose(disp.w_m[:, 1], ref.w_m[:, 1] / ref.w_m[:, 0], rtol=1e-12)
    np.testing.assert_allclose(force, 1.0 / ref.w_m[:, 0], rtol=1e-12)
    assert np.all(force.imag > 0)      # passive dynamic stiffness at these frequencies (loss)


def test_dominant_wavenumber_static_and_continuous():
    # Section 3.3: below the cut-on no travelling wave, k_x = 0, so the modified side-wall stiffness
    # equals the plain one statically; and k_x has no step (a step showed in Figs. 16/21 with
    # simpler selection rules, docs/belt.md): largest change < 1 1/m per Hz (measured 0.66 at 385 Hz).
    f = np.arange(0.0, 3001.0, 1.0)
    found = bm.belt_foundation(TYRE, f)
    k_x = found.belt_wavenumber_per_m
    assert np.all(k_x[f < 45] == 0)
    assert np.max(np.abs(np.diff(k_x))) < 1.0
    plain = bm.belt_foundation(TYRE.replace(coupling__belt_sidewall_stiffness='plain'), f[:1])
    # width averaging moves the static value by 4e-5 (test_hubforce), hence 1e-4
    assert found.radial_input[0] == pytest.approx(plain.radial_input[0], rel=1e-4)


def test_cubic_solver_against_numpy_roots():
    # Cardano + Newton (with eigenvalue fallback) against np.roots: random complex cubics to 1e-10
    # relative; a double root only to ~sqrt(eps) (inherent conditioning), a triple root exactly here.
    rng = np.random.default_rng(7)
    coeffs = rng.normal(size=(200, 4)) + 1j * rng.normal(size=(200, 4))
    coeffs[:, 0] *= 10 ** rng.uniform(-6, 6, 200)
    mine = bm.cubic_roots(coeffs)
    for row, roots in zip(coeffs, mine, strict=True):
        assert _match(roots, np.roots(row)) < 1e-10
    special = bm.cubic_roots(np.array([[1, -3, 3, -1], [1, -4, 5, -2]], dtype=complex))
    np.testing.assert_allclose(special[0], 1.0, atol=1e-12)
    assert _match(special[1], np.array([2.0, 1.0, 1.0])) < 1e-7


# ---------------------------------------------------------------------------
# The Hurwitz zeta of the Fourier tail (replaces scipy.special.zeta in the model)
# ---------------------------------------------------------------------------

def test_hurwitz_zeta_closed_forms():
    # zeta(2, 1) = pi^2/6, zeta(4, 1) = pi^4/90, zeta(2, 1/2) = (2^2 - 1) zeta(2) = pi^2/2,
    # zeta(2, q) - zeta(2, q + 1) = q^-2 (the recurrence), all to a few ulp.
    assert bm.hurwitz_zeta(2.0, 1.0) == pytest.approx(np.pi ** 2 / 6, rel=4e-16)
    assert bm.hurwitz_zeta(4.0, 1.0) == pytest.approx(np.pi ** 4 / 90, rel=4e-16)
    assert bm.hurwitz_zeta(2.0, 0.5) == pytest.approx(np.pi ** 2 / 2, rel=4e-16)
    for q in (0.3, 19.5, 401.0):
        assert bm.hurwitz_zeta(6.0, q) - bm.hurwitz_zeta(6.0, q + 1.0) == pytest.approx(q ** -6.0, rel=1e-12)


@pytest.mark.parametrize('s', [1.5, 2.0, 3.0, 4.0, 6.0, 8.0])
def test_hurwitz_zeta_equals_scipy(s):
    from scipy.special import zeta

    for q in (0.01, 0.5, 1.0, 1.5, 7.0, 19.9, 20.0, 200.5, 201.0, 401.0, 1e4, 1e7):
        assert bm.hurwitz_zeta(s, q) == pytest.approx(float(zeta(s, q)), rel=1e-15, abs=0.0), (s, q)


@pytest.mark.parametrize(('s', 'q'), [(1.0, 1.0), (0.5, 2.0), (2.0, 0.0), (2.0, -1.0), (float('nan'), 1.0)])
def test_hurwitz_zeta_refuses_outside_its_domain(s, q):
    with pytest.raises(ValueError, match='s > 1 and q > 0'):
        bm.hurwitz_zeta(s, q)
