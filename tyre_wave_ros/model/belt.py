"""The belt: a curved, tensioned, pressurised Timoshenko ring on two side-wall foundations.

The belt model is Part 1 of Pinnington's paper (its Ref. [3]), which is not
available; this module reconstructs it (derivation in ``docs/belt.md``) so that
its unloaded dispersion relation is *exactly* Eq. (2) of Part 2 written with
the belt's parameters and radius (verified numerically in
``test/test_belt_dispersion.py``).  Per unit width of belt, with ``c = a theta``
the arc coordinate, ``w`` radial (positive outwards), ``u`` circumferential
(positive towards +c), ``beta`` the bending rotation, and ``' = d/dc``:

* strains: ``eps = u' + w/a`` (Eq. 29 with the belt radius), ``gamma = w' - beta``,
  ``Phi = w' - u/a`` (Eq. 26, sign reversed), ``kappa = beta' + w/a**2``;
* resultants: ``N_d = A eps``, ``Q = S gamma``, ``M = B kappa`` and the net
  transverse force ``F = Q + N Phi`` (Eq. 28);
* radial:       ``F' - N_d/a + P w/a - k_r w + mu omega**2 w + q_r = 0``;
* tangential:   ``N_d' - k_c u + mu omega**2 u + q_t = 0``;
* rotation:     ``M' + Q + I omega**2 beta = 0``.

``k_r = 2 K_r / b`` and ``k_c = 2 K_c / b`` (N/m^3) are the two side-walls'
radial and circumferential dynamic stiffnesses per length (N/m^2) spread over
the belt width ``b``.  With ``k_r = k_c = 0`` the determinant of this system is
Eq. (2) with ``S_s, N_s, P a_s, A_s, B_s, mu_s, I_s, a_s`` replaced by the belt's
``S_c, N_c, P a, A_c, B_c, mu, I_c, a``.  The tangential equation has no shear
or tension term: that is what Eq. (9) (the u/w ratio ``-i z/(z**2 - z_L**2)``)
requires; the curvature ``kappa`` contains ``w/a**2``: that is what the
numerator ``1 + R`` of ``E_p`` (Eq. 11) requires.  The reconstructed system is
*not* self-adjoint (the cross terms u-w and beta-w are not symmetric), so the
cross transfer functions are not reciprocal; the radial-radial and
tangential-tangential transfers are (mirror symmetry of the ring), and the tests
check exactly those.

Conventions: ``exp(+i omega t)``; a wave towards +c is ``exp(-i k c)`` with
``Im k < 0``; complex moduli ``X (1 + i eta)``.  A *line* force is a force per
metre of belt width (N/m) applied along a generator of the belt at ``theta = 0``;
line mobility ``Y = v / f`` has the unit ``m^2/(N s)`` (velocity per force per
metre of width).  For a total force ``F = f b`` spread over the width, ``v / F = Y / b``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .parameters import BeltParameters, SidewallParameters, TyreParameters

__all__ = [
    'BeltLineMobilities',
    'BeltPointMobilities',
    'FreeBeltWaves',
    'RingProperties',
    'RingResponse',
    'belt_foundation',
    'belt_line_mobilities',
    'belt_point_mobilities',
    'belt_tension_n_per_m',
    'dispersion_coefficients',
    'dominant_belt_wavenumber',
    'free_belt_waves',
    'ring_forced_response',
    'ring_displacement_response',
    'ring_forced_response_fourier',
    'ring_matrix',
    'ring_properties',
    'wave_ratios',
    'wavenumbers',
]

#: Frequencies below this (Hz) are evaluated at this value: the static limit is
#: reached to ~ (1e-3/50)**2 relative and no 0/0 appears at 0 Hz.
STATIC_FREQUENCY_HZ = 1.0e-3


@dataclass(frozen=True)
class RingProperties:
    """Per-width properties of the belt ring (complex where lossy).

    Attributes
    ----------
    radius_m : float
        Belt radius a, m.
    shear_n_per_m, tension_n_per_m, axial_n_per_m : complex
        S_c (1 + i eta), N_c (1 + i eta_t), A_c (1 + i eta_a), N/m.
    bending_n_m : complex
        B_c (1 + i eta), N m.
    pressure_pa : float
        Inflation pressure P acting on the belt (term ``P w / a``), Pa.
    mass_per_area_kg_per_m2 : float
        mu, kg/m^2.
    rotational_inertia_kg : float
        I_c per area, kg (kg m^2 / m^2).
    cross_twist_n_per_m : complex
        Extra ``w''`` coefficient of a cross-belt mode (``2 H k_m**2``,
        :func:`belt_point_mobilities`); 0 for the one-dimensional (m = 0) belt,
        which is the whole of the paper's Eq. (2) model.
    """

    radius_m: float
    shear_n_per_m: complex
    tension_n_per_m: complex
    axial_n_per_m: complex
    bending_n_m: complex
    pressure_pa: float
    mass_per_area_kg_per_m2: float
    rotational_inertia_kg: float
    cross_twist_n_per_m: complex = 0.0


def belt_tension_n_per_m(belt: BeltParameters, sidewall: SidewallParameters) -> float:
    """Return the static circumferential belt tension per width N_c, N/m (Table 3: "Eq. A.4 [3]").

    * ``pressure_radius``: ``N_c = P a`` (a free pressurised ring);
    * ``radial_balance``: radial equilibrium of a belt element of unit length,
      ``P b = N_c b / a + 2 N_s sin(phi_1)``: the pressure on the belt width is
      carried by the belt hoop tension and by the radial components of the two
      side-wall tensions ``N_s = P a_s`` (Table 1), which leave the belt at the
      angle ``phi_1`` from the axial direction (their normal is ``phi_1`` from the
      vertical, Eq. 13).  Hence ``N_c = a (P - 2 P a_s sin(phi_1) / b)``;
    * ``explicit``: ``belt.tension_n_per_m``.

    Raises
    ------
    ValueError
        If the radial balance gives a compressive (negative) belt tension.
    """
    p = sidewall.pressure_pa
    if belt.tension_model == 'pressure_radius':
        return p * belt.radius_m
    if belt.tension_model == 'explicit':
        return belt.tension_n_per_m
    n_c = belt.radius_m * (p - 2.0 * sidewall.tension_n_per_m * math.sin(sidewall.contact_angle_rad) / belt.width_m)
    if n_c <= 0.0:
        raise ValueError(f'belt.tension_model radial_balance: the side-wall tension carries more than the '
                         f'pressure on the belt (N_c = {n_c:.4g} N/m <= 0); use pressure_radius or explicit')
    return n_c


def ring_properties(belt: BeltParameters, sidewall: SidewallParameters) -> RingProperties:
    """Return the complex per-width ring properties of ``belt`` (Table 3 reading of docs/parameters.md)."""
    eta_bs = belt.loss_factor_bending_shear
    return RingProperties(
        radius_m=belt.radius_m,
        shear_n_per_m=belt.shear_stiffness_circumferential_n_per_m * (1 + 1j * eta_bs),
        tension_n_per_m=belt_tension_n_per_m(belt, sidewall) * (1 + 1j * belt.loss_factor_tension),
        axial_n_per_m=belt.axial_stiffness_circumferential_n_per_m * (1 + 1j * belt.loss_factor_axial),
        bending_n_m=belt.bending_stiffness_circumferential_n_m * (1 + 1j * eta_bs),
        pressure_pa=sidewall.pressure_pa,
        mass_per_area_kg_per_m2=belt.mass_per_area_kg_per_m2,
        rotational_inertia_kg=belt.rotational_inertia_kg,
    )


def _omega(frequency_hz: np.ndarray) -> np.ndarray:
    f = np.asarray(frequency_hz, dtype=float)
    return 2.0 * np.pi * np.maximum(f, STATIC_FREQUENCY_HZ)


def _diagonals(ring: RingProperties, omega: np.ndarray, k_r: np.ndarray, k_c: np.ndarray):
    """Constant and D**2 coefficients of the diagonal of the ring operator (see :func:`ring_matrix`)."""
    a = ring.radius_m
    s, n, ax, b = ring.shear_n_per_m, ring.tension_n_per_m, ring.axial_n_per_m, ring.bending_n_m
    mw2 = ring.mass_per_area_kg_per_m2 * omega ** 2
    p1 = s + n + ring.cross_twist_n_per_m                          # radial, D**2 w (F')
    p0 = -ax / a ** 2 + ring.pressure_pa / a - k_r + mw2           # -N_d/a, P w/a, foundation, inertia
    q1 = ax                                                        # tangential, D**2 u (N_d')
    q0 = mw2 - k_c
    r1 = b                                                         # rotation, D**2 beta (M')
    r0 = -s + ring.rotational_inertia_kg * omega ** 2
    c_uw = (n + ax) * ax / a ** 2                                  # -L12 L21 / D**2
    c_bw = s * (s + b / a ** 2)                                    # -L13 L31 / D**2
    return p1, p0, q1, q0, r1, r0, c_uw, c_bw


def ring_matrix(ring: RingProperties, omega: np.ndarray, d: np.ndarray,
                k_r: np.ndarray | complex = 0.0, k_c: np.ndarray | complex = 0.0) -> np.ndarray:
    """Return the ring operator L(d/dc -> d) acting on (w, u, beta), shape ``broadcast + (3, 3)``.

    Rows: radial, tangential, rotation equation (module docstring); the system
    is ``L y + q = 0`` for a load per area ``q = (q_r, q_t, 0)``.

    Parameters
    ----------
    ring : RingProperties
    omega : ndarray
        Angular frequency, rad/s.
    d : ndarray
        The derivative d/dc, 1/m: ``-i k`` for a wave ``exp(-i k c)``, ``i n / a``
        for the circumferential order n.
    k_r, k_c : complex or ndarray
        Radial and circumferential foundation stiffness per area, N/m^3.
    """
    omega, d, k_r, k_c = np.broadcast_arrays(np.asarray(omega), np.asarray(d), np.asarray(k_r), np.asarray(k_c))
    a = ring.radius_m
    s, n, ax, b = ring.shear_n_per_m, ring.tension_n_per_m, ring.axial_n_per_m, ring.bending_n_m
    p1, p0, q1, q0, r1, r0, _, _ = _diagonals(ring, omega, k_r, k_c)
    out = np.zeros(omega.shape + (3, 3), dtype=complex)
    out[..., 0, 0] = p1 * d ** 2 + p0
    out[..., 0, 1] = -(n + ax) * d / a           # N Phi' (-u'/a) and -N_d/a (-u'/a)
    out[..., 0, 2] = -s * d                      # Q' (-beta')
    out[..., 1, 0] = ax * d / a                  # N_d' (w'/a)
    out[..., 1, 1] = q1 * d ** 2 + q0
    out[..., 2, 0] = (s + b / a ** 2) * d        # Q (w') and M' (w'/a**2)
    out[..., 2, 2] = r1 * d ** 2 + r0
    return out


def dispersion_coefficients(ring: RingProperties, omega: np.ndarray,
                            k_r: np.ndarray | complex = 0.0, k_c: np.ndarray | complex = 0.0) -> np.ndarray:
    """Coefficients of ``det L(-i k) = c3 k**6 + c2 k**4 + c1 k**2 + c0``, shape ``(n, 4)``, highest first.

    Since ``L23 = L32 = 0``, ``det L = L11 L22 L33 - L12 L21 L33 - L13 L31 L22``,
    a cubic in ``x = d**2 = -k**2``.  With ``k_r = k_c = 0`` and the normalisation
    ``z = k a`` this is Eq. (2) times ``-A**2 B / a**6``.
    """
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    omega, k_r, k_c = np.broadcast_arrays(omega, np.asarray(k_r), np.asarray(k_c))
    p1, p0, q1, q0, r1, r0, c_uw, c_bw = _diagonals(ring, omega, k_r, k_c)
    one = np.ones_like(omega, dtype=complex)
    x3 = p1 * q1 * r1 * one
    x2 = p1 * q1 * r0 + p1 * q0 * r1 + p0 * q1 * r1 + c_uw * r1 + c_bw * q1
    x1 = p1 * q0 * r0 + p0 * q1 * r0 + p0 * q0 * r1 + c_uw * r0 + c_bw * q0
    x0 = p0 * q0 * r0 * one
    # substitute x = -k**2
    return np.stack([-x3, x2, -x1, x0], axis=-1)


def _cubic_roots(coeffs: np.ndarray) -> np.ndarray:
    """Roots of batched cubics ``c3 y**3 + c2 y**2 + c1 y + c0``, shape ``coeffs.shape[:-1] + (3,)``.

    Cardano's formula on the depressed cubic (the larger-modulus branch of the
    square root, so no cancellation), then three Newton steps on the original
    cubic.  Rows whose polished residual is not small (near-coincident roots)
    are recomputed from the companion matrix eigenvalues.  Cardano is ~10x
    faster than batched ``eigvals`` for 3x3 (benchmark, docs/belt.md).
    """
    c = coeffs / coeffs[..., :1]
    a2, a1, a0 = c[..., 1:2], c[..., 2:3], c[..., 3:4]
    p = a1 - a2 ** 2 / 3.0
    q = 2.0 * a2 ** 3 / 27.0 - a2 * a1 / 3.0 + a0
    disc = np.sqrt(q * q / 4.0 + p ** 3 / 27.0 + 0j)
    s1, s2 = -q / 2.0 + disc, -q / 2.0 - disc
    u = np.power(np.where(np.abs(s1) >= np.abs(s2), s1, s2), 1.0 / 3.0) * np.exp(2j * np.pi / 3.0 * np.arange(3))
    nonzero = u != 0
    y = np.where(nonzero, u - p / (3.0 * np.where(nonzero, u, 1.0)), 0.0) - a2 / 3.0

    def newton(y):
        for _ in range(3):
            f = ((y + a2) * y + a1) * y + a0
            df = (3 * y + 2 * a2) * y + a1
            y = y - np.where(df != 0, f / np.where(df != 0, df, 1.0), 0.0)
        return y
    y = newton(y)
    scale = np.abs(y) ** 3 + np.abs(a2) * np.abs(y) ** 2 + np.abs(a1) * np.abs(y) + np.abs(a0)
    resid = np.abs(((y + a2) * y + a1) * y + a0) / np.where(scale > 0, scale, 1.0)
    bad = ~np.all(np.isfinite(y), axis=-1) | np.any(resid > 1e-10, axis=-1)
    if np.any(bad):
        comp = np.zeros(c[bad].shape[:-1] + (3, 3), dtype=complex)
        comp[..., 0, :] = -c[bad][..., 1:]
        comp[..., 1, 0] = 1.0
        comp[..., 2, 1] = 1.0
        y[bad] = np.linalg.eigvals(comp)
    return y


def wavenumbers(ring: RingProperties, frequency_hz: np.ndarray,
                k_r: np.ndarray | complex = 0.0, k_c: np.ndarray | complex = 0.0) -> np.ndarray:
    """Wavenumbers of the three waves travelling towards +c, shape ``(n, 3)``, 1/m, ``Im k <= 0``.

    Sorted by increasing ``|k|``.  For a purely real ``k**2 > 0`` (no damping) the
    root with ``Re k > 0`` is returned.
    """
    omega = _omega(np.atleast_1d(frequency_hz))
    k2 = _cubic_roots(dispersion_coefficients(ring, omega, k_r, k_c))
    k = np.sqrt(k2.astype(complex))
    flip = (k.imag > 0) | ((k.imag == 0) & (k.real < 0))
    k = np.where(flip, -k, k)
    order = np.argsort(np.abs(k), axis=-1)
    return np.take_along_axis(k, order, axis=-1)


def wave_ratios(ring: RingProperties, frequency_hz: np.ndarray, k: np.ndarray,
                k_r: np.ndarray | complex = 0.0, k_c: np.ndarray | complex = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(u/w, beta/w)`` of the forward waves ``exp(-i k c)``, each of shape ``k.shape``.

    From the tangential and rotation rows of :func:`ring_matrix` with ``d = -i k``;
    the backward wave ``exp(+i k c)`` has both ratios with the opposite sign
    (cf. Eq. 9 and the diagonal matrix A_p of Eq. 10).
    """
    omega = _omega(np.atleast_1d(frequency_hz))[..., None]
    k_r = np.asarray(k_r)[..., None] if np.ndim(k_r) else k_r
    k_c = np.asarray(k_c)[..., None] if np.ndim(k_c) else k_c
    mat = ring_matrix(ring, omega, -1j * k, k_r, k_c)
    return -mat[..., 1, 0] / mat[..., 1, 1], -mat[..., 2, 0] / mat[..., 2, 2]


def _state_columns(ring: RingProperties, k: np.ndarray, ratio_u: np.ndarray, ratio_b: np.ndarray,
                   sign: int) -> np.ndarray:
    """State vectors (w, u, beta, F, N_d, M) of unit-w waves ``exp(-i sign k c)``, shape ``k.shape[:-1] + (6, 3)``."""
    a = ring.radius_m
    d = -1j * sign * k
    u = sign * ratio_u
    b = sign * ratio_b
    w = np.ones_like(k)
    f = ((ring.shear_n_per_m + ring.tension_n_per_m + ring.cross_twist_n_per_m) * d * w
         - ring.shear_n_per_m * b - ring.tension_n_per_m * u / a)
    nd = ring.axial_n_per_m * (d * u + w / a)
    m = ring.bending_n_m * (d * b + w / a ** 2)
    return np.stack([w, u, b, f, nd, m], axis=-2)


@dataclass(frozen=True)
class RingResponse:
    """Displacements of the closed ring driven at ``theta = 0``.

    Attributes
    ----------
    theta_rad : ndarray, shape (m,)
    w_m, u_m, beta_rad : ndarray, shape (n_freq, m)
        Radial (outwards), circumferential and rotation response per unit
        line force (per N/m of force per metre of belt width: m / (N/m)).
    """

    theta_rad: np.ndarray
    w_m: np.ndarray
    u_m: np.ndarray
    beta_rad: np.ndarray


def ring_forced_response(ring: RingProperties, frequency_hz: np.ndarray, theta_rad: np.ndarray,
                         k_r: np.ndarray | complex = 0.0, k_c: np.ndarray | complex = 0.0,
                         load: str = 'radial', infinite: bool = False) -> RingResponse:
    """Response of the closed ring to a unit line force at ``theta = 0`` by the six-wave method.

    The ring is cut at the drive point, ``0 <= c <= L = 2 pi a``.  Three waves
    leave ``c = 0`` towards +c (amplitudes referenced at c = 0) and three leave
    ``c = L`` towards -c (referenced at c = L), so every exponential is at most
    ``|exp(-i k L)| <= 1`` and nothing overflows.  The six conditions are the
    continuity of (w, u, beta) and the jumps of the resultants at the drive point,
    ``y(0+) - y(L-) = (0, 0, 0, -f_r, -f_t, 0)`` (from ``F' + q_r = 0`` and
    ``N_d' + q_t = 0`` integrated across the line load).

    Parameters
    ----------
    ring : RingProperties
    frequency_hz : ndarray, shape (n,)
    theta_rad : ndarray, shape (m,)
        Observation angles in [0, 2 pi].
    k_r, k_c : complex or ndarray (n,)
        Foundation stiffness per area, N/m^3.
    load : {'radial', 'tangential'}
        Unit line force per metre of width (1 N/m) outwards or towards +c.
    infinite : bool
        If true, drop the waves' return around the ring (``exp(-i k L) -> 0``):
        the infinitely long curved belt, the reference of Section 5.2's
        "infinite belt" behaviour above 300 Hz.
    """
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    theta = np.atleast_1d(np.asarray(theta_rad, dtype=float))
    k_r = np.broadcast_to(np.asarray(k_r, dtype=complex), f.shape)
    k_c = np.broadcast_to(np.asarray(k_c, dtype=complex), f.shape)
    k = wavenumbers(ring, f, k_r, k_c)
    ru, rb = wave_ratios(ring, f, k, k_r, k_c)
    length = 2.0 * np.pi * ring.radius_m
    e_l = np.exp(-1j * k * length)[..., None, :]                     # (n, 1, 3)
    if infinite:
        e_l = np.zeros_like(e_l)
    y_fwd = _state_columns(ring, k, ru, rb, +1)
    y_bwd = _state_columns(ring, k, ru, rb, -1)
    system = np.concatenate([y_fwd * (1.0 - e_l), y_bwd * (e_l - 1.0)], axis=-1)   # (n, 6, 6)
    rhs = np.zeros(f.shape + (6,), dtype=complex)
    rhs[..., 3 if load == 'radial' else 4] = -1.0
    if load not in ('radial', 'tangential'):
        raise ValueError(f"load must be 'radial' or 'tangential', not {load!r}")
    amp = np.linalg.solve(system, rhs[..., None])[..., 0]           # (n, 6)
    c = ring.radius_m * theta                                       # (m,)
    ph_f = np.exp(-1j * k[..., None, :] * c[:, None])                # (n, m, 3)
    ph_b = np.exp(-1j * k[..., None, :] * (length - c)[:, None])
    a_f = amp[..., None, :3]
    a_b = amp[..., None, 3:]
    w = np.sum(a_f * ph_f + a_b * ph_b, axis=-1)
    u = np.sum(ru[..., None, :] * (a_f * ph_f - a_b * ph_b), axis=-1)
    beta = np.sum(rb[..., None, :] * (a_f * ph_f - a_b * ph_b), axis=-1)
    return RingResponse(theta, w, u, beta)


def ring_displacement_response(ring: RingProperties, frequency_hz: np.ndarray, theta_rad: np.ndarray,
                               k_r: np.ndarray | complex = 0.0, k_c: np.ndarray | complex = 0.0,
                               load: str = 'radial') -> tuple[RingResponse, np.ndarray]:
    """Response of the closed ring to a unit imposed line displacement at ``theta = 0``.

    A radial (``w(0) = 1``) or tangential (``u(0) = 1``) line displacement is the
    line force ``f = 1 / G`` with G the driven-direction compliance at the drive
    point (:func:`ring_forced_response`); the other degrees of freedom at the
    drive point are free.

    Returns
    -------
    response : RingResponse
        Displacements per metre of imposed displacement.
    force_n_per_m : ndarray (n,)
        The line force per metre of width needed (the line dynamic stiffness), N/m per m.
    """
    theta = np.atleast_1d(np.asarray(theta_rad, dtype=float))
    r = ring_forced_response(ring, frequency_hz, np.concatenate([[0.0], theta]), k_r, k_c, load)
    g = (r.w_m if load == 'radial' else r.u_m)[:, :1]
    return RingResponse(theta, r.w_m[:, 1:] / g, r.u_m[:, 1:] / g, r.beta_rad[:, 1:] / g), 1.0 / g[:, 0]


def _order_compliance(ring: RingProperties, omega: np.ndarray, n: np.ndarray, k_r, k_c, load: str) -> np.ndarray:
    """Driven-direction compliance ``(L^-1)_jj`` at order n (D = i n / a), shape ``(n_freq, n_orders)``."""
    om = omega[:, None]
    d = 1j * n[None, :] / ring.radius_m
    mat = ring_matrix(ring, om, d, k_r[:, None], k_c[:, None])
    l11, l12, l13 = mat[..., 0, 0], mat[..., 0, 1], mat[..., 0, 2]
    l21, l22 = mat[..., 1, 0], mat[..., 1, 1]
    l31, l33 = mat[..., 2, 0], mat[..., 2, 2]
    det = l11 * l22 * l33 - l12 * l21 * l33 - l13 * l31 * l22
    if load == 'radial':
        return l22 * l33 / det
    return (l11 * l33 - l13 * l31) / det


#: ``B_2j / (2j)!`` for j = 1..8 (Bernoulli numbers B_2 = 1/6, B_4 = -1/30, ..., B_16 = -3617/510).
_BERNOULLI_OVER_FACTORIAL = tuple(b / math.factorial(2 * j) for j, b in enumerate(
    (1 / 6, -1 / 30, 1 / 42, -1 / 30, 5 / 66, -691 / 2730, 7 / 6, -3617 / 510), start=1))


def hurwitz_zeta(s: float, q: float) -> float:
    """Hurwitz zeta ``zeta(s, q) = sum_{k>=0} (q + k)^(-s)`` for real ``s > 1``, ``q > 0``.

    Euler-Maclaurin: the first ``N`` terms summed directly, with ``N`` such that
    ``q + N >= 20``, then the integral ``(q+N)^(1-s)/(s-1)``, the half end term
    and eight Bernoulli corrections ``B_2j/(2j)! s(s+1)...(s+2j-2) (q+N)^(1-s-2j)``.
    The first neglected correction is below ``1e-17`` of the sum for ``s <= 8``
    (the belt's tail uses ``s = 2, 4, 6, 8`` at ``q >= 200``). It equals
    ``scipy.special.zeta(s, q)`` within 1e-15 (``test/test_belt.py``), without
    importing scipy.special (0.2 s of every process that evaluates the belt).
    """
    s = float(s)
    q = float(q)
    if not s > 1.0 or not q > 0.0:
        raise ValueError(f'hurwitz_zeta needs s > 1 and q > 0, got s={s!r}, q={q!r}')
    n_direct = max(0, math.ceil(20.0 - q))
    head = math.fsum((q + k) ** -s for k in range(n_direct))
    x = q + n_direct
    total = x ** (1.0 - s) / (s - 1.0) + 0.5 * x ** -s
    rising = s                                   # s (s+1) ... (s+2j-2)
    for j, coefficient in enumerate(_BERNOULLI_OVER_FACTORIAL, start=1):
        total += coefficient * rising * x ** (1.0 - s - 2 * j)
        rising *= (s + 2 * j - 1) * (s + 2 * j)
    return head + total


def ring_forced_response_fourier(ring: RingProperties, frequency_hz: np.ndarray,
                                 k_r: np.ndarray | complex = 0.0, k_c: np.ndarray | complex = 0.0,
                                 load: str = 'radial', n_max: int = 400, tail: bool = True
                                 ) -> tuple[np.ndarray, np.ndarray]:
    """Driven-direction response at ``theta = 0`` and ``theta = pi`` by a Fourier series over orders n.

    The unit line force ``f delta(c)`` has the Fourier coefficients
    ``q_n = f / (2 pi a)`` for ``exp(i n theta)``; each order solves
    ``L(i n / a) y_n = -q_n e_j`` and the response is ``sum_n y_n exp(i n theta)``.
    The driven-direction compliance is even in n (mirror symmetry), so the sum
    at 0 and pi runs over ``n >= 0``.  The tail ``n > n_max`` is summed in closed
    form from an asymptotic fit ``G(n) = sum_m g_m n^(-2m)``, m = 1..4, to G at
    ``n_max * (1, 1.25, 1.5, 2, 3, 4)`` using ``sum_{n>N} n^(-s)`` (Hurwitz zeta)
    and its alternating version; without it the sum converges as ``1/n_max``.

    Returns
    -------
    at_0, at_pi : ndarray (n_freq,)
        Radial (``load='radial'``) or circumferential displacement per unit line force.
    """
    if load not in ('radial', 'tangential'):
        raise ValueError(f"load must be 'radial' or 'tangential', not {load!r}")
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    omega = _omega(f)
    k_r = np.broadcast_to(np.asarray(k_r, dtype=complex), f.shape)
    k_c = np.broadcast_to(np.asarray(k_c, dtype=complex), f.shape)
    n = np.arange(n_max + 1, dtype=float)
    g = _order_compliance(ring, omega, n, k_r, k_c, load)
    weight = np.where(n == 0, 1.0, 2.0)
    sign = np.where(n % 2 == 0, 1.0, -1.0)
    s0 = np.sum(weight * g, axis=-1)
    spi = np.sum(weight * sign * g, axis=-1)
    if tail:
        nf = n_max * np.array([1.0, 1.25, 1.5, 2.0, 3.0, 4.0])
        gf = _order_compliance(ring, omega, nf, k_r, k_c, load) * nf ** 2
        basis = np.stack([nf ** (-2.0 * m) for m in range(4)], axis=-1)            # (6, 4)
        coef = np.linalg.lstsq(basis, gf.T, rcond=None)[0]                          # (4, n_freq)
        first = n_max + 1
        for m in range(4):
            s = 2.0 * m + 2.0
            plain = hurwitz_zeta(s, first)
            j_even = math.ceil(first / 2)              # even n = 2j >= first
            j_odd = math.ceil((first - 1) / 2)         # odd n = 2j + 1 >= first
            alt = 2.0 ** -s * (hurwitz_zeta(s, j_even) - hurwitz_zeta(s, j_odd + 0.5))
            s0 = s0 + 2.0 * coef[m] * plain
            spi = spi + 2.0 * coef[m] * alt
    q = 1.0 / (2.0 * np.pi * ring.radius_m)
    return -q * s0, -q * spi


# ---------------------------------------------------------------------------
# Side-wall foundation and the whole tyre
# ---------------------------------------------------------------------------

def _sidewall_modules():
    from . import averaging, strip  # the colleague's side-wall model
    return averaging, strip


#: Constants of the continuous dominant-wavenumber rule (:func:`dominant_belt_wavenumber`,
#: docs/belt.md "Dominant belt wavenumber"): score ``s = |Im k|/|Re k| + KX_P_TANGENTIAL T``
#: (``T`` the tangential share ``|u/w|**2/(1 + |u/w|**2)``); ranking temperature ``KX_SIGMA``;
#: a wave counts fully as travelling at ``s <= KX_S_TRAVELLING``, not at all at ``s >= KX_S_NONE``.
KX_P_TANGENTIAL = 0.3
KX_SIGMA = 0.02
KX_S_TRAVELLING = 0.5
KX_S_NONE = 1.0


def _smooth_step(x: np.ndarray) -> np.ndarray:
    """C-infinity step: 0 for ``x <= 0``, 1 for ``x >= 1``, ``e(x)/(e(x) + e(1-x))`` between, ``e(x) = exp(-1/x)``."""
    x = np.clip(x, 0.0, 1.0)
    with np.errstate(divide='ignore', over='ignore'):
        a = np.where(x > 0, np.exp(-1.0 / np.where(x > 0, x, 1.0)), 0.0)
        b = np.where(x < 1, np.exp(-1.0 / np.where(x < 1, 1.0 - x, 1.0)), 0.0)
    return a / (a + b)


def dominant_belt_wavenumber(ring: RingProperties, frequency_hz: np.ndarray,
                             k_r: np.ndarray | complex = 0.0, k_c: np.ndarray | complex = 0.0) -> np.ndarray:
    """Real wavenumber k_x (1/m) of the dominant travelling transverse belt wave (Section 3.3), shape (n,).

    Section 3.3: "the belt wavenumber k_x is the dominant travelling transverse
    wave of the belt", selected from the dispersion curve of the belt on its
    side-wall foundation (Part 1), and no travelling wave below the belt's
    cut-on, so that "the static stiffness does not involve travelling waves".
    "Travelling" and "transverse" are graded properties of each forward root
    ``k_j`` (``|u/w|`` from :func:`wave_ratios`):

    * the decay per radian of phase ``q_j = |Im k_j| / |Re k_j|`` (0 for a free
      wave; the amplitude left after one wavelength is ``exp(-2 pi q_j)``);
    * the tangential share of the displacement ``T_j = |u/w|**2 / (1 + |u/w|**2)``.

    The score ``s_j = q_j + p T_j`` (``p = KX_P_TANGENTIAL``) orders the roots
    (lower: more propagating and more radial).  The rule is the soft-min
    (Boltzmann-weighted) choice of the lowest score, times how far the chosen
    wave travels::

        k_x = sum_j pi_j g(s_j) |Re k_j|,   pi_j = exp(-s_j/sigma) / sum_i exp(-s_i/sigma)

    with ``sigma = KX_SIGMA`` and ``g`` a C-infinity step of the score: 1 at
    ``s <= KX_S_TRAVELLING`` (travels over more than about two wavelengths
    per e-fold of decay), 0 at ``s >= KX_S_NONE`` (``|Im k| >= |Re k|`` for a
    radial wave: the old travelling threshold).  Hence k_x is exactly 0 where
    no root travels (below the belt cut-on, about 50 Hz), rises smoothly
    through the cut-on, and is a smooth function of frequency and of every tyre
    parameter, symmetric in the three roots (independent of their sorting), a
    pure function of (tyre, f) (no frequency grid, no root tracking).  As
    ``sigma -> 0`` and the two thresholds meet, it is the discrete choice used
    before, which jumped.

    Why these constants (docs/belt.md, measured): ``KX_S_NONE = 1`` keeps the
    complex near-field pairs (``k`` and ``-conj(k)``, ``q`` = 1.00-1.10 for the
    Table 1 tyre up to 110 Hz, 2.4 for the default tyre) out: the old rule's
    ``q < 1`` took such a pair for 0.045 Hz near 107.7 Hz (k_x 4.3 -> 11.36 -> 4.3).
    ``p = 0.3`` ranks a transverse wave above a circumferential one of similar
    ``q`` (385 Hz, 584 Hz and 2 kHz for the default tyre) but still accepts the
    mixed n = 1 wave above the cut-on, where it is the only travelling one.
    ``sigma = 0.02`` blends two waves only where their scores are within a few
    hundredths.
    """
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    k = wavenumbers(ring, f, k_r, k_c)
    ru, _ = wave_ratios(ring, f, k, k_r, k_c)
    q = np.abs(k.imag) / np.maximum(np.abs(k.real), 1e-300)
    u2 = np.abs(ru) ** 2
    tangential = np.where(np.isfinite(u2), u2 / (1.0 + np.where(np.isfinite(u2), u2, 0.0)), 1.0)
    score = q + KX_P_TANGENTIAL * tangential
    rank = np.exp(-(score - np.min(score, axis=-1, keepdims=True)) / KX_SIGMA)
    rank = rank / np.sum(rank, axis=-1, keepdims=True)
    travels = _smooth_step((KX_S_NONE - score) / (KX_S_NONE - KX_S_TRAVELLING))
    return np.sum(rank * travels * np.abs(k.real), axis=-1)


@dataclass(frozen=True)
class BeltFoundation:
    """Side-wall stiffnesses seen by the belt and by the hub, per length of belt, N/m^2, shape (n,).

    Attributes
    ----------
    radial_input, circumferential_input :
        K_r, K_c at the belt (input stiffness of one side-wall); the belt sees
        ``k_r = 2 K_r / b`` and ``k_c = 2 K_c / b``.
    radial_transfer, circumferential_transfer :
        Stiffness carrying force to the hub (transfer stiffness, signed as the
        force delivered to the hub per belt displacement), model chosen by
        ``coupling.hub_sidewall_stiffness``.
    belt_wavenumber_per_m :
        The dominant belt wavenumber k_x used for the Section 3.3 modification.
    """

    radial_input: np.ndarray
    circumferential_input: np.ndarray
    radial_transfer: np.ndarray
    circumferential_transfer: np.ndarray
    belt_wavenumber_per_m: np.ndarray

    def per_area(self, width_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Return the belt foundation ``(2 K_r / b, 2 K_c / b)``, N/m^3."""
        return 2.0 * self.radial_input / width_m, 2.0 * self.circumferential_input / width_m


def _sidewall_pair(sw: SidewallParameters, f: np.ndarray, model: str, k_x: np.ndarray, free_wavenumbers=None):
    """Radial (vertical [0, 0]) input/hub and circumferential input/hub stiffness, N/m^2, each (n,).

    Hub sign: :mod:`.sidewall` returns ``F_y2``, the force on the side-wall at the
    hub, which is opposite to the belt displacement statically; the force
    delivered *to the hub* is ``-K_T[0, 0]``.  The strip's ``K_T`` of Eq. (48b) is
    already the force delivered to the fixed edge (``S_s / l_s`` statically).
    Both hub stiffnesses are therefore positive-real in the static limit (tested).
    ``free_wavenumbers``: the side-wall roots of Eq. (2) at ``f`` if already computed (not recomputed).
    """
    averaging, strip = _sidewall_modules()
    kx = None if model == 'plain' else k_x
    k_in, k_tr = averaging.vertical_sidewall_stiffness(sw, f, model=model, belt_wavenumber_per_m=kx,
                                                       free_wavenumbers=free_wavenumbers)
    k_c_in, k_c_tr = strip.sidewall_circumferential_stiffness(sw, f, belt_wavenumber_per_m=0.0 if kx is None else kx)
    return k_in, -k_tr, np.asarray(k_c_in), np.asarray(k_c_tr)


def belt_foundation(tyre: TyreParameters, frequency_hz: np.ndarray) -> BeltFoundation:
    """Side-wall stiffness acting on the belt and carrying force to the hub, for ``tyre``.

    The Section 3.3 modification needs the belt wavenumber, which depends on the
    foundation: the dominant wavenumber is taken from the ring on the *plain*
    side-wall foundation (one fixed-point step; the modification leaves the
    static and low-frequency stiffness unchanged, Section 3.3, so the step is
    consistent where the foundation matters most).  The radial stiffnesses are
    the vertical entries [0, 0] of the side-wall matrices; the transfer
    stiffness (sign: force delivered to the hub) is used for the hub
    (docs/reconstruction_choices.md).  The circumferential stiffness K_c is the
    edge-sheared strip of Section 3 (:func:`.strip.sidewall_circumferential_stiffness`),
    with the same belt wavenumber unless the model is ``plain``.
    """
    f = np.maximum(np.atleast_1d(np.asarray(frequency_hz, dtype=float)), STATIC_FREQUENCY_HZ)
    sw = tyre.sidewall
    ring = ring_properties(tyre.belt, sw)
    b = tyre.belt.width_m
    zero = np.zeros_like(f)
    k_free = _sidewall_modules()[1].sidewall_wavenumbers(sw, f)     # roots of Eq. (2), once for every model
    plain = _sidewall_pair(sw, f, 'plain', zero, k_free)
    k_x = dominant_belt_wavenumber(ring, f, 2 * plain[0] / b, 2 * plain[2] / b)
    results = {'plain': plain}
    for model in (tyre.coupling.belt_sidewall_stiffness, tyre.coupling.hub_sidewall_stiffness):
        if model not in results:
            results[model] = _sidewall_pair(sw, f, model, k_x, k_free)
    on_belt = results[tyre.coupling.belt_sidewall_stiffness]
    on_hub = results[tyre.coupling.hub_sidewall_stiffness]
    return BeltFoundation(on_belt[0], on_belt[2], on_hub[1], on_hub[3], k_x)


@dataclass(frozen=True)
class BeltLineMobilities:
    """Line mobilities of Section 5.2 (Figs. 15-17), m^2/(N s), shape (n,).

    ``v / f`` with f the line force per metre of belt width (N/m) and v the
    velocity (m/s) of the belt centre line in the direction of the force (radial
    outwards, tangential towards +c); the transfer is the radial velocity at
    ``theta = pi`` (radially outwards there).
    """

    frequency_hz: np.ndarray
    radial_input: np.ndarray
    radial_transfer_180deg: np.ndarray
    tangential_input: np.ndarray


def belt_line_mobilities(tyre: TyreParameters, frequency_hz: np.ndarray,
                         foundation: BeltFoundation | None = None) -> BeltLineMobilities:
    """Radial input, radial transfer to 180 deg and tangential input line mobility of the unloaded tyre."""
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    if foundation is None:
        foundation = belt_foundation(tyre, f)
    ring = ring_properties(tyre.belt, tyre.sidewall)
    k_r, k_c = foundation.per_area(tyre.belt.width_m)
    iw = 1j * 2.0 * np.pi * f
    rad = ring_forced_response(ring, f, np.array([0.0, np.pi]), k_r, k_c, 'radial')
    tan = ring_forced_response(ring, f, np.array([0.0]), k_r, k_c, 'tangential')
    return BeltLineMobilities(f, iw * rad.w_m[:, 0], iw * rad.w_m[:, 1], iw * tan.u_m[:, 0])


@dataclass(frozen=True)
class FreeBeltWaves:
    """The six waves on the free belt of a loaded tyre, per unit radial edge displacement.

    The free belt runs from the contact edge ``theta_ct`` (c = 0) to
    ``2 pi - theta_ct`` (c = l_b = 2 a (pi - theta_ct)).  Both edges move radially
    *outwards* by 1 m; u = 0 there and either beta = 0 (clamped) or M = 0
    (pinned).  Forward waves ``exp(-i k c)`` are referenced at c = 0, backward
    waves ``exp(-i k (l_b - c))`` at c = l_b (Eq. 51 with alpha_pb).

    Attributes
    ----------
    k : ndarray (n, 3)
        Forward wavenumbers, 1/m.
    forward, backward : ndarray (n, 3)
        Radial amplitudes of the forward and backward waves, m per m.
    ratio_u : ndarray (n, 3)
        u/w of the forward waves (the backward waves have -ratio_u).
    length_m : float
        l_b.
    """

    k: np.ndarray
    forward: np.ndarray
    backward: np.ndarray
    ratio_u: np.ndarray
    length_m: float


def free_belt_waves(ring: RingProperties, frequency_hz: np.ndarray, k_r, k_c, contact_half_angle_rad: float,
                    edge_condition: str = 'clamped') -> FreeBeltWaves:
    """Solve the free belt between the contact edges for a unit outward edge displacement (six-wave method)."""
    if edge_condition not in ('clamped', 'pinned'):
        raise ValueError(f"edge_condition must be 'clamped' or 'pinned', not {edge_condition!r}")
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    k_r = np.broadcast_to(np.asarray(k_r, dtype=complex), f.shape)
    k_c = np.broadcast_to(np.asarray(k_c, dtype=complex), f.shape)
    k = wavenumbers(ring, f, k_r, k_c)
    ru, rb = wave_ratios(ring, f, k, k_r, k_c)
    length = 2.0 * ring.radius_m * (np.pi - contact_half_angle_rad)
    e_l = np.exp(-1j * k * length)[..., None, :]
    y_fwd = _state_columns(ring, k, ru, rb, +1)
    y_bwd = _state_columns(ring, k, ru, rb, -1)
    rows = [0, 1, 2 if edge_condition == 'clamped' else 5]          # w, u, beta or M
    at0 = np.concatenate([y_fwd[..., rows, :], y_bwd[..., rows, :] * e_l], axis=-1)
    atl = np.concatenate([y_fwd[..., rows, :] * e_l, y_bwd[..., rows, :]], axis=-1)
    system = np.concatenate([at0, atl], axis=-2)
    rhs = np.zeros(f.shape + (6, 1), dtype=complex)
    rhs[..., 0, 0] = 1.0
    rhs[..., 3, 0] = 1.0
    amp = np.linalg.solve(system, rhs)[..., 0]
    return FreeBeltWaves(k, amp[..., :3], amp[..., 3:], ru, length)


# ---------------------------------------------------------------------------
# Point mobilities with cross-belt modes (Section 5.3, Figs. 18-19): an approximation
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class BeltPointMobilities:
    """Radial point mobilities of the unloaded tyre, m/(N s), shape (n,) (approximate model).

    Attributes
    ----------
    input, transfer_180deg :
        Radial velocity per radial point force (N) at ``theta = 0`` and ``theta = pi``,
        both at the cross-belt position ``z`` of the force.
    cut_on_hz :
        Rough cut-on estimate of each cross-belt mode m = 0..m_max, Hz: the
        breathing (n = 0, k = 0) frequency of mode m with the side-wall stiffness
        at the first frequency of the grid.
    """

    frequency_hz: np.ndarray
    input: np.ndarray
    transfer_180deg: np.ndarray
    cut_on_hz: np.ndarray


def belt_point_mobilities(tyre: TyreParameters, frequency_hz: np.ndarray, m_max: int = 7,
                          offset_fraction: float = 0.1, foundation: BeltFoundation | None = None
                          ) -> BeltPointMobilities:
    """Radial point input and 180 deg transfer mobility with cross-belt modes m <= m_max (Section 5.3).

    **An approximation of ours**: Part 1's cross-belt model is not available,
    and the paper calls its own mode shapes simple and their cut-on frequencies
    inaccurate.  Across the width ``-b/2 <= z <= b/2`` the radial motion is
    expanded in the free-edge modes ``phi_0 = 1``, ``phi_m = sqrt(2) cos(m pi (z + b/2)/b)``
    (``(1/b) int phi_m**2 dz = 1``), each uncoupled from the others.  Mode m is
    the ring of :func:`ring_forced_response` with, added to the radial equation,

    * cross-belt tension and Timoshenko-corrected bending
      ``N_z k_m**2 + B_z k_m**4 / (1 + B_z k_m**2 / S_z)``, ``k_m = m pi / b``,
      ``N_z = P a_s`` (Table 3), ``S_z = G_z t``;
    * the plate coupling ``2 H k_m**2 w''`` with ``H = sqrt(B_c B_z)``;
    * the side-wall foundation at the two edges projected on the mode:
      ``sum_edges K_r phi_m(+-b/2)**2 / b``, i.e. ``2 K_r / b`` for m = 0 and
      ``4 K_r / b`` for m >= 1 (off-diagonal edge coupling neglected);
      circumferential likewise.

    The force and the response are at ``z = offset_fraction * b`` from the centre
    line (the paper: b/10, so that all modes are excited).  The point mobility is
    ``sum_m phi_m(z)**2 / b * Y_m`` with ``Y_m`` the line mobility of mode m.
    The in-plane cross shear of the belt (no parameter in Table 3) is neglected.
    """
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    if foundation is None:
        foundation = belt_foundation(tyre, f)
    bt, sw = tyre.belt, tyre.sidewall
    b = bt.width_m
    ring0 = ring_properties(bt, sw)
    eta_bs = 1 + 1j * bt.loss_factor_bending_shear
    b_z = bt.bending_stiffness_transverse_n_m * eta_bs
    s_z = bt.shear_modulus_transverse_pa * bt.thickness_m * eta_bs
    n_z = sw.pressure_pa * sw.radius_m * (1 + 1j * bt.loss_factor_tension)        # Table 3: N_z = P l_s/(2 theta_s)
    h_twist = np.sqrt(bt.bending_stiffness_circumferential_n_m * bt.bending_stiffness_transverse_n_m) * eta_bs
    z = offset_fraction * b
    iw = 1j * 2.0 * np.pi * f
    y_in = np.zeros(f.shape, dtype=complex)
    y_tr = np.zeros(f.shape, dtype=complex)
    cut_on = []
    for m in range(m_max + 1):                      # a handful of cross-belt modes (loop allowed)
        km = m * np.pi / b
        phi2 = 1.0 if m == 0 else 2.0 * np.cos(m * np.pi * (z + b / 2) / b) ** 2
        edge = 1.0 if m == 0 else 2.0
        extra = n_z * km ** 2 + b_z * km ** 4 / (1 + b_z * km ** 2 / s_z)
        ring = dataclasses.replace(ring0, cross_twist_n_per_m=2.0 * h_twist * km ** 2)
        k_r = edge * 2.0 * foundation.radial_input / b + extra
        k_c = edge * 2.0 * foundation.circumferential_input / b
        r = ring_forced_response(ring, f, np.array([0.0, np.pi]), k_r, k_c, 'radial')
        y_in = y_in + phi2 / b * iw * r.w_m[:, 0]
        y_tr = y_tr + phi2 / b * iw * r.w_m[:, 1]
        # k = 0 breathing frequency of mode m (static foundation): mu w**2 = A/a**2 - P/a + k_r
        k_static = (edge * 2.0 * foundation.radial_input[0] / b + extra).real
        om2 = (ring0.axial_n_per_m.real / ring0.radius_m ** 2 - ring0.pressure_pa / ring0.radius_m
               + k_static) / ring0.mass_per_area_kg_per_m2
        cut_on.append(np.sqrt(max(om2, 0.0)) / (2 * np.pi))
    return BeltPointMobilities(f, y_in, y_tr, np.array(cut_on))
