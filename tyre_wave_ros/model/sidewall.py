"""Dynamic stiffness of a curved side-wall driven at the belt (paper Section 2, Eqs. 13-34).

The side-wall is an arc of length ``l_s`` and radius ``a_s`` (Eq. 1) between
the belt (``s = 0``) and the hub (``s = l_s``).  A vertical ``w_y1`` or
horizontal ``u_z1`` displacement at the belt drives three pairs of waves
(Eq. 2, :mod:`.wave_equation`); six boundary conditions give their amplitudes
and the forces at both ends give the input and transfer dynamic stiffness
per unit length of belt, N/m^2.

Conventions
-----------
``exp(+i omega t)``; a wave towards ``+s`` is ``exp(-i k s)`` with
``Im k < 0``.  Losses are complex moduli ``X (1 + i eta)``: shear
``S_s (1 + i eta_shear)``, bending ``B_s (1 + i eta_bending)``, axial
``A_s (1 + i eta_axial)``, tension ``N_s (1 + i eta_tension)``; the pressure
term ``P a_s`` is real.  A passive input stiffness has ``Im K >= 0``.
Matrix index 0 is vertical (``y``), 1 horizontal (``z``);
``K[..., i, j]`` is the force in direction ``i`` per unit displacement in
direction ``j``.

Corrections to the transcribed equations (derivations in ``docs/sidewall.md``)
-------------------------------------------------------------------------------
* Eq. (30) prints ``N = -A_s I^T (D_p A_p + I_0/a_s) L w``; Eq. (29) gives
  ``+A_s``.  Eq. (32) prints ``+i k_p`` in the force of the ``a`` wave; with
  ``D_p = diag(-i k_1, +i k_1, ...)`` Eq. (28) gives ``-i k_p``.  With the
  printed signs the static stiffness is complex at zero damping; with the
  corrected ones it is real (tested).
* Sections 2.5.2/2.5.3: ``w_1 = 1, u_1 = 0`` is read in the Cartesian input
  frame: ``(w_y1, u_z1) = (1, 0)`` (vertical) or ``(0, 1)`` (horizontal),
  transformed to ``(w_1, u_1)`` by ``Phi_1`` of Eq. (13).
* Section 2.4.5 "w_1 is zero" means ``w(l_s) = 0``.
* Each wave is referenced to the end it starts from (Eq. 4 already does so
  for the ``b`` waves), so no exponential exceeds 1 in modulus.
* At 0 Hz the roots 2a/2b coincide at ``k = 0`` and the wave basis is
  degenerate; the exact static limit is computed from the same ODE system by
  matrix exponentials (:func:`state_space_stiffness_matrices`).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from .parameters import SidewallParameters
from .wave_equation import (
    amplitude_ratio_u_w,
    bending_slope_ratio,
    normalised_constants,
    solve_wavenumbers,
)

__all__ = [
    'SidewallConditioningWarning',
    'SidewallModuli',
    'SidewallSingularError',
    'SidewallStiffness',
    'sidewall_moduli',
    'sidewall_stiffness_matrices',
    'sidewall_wavenumbers',
    'state_space_matrix',
    'state_space_stiffness_matrices',
]

#: Reciprocal 1-norm condition number of the row-equilibrated 6x6 boundary matrix below which
#: the system is treated as singular (an error): fewer than ~3 significant digits would remain.
SINGULAR_RCOND = 1e-13
#: Reciprocal condition number below which a :class:`SidewallConditioningWarning` is issued
#: (fewer than ~8 significant digits). Table 1 and 2 side-walls stay above it over 0.1 Hz-10 kHz.
WARN_RCOND = 1e-8


#: Largest block matrix of the state-space fallback, bytes (it grows as (6 n_sub)^2 per frequency, and
#: n_sub with frequency): beyond it the fallback is refused rather than exhausting memory.
STATE_SPACE_MAX_BYTES = 256 * 1024 * 1024


class SidewallSingularError(np.linalg.LinAlgError):
    """The side-wall boundary problem is singular at some frequency (e.g. coincident wavenumbers)."""


class SidewallConditioningWarning(RuntimeWarning):
    """The side-wall boundary problem is ill-conditioned: results have few significant digits."""


@dataclass(frozen=True)
class SidewallStiffness:
    """Side-wall dynamic stiffness per unit length of belt.

    Attributes
    ----------
    frequency_hz:
        Shape ``(n_freq,)``, Hz.
    input_n_per_m2:
        ``K_in[n, i, j]``: force per length at the belt end in direction ``i`` per unit belt
        displacement in direction ``j``; 0 = vertical ``y``, 1 = horizontal ``z``.
        Shape ``(n_freq, 2, 2)``, complex, N/m^2.
    transfer_n_per_m2:
        ``K_T[n, i, j]``: force per length at the hub (Eqs. 15, 34), same layout.
    """

    frequency_hz: np.ndarray
    input_n_per_m2: np.ndarray
    transfer_n_per_m2: np.ndarray

    @property
    def vertical_input(self) -> np.ndarray:
        """Vertical input stiffness ``F_y1 / w_y1``, shape ``(n_freq,)``, N/m^2."""
        return self.input_n_per_m2[:, 0, 0]

    @property
    def vertical_transfer(self) -> np.ndarray:
        """Vertical transfer stiffness ``F_y2 / w_y1``, shape ``(n_freq,)``, N/m^2."""
        return self.transfer_n_per_m2[:, 0, 0]

    @property
    def horizontal_input(self) -> np.ndarray:
        """Horizontal input stiffness ``F_z1 / u_z1``, shape ``(n_freq,)``, N/m^2."""
        return self.input_n_per_m2[:, 1, 1]

    @property
    def horizontal_transfer(self) -> np.ndarray:
        """Horizontal transfer stiffness ``F_z2 / u_z1``, shape ``(n_freq,)``, N/m^2."""
        return self.transfer_n_per_m2[:, 1, 1]


@dataclass(frozen=True)
class SidewallModuli:
    """Complex moduli and geometry of a side-wall (lossy values, SI units)."""

    radius_m: float
    length_m: float
    shear: complex          # S_s (1 + i eta_shear), N/m
    bending: complex        # B_s (1 + i eta_bending), N m
    axial: complex          # A_s (1 + i eta_axial), N/m
    tension: complex        # N_s (1 + i eta_tension), N/m
    pressure_radius: float  # P a_s, N/m
    mass_per_area: float    # mu_s, kg/m^2
    rotational_inertia: float  # I_s = mu_s t_s^2/12, kg
    contact_angle_rad: float   # phi_1
    hub_angle_rad: float       # phi_2
    belt_end_condition: str
    belt_end_rotational_stiffness: float
    hub_end_condition: str
    hub_end_rotational_stiffness: float


def sidewall_moduli(sw: SidewallParameters, length_m: float | None = None) -> SidewallModuli:
    """Return the complex moduli of ``sw`` (loss factors from the schema).

    ``length_m`` overrides the arc length in the boundary problem only (radius,
    angles and wavenumbers unchanged); used by the width-fluctuation average.
    """
    return SidewallModuli(
        radius_m=sw.radius_m,
        length_m=sw.length_m if length_m is None else float(length_m),
        shear=sw.shear_stiffness_n_per_m * (1 + 1j * sw.loss_factor_shear),
        bending=sw.bending_stiffness_n_m * (1 + 1j * sw.loss_factor_bending),
        axial=sw.axial_stiffness_n_per_m * (1 + 1j * sw.loss_factor_axial),
        tension=sw.tension_n_per_m * (1 + 1j * sw.loss_factor_tension),
        pressure_radius=sw.pressure_pa * sw.radius_m,
        mass_per_area=sw.mass_per_area_kg_per_m2,
        rotational_inertia=sw.rotational_inertia_kg,
        contact_angle_rad=sw.contact_angle_rad,
        hub_angle_rad=sw.hub_angle_rad,
        belt_end_condition=sw.belt_end_condition,
        belt_end_rotational_stiffness=sw.belt_end_rotational_stiffness_n_per_rad,
        hub_end_condition=sw.hub_end_condition,
        hub_end_rotational_stiffness=sw.hub_end_rotational_stiffness_n_per_rad,
    )


def _omega(frequency_hz) -> tuple[np.ndarray, np.ndarray]:
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    if f.ndim != 1 or np.any(~np.isfinite(f)) or np.any(f < 0):
        raise ValueError('frequency_hz must be a 1-D array of finite frequencies >= 0 Hz')
    return f, 2.0 * np.pi * f


def _constants(m: SidewallModuli, omega: np.ndarray):
    return normalised_constants(m.radius_m, m.shear, m.tension, m.pressure_radius, m.axial, m.bending,
                                m.mass_per_area, m.rotational_inertia, omega)


def sidewall_wavenumbers(sw: SidewallParameters, frequency_hz) -> np.ndarray:
    """Return the side-wall's three wavenumbers towards the hub, shape ``(n_freq, 3)``, 1/m.

    Columns are the paper's roots 1 (bulging/tension wave), 2 (longitudinal) and
    3 (rotational), Section 2.2; see :func:`.wave_equation.order_roots`.
    """
    _, omega = _omega(frequency_hz)
    m = sidewall_moduli(sw)
    return solve_wavenumbers(m.radius_m, m.shear, m.tension, m.pressure_radius, m.axial, m.bending,
                             m.mass_per_area, m.rotational_inertia, omega)


def _transforms(m: SidewallModuli) -> tuple[np.ndarray, np.ndarray]:
    c1, s1 = math.cos(m.contact_angle_rad), math.sin(m.contact_angle_rad)
    c2, s2 = math.cos(m.hub_angle_rad), math.sin(m.hub_angle_rad)
    phi1 = np.array([[-c1, s1], [s1, c1]])                                     # Eq. (13), Phi_1 = Phi_1^-1
    phi2 = np.array([[c2, s2], [s2, -c2]])                                     # Eq. (15)
    return phi1, phi2


def _rotation_row(condition: str, spring: float, bending: complex, beta, dbeta, end: str):
    """Row of the rotational boundary condition from the ``beta`` and ``beta'`` rows.

    The paper's moment at the ends is ``M = B_s beta'`` (Eq. 18).  An elastic
    rotational spring ``k`` (N/rad per width) gives ``B beta'(0) = k beta(0)``
    at the belt end and ``B beta'(l_s) = -k beta(l_s)`` at the hub end
    (both from the boundary terms of the strain energy, so the spring is passive).
    """
    if end == 'belt':
        if condition == 'free':
            return dbeta                                                      # Eq. (18): beta'(0) = 0
        if condition == 'clamped':
            return beta
        if condition == 'elastic':
            return bending * dbeta - spring * beta
    else:
        if condition == 'clamped':
            return beta                                                       # Eq. (19): beta(l_s) = 0
        if condition == 'pinned':
            return dbeta
        if condition == 'elastic':
            return bending * dbeta + spring * beta
    raise ValueError(f'unknown {end}-end rotational condition {condition!r}')


def _wave_matrices(m: SidewallModuli, omega: np.ndarray, k: np.ndarray, k_ratio: np.ndarray | None = None):
    """Build the boundary matrix (n,6,6) and the Cartesian end-force matrix (n,4,6) of the wave solution.

    Column order ``[1a, 1b, 2a, 2b, 3a, 3b]`` (Eq. 3); force rows ``(F_y1, F_z1, F_y2, F_z2)``.  Wave ``pa`` is
    ``exp(-i k_p s)``, wave ``pb`` is ``exp(-i k_p (l_s - s))`` (Eq. 4 with
    ``alpha_p``), so both have modulus <= 1 on the side-wall.
    """
    n = k.shape[0]
    a, ls = m.radius_m, m.length_m
    const = _constants(m, omega)
    kr = k if k_ratio is None else k_ratio
    amp = amplitude_ratio_u_w(kr, a, const.zl2)                              # Eq. (9), (n,3)
    e = bending_slope_ratio(kr, a, const.r_bar, const.zs2)                     # Eq. (11), (n,3)
    alpha = np.exp(-1j * k * ls)                                               # Eq. (4): alpha_p
    # Per wave pair: a waves (columns 0, 2, 4) have D = -i k, u/w = A_p, L(0) = 1, L(l_s) = alpha;
    # b waves (columns 1, 3, 5) have D = +i k, u/w = -A_p, L(0) = alpha, L(l_s) = 1 (Eqs. 4, 7, 10, 12).
    d_a = -1j * k
    bmat = np.empty((n, 6, 6), dtype=complex)

    def put(mat, row, x_a, x_b):
        mat[:, row, 0::2] = x_a
        mat[:, row, 1::2] = x_b

    beta_a, beta_b = e * d_a, -e * d_a                                         # beta = E dw/ds, Eq. (11)
    dbeta = e * d_a * d_a                                                      # beta', the same for a and b
    put(bmat, 0, 1.0, alpha)                                                   # Eq. (16): w(0)
    put(bmat, 1, amp, -amp * alpha)                                            # Eq. (17): u(0)
    put(bmat, 2, _rotation_row(m.belt_end_condition, m.belt_end_rotational_stiffness, m.bending, beta_a, dbeta,
                               'belt'),
        _rotation_row(m.belt_end_condition, m.belt_end_rotational_stiffness, m.bending, beta_b, dbeta,
                      'belt') * alpha)                                         # Eq. (18)
    put(bmat, 3, _rotation_row(m.hub_end_condition, m.hub_end_rotational_stiffness, m.bending, beta_a, dbeta,
                               'hub') * alpha,
        _rotation_row(m.hub_end_condition, m.hub_end_rotational_stiffness, m.bending, beta_b, dbeta,
                      'hub'))                                                  # Eqs. (19)-(20)
    put(bmat, 4, alpha, 1.0)                                                   # Eq. (21): w(l_s) = 0
    put(bmat, 5, amp * alpha, -amp)                                            # Eq. (22): u(l_s) = 0
    # Forces per width, Eqs. (28) and (29) (corrected signs, see module docstring):
    #   F = (S (1 - E_p) + N_s) dw/ds - (N_s / a_s) u,   N = A_s (du/ds + w / a_s)
    f_a = (m.shear * (1.0 - e) + m.tension) * d_a - (m.tension / a) * amp     # Eq. (28), K_pa row 1 (Eq. 32)
    n_a = m.axial * (d_a * amp + 1.0 / a)                                      # Eq. (29), K_pa row 2 (Eq. 32)
    f_b, n_b = -f_a, n_a                                                       # K_pb: D and A_p both change sign
    # End forces in the Cartesian frame: rows (F_y1, F_z1) = -Phi_1 K_p L_ps(0) and
    # (F_y2, F_z2) = Phi_2 K_p L_ps(l_s), Eqs. (33)-(34), folded here so one product gives both.
    phi1, phi2 = _transforms(m)
    g = np.empty((n, 4, 6), dtype=complex)
    for i in range(2):
        put(g, i, -(phi1[i, 0] * f_a + phi1[i, 1] * n_a),
            -(phi1[i, 0] * f_b + phi1[i, 1] * n_b) * alpha)                    # Eqs. (14), (33)
        put(g, 2 + i, (phi2[i, 0] * f_a + phi2[i, 1] * n_a) * alpha,
            phi2[i, 0] * f_b + phi2[i, 1] * n_b)                               # Eqs. (15), (34)
    return bmat, g


#: Fixed +-1 probe vector for the estimate of ||B^-1||_1 (solved together with the right-hand sides).
_PROBE = np.array([1, -1, 1, -1, -1, 1], dtype=complex)


def _solve_guarded(bmat: np.ndarray, rhs: np.ndarray, frequency_hz: np.ndarray,
                   warn: bool = True, fallback: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Solve ``bmat x = rhs`` after row equilibration, with a condition-number guard.

    Rows are scaled to a largest entry of 1 (``|Re| + |Im|``), so ``||B||_1 <= 6``.
    The reciprocal condition number is estimated as
    ``1 / (6 ||B^-1 v||_1 / ||v||_1)`` with a fixed ``+-1`` probe ``v`` solved in
    the same call (in the spirit of LAPACK's ``gecon``: an estimate, exact to
    a modest factor for the near-singular cases that matter, e.g. coincident roots).

    Returns the solution and the estimate per frequency.  Raises
    :class:`SidewallSingularError` below :data:`SINGULAR_RCOND` unless ``fallback`` (the caller
    replaces those frequencies, whose rcond it gets back); warns below :data:`WARN_RCOND` if ``warn``.
    """
    mag = np.abs(bmat.real) + np.abs(bmat.imag)
    scale = mag[:, :, 0].copy()
    for j in range(1, 6):                          # max over the 6 columns (faster than .max(axis=2))
        np.maximum(scale, mag[:, :, j], out=scale)
    bad_rows = ~(np.isfinite(scale) & (scale > 0))
    if bad_rows.any():
        i = int(np.argmax(bad_rows.any(axis=1)))
        raise SidewallSingularError(
            f'side-wall boundary matrix has a zero or non-finite row at {frequency_hz[i]:g} Hz '
            '(check the wavenumbers and parameters)')
    inv_scale = 1.0 / scale[:, :, None]
    bs = bmat * inv_scale
    n_rhs = rhs.shape[2]
    full = np.empty(rhs.shape[:2] + (n_rhs + 1,), dtype=complex)
    full[:, :, :n_rhs] = rhs * inv_scale
    full[:, :, n_rhs] = _PROBE
    try:
        x = np.linalg.solve(bs, full)
    except np.linalg.LinAlgError:
        sv = np.linalg.svd(bs, compute_uv=False)
        ratio = sv[:, -1] / sv[:, 0]
        bad = ratio < SINGULAR_RCOND
        i = int(np.argmax(bad)) if bad.any() else int(np.argmin(ratio))   # first singular frequency
        raise SidewallSingularError(
            f'side-wall boundary matrix (Eq. 23) is singular at {frequency_hz[i]:g} Hz '
            '(coincident wavenumbers?)') from None
    probe = x[:, :, n_rhs]
    inv_norm = np.sum(np.abs(probe.real) + np.abs(probe.imag), axis=1) / 6.0
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        rcond = 1.0 / (6.0 * inv_norm)
    rcond = np.where(np.isfinite(rcond), rcond, 0.0)
    if not fallback and np.any(rcond < SINGULAR_RCOND):
        i = int(np.argmax(rcond < SINGULAR_RCOND))
        raise SidewallSingularError(
            f'side-wall boundary matrix (Eq. 23) is numerically singular at {frequency_hz[i]:g} Hz: '
            f'reciprocal condition number {rcond[i]:.3g} < {SINGULAR_RCOND:g} (coincident wavenumbers?)')
    if warn and np.any(rcond < WARN_RCOND):
        i = int(np.argmin(rcond))
        warnings.warn(f'side-wall boundary matrix ill-conditioned at {frequency_hz[i]:g} Hz '
                      f'(reciprocal condition number {rcond[i]:.3g})', SidewallConditioningWarning,
                      stacklevel=4)
    return x[:, :, :n_rhs], rcond


def _wave_stiffness(m: SidewallModuli, f: np.ndarray, omega: np.ndarray, k: np.ndarray, warn: bool = True,
                    k_ratio: np.ndarray | None = None, fallback: bool = False):
    bmat, g = _wave_matrices(m, omega, k, k_ratio)
    phi1 = _transforms(m)[0]
    rhs = np.zeros((k.shape[0], 6, 2), dtype=complex)
    rhs[:, 0:2, :] = phi1                                                      # Eq. (13), columns y, z
    wp, rcond = _solve_guarded(bmat, rhs, f, warn, fallback)                   # Eq. (24)
    forces = g @ wp                                                            # Eqs. (33)-(34), (n,4,2)
    k_in = forces[:, 0:2]
    k_tr = forces[:, 2:4]
    return k_in, k_tr, rcond


# ---------------------------------------------------------------------------
# State-space form of the same ODEs (exact static limit and an independent check)
# ---------------------------------------------------------------------------

def state_space_matrix(m: SidewallModuli, omega: np.ndarray) -> np.ndarray:
    """Return ``M`` of ``y' = M y``, ``y = (w, w', u, u', beta, beta')``, shape ``(n, 6, 6)``.

    The three equations are those whose determinant is Eq. (2) (see
    :mod:`.wave_equation`): longitudinal, moment and radial equilibrium.
    """
    omega = np.atleast_1d(omega)
    n = omega.size
    a, s, b, ax, nt, pr = m.radius_m, m.shear, m.bending, m.axial, m.tension, m.pressure_radius
    mw2 = m.mass_per_area * omega ** 2
    iw2 = m.rotational_inertia * omega ** 2
    mat = np.zeros((n, 6, 6), dtype=complex)
    mat[:, 0, 1] = 1.0
    mat[:, 2, 3] = 1.0
    mat[:, 4, 5] = 1.0
    sn = s + nt
    # (S+N) w'' = S beta' + N u'/a + A (u' + w/a)/a - P w/a - mu w^2 w   (radial)
    mat[:, 1, 0] = (ax / a ** 2 - pr / a ** 2 - mw2) / sn
    mat[:, 1, 3] = (nt / a + ax / a) / sn
    mat[:, 1, 5] = s / sn
    # u'' = -w'/a - mu w^2 u / A                                            (longitudinal)
    mat[:, 3, 1] = -1.0 / a
    mat[:, 3, 2] = -mw2 / ax
    # beta'' = -w'/a^2 - (S/B)(w' - beta) - I w^2 beta / B                   (moment)
    mat[:, 5, 1] = -1.0 / a ** 2 - s / b
    mat[:, 5, 4] = s / b - iw2 / b
    return mat


def _state_rows(m: SidewallModuli) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return boundary rows at s=0 (3,6), at s=l_s (3,6) and force rows (2,6) on the state."""
    e = np.eye(6, dtype=complex)
    w, dw, u, du, beta, dbeta = e
    r0 = np.stack([w, u, _rotation_row(m.belt_end_condition, m.belt_end_rotational_stiffness, m.bending,
                                       beta, dbeta, 'belt')])
    rl = np.stack([_rotation_row(m.hub_end_condition, m.hub_end_rotational_stiffness, m.bending,
                                 beta, dbeta, 'hub'), w, u])
    a = m.radius_m
    forces = np.stack([m.shear * (dw - beta) + m.tension * (dw - u / a),        # Eqs. (25)-(27)
                       m.axial * (du + w / a)])                                 # Eq. (29)
    return r0, rl, forces


def state_space_stiffness_matrices(sw: SidewallParameters, frequency_hz, n_sub: int | None = None,
                                   length_m: float | None = None) -> SidewallStiffness:
    """Side-wall stiffness from the ODE system by multiple shooting with matrix exponentials.

    No wavenumbers are used: the side-wall is cut into ``n_sub`` pieces, the
    exact transfer matrix ``expm(M h)`` links the state at consecutive cuts and
    the six boundary conditions close the block system.  Exact at 0 Hz (the
    static limit) and valid at any frequency; slower than the wave solution.

    Parameters
    ----------
    n_sub:
        Number of pieces; by default enough that ``|eig(M)| h <= 4`` (growth <= e^4 per piece).
    """
    f, omega = _omega(frequency_hz)
    m = sidewall_moduli(sw, length_m)
    return _state_space(m, f, omega, n_sub)


def _state_space(m: SidewallModuli, f, omega, n_sub=None) -> SidewallStiffness:
    mat = state_space_matrix(m, omega)
    ls = m.length_m
    if n_sub is None:
        lam = np.max(np.abs(np.linalg.eigvals(mat)))
        n_sub = max(4, int(math.ceil(lam * ls / 4.0)))
        size = 6 * (n_sub + 1)
        if f.size * size * size * 16 > STATE_SPACE_MAX_BYTES:
            raise SidewallSingularError(
                f'side-wall boundary problem at {f[0]:g} Hz: the wave basis is ill-conditioned and the state-space '
                f'solution would need {n_sub} pieces ({f.size * size * size * 16 / 1e6:.0f} MB); no answer')
    h = ls / n_sub
    trans = expm(mat * h)                                                      # (n,6,6)
    r0, rl, forces = _state_rows(m)
    nf = f.size
    size = 6 * (n_sub + 1)
    big = np.zeros((nf, size, size), dtype=complex)
    eye = np.eye(6)
    for i in range(n_sub):
        rows = slice(6 * i, 6 * i + 6)
        big[:, rows, 6 * i:6 * i + 6] = trans
        big[:, rows, 6 * i + 6:6 * i + 12] = -eye
    big[:, 6 * n_sub:6 * n_sub + 3, 0:6] = r0
    big[:, 6 * n_sub + 3:, 6 * n_sub:] = rl
    phi1, phi2 = _transforms(m)
    rhs = np.zeros((nf, size, 2), dtype=complex)
    rhs[:, 6 * n_sub:6 * n_sub + 2, :] = phi1                                  # Eq. (13)
    y = np.linalg.solve(big, rhs)
    k_in = -phi1 @ (forces @ y[:, 0:6, :])                                     # Eq. (14)
    k_tr = phi2 @ (forces @ y[:, 6 * n_sub:, :])                               # Eq. (15)
    return SidewallStiffness(f, k_in, k_tr)


def sidewall_stiffness_matrices(sw: SidewallParameters, frequency_hz, wavenumbers=None,
                                length_m: float | None = None, ratio_wavenumbers=None) -> SidewallStiffness:
    """Return the side-wall input and transfer dynamic stiffness matrices (Section 2.5).

    Parameters
    ----------
    sw:
        The side-wall.
    frequency_hz:
        Frequencies, Hz, shape ``(n_freq,)``, each finite and >= 0.
    wavenumbers:
        Optional ``(n_freq, 3)`` roots towards ``+s`` (1/m) replacing those of
        Eq. (2), e.g. the belt-wavenumber modified roots of Section 3.3.  The
        ratios ``A_p``, ``E_p`` are evaluated at ``ratio_wavenumbers`` if given,
        else at ``wavenumbers``.
    length_m:
        Optional arc length used in the boundary problem instead of ``sw.length_m``.
    ratio_wavenumbers:
        Optional ``(n_freq, 3)`` roots at which the displacement ratios ``A_p`` (Eq. 9) and
        ``E_p`` (Eq. 11) are evaluated (only with ``wavenumbers``), e.g. the free roots.

    Returns
    -------
    SidewallStiffness
        ``input_n_per_m2`` and ``transfer_n_per_m2`` of shape ``(n_freq, 2, 2)``, N/m^2.

    Raises
    ------
    SidewallSingularError
        The 6x6 boundary problem (Eq. 23) is singular at some frequency.

    Notes
    -----
    Without substituted wavenumbers, 0 Hz (where the wave basis is degenerate)
    and any frequency whose boundary matrix has a reciprocal condition number
    below :data:`WARN_RCOND` (in practice only far below 0.1 Hz) are taken
    from :func:`state_space_stiffness_matrices`, exact there.  With substituted
    wavenumbers the guard warns or raises instead.
    """
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float)).reshape(-1)
    if f.size <= CHUNK_FREQUENCIES:
        return _stiffness_matrices(sw, f, wavenumbers, length_m, ratio_wavenumbers)
    # Long grids in chunks: every (n, 6, 6) temporary then stays in the CPU cache (measured 2.8 against
    # 3.4 us per frequency on 4096 frequencies). Roots are labelled per frequency, so chunks are independent.
    parts = []
    for start in range(0, f.size, CHUNK_FREQUENCIES):
        sl = slice(start, start + CHUNK_FREQUENCIES)
        parts.append(_stiffness_matrices(
            sw, f[sl], None if wavenumbers is None else np.asarray(wavenumbers)[sl], length_m,
            None if ratio_wavenumbers is None else np.asarray(ratio_wavenumbers)[sl]))
    return SidewallStiffness(f, np.concatenate([p.input_n_per_m2 for p in parts]),
                             np.concatenate([p.transfer_n_per_m2 for p in parts]))


#: Largest number of frequencies evaluated in one vectorised pass (see sidewall_stiffness_matrices).
CHUNK_FREQUENCIES = 1024


def _stiffness_matrices(sw: SidewallParameters, frequency_hz, wavenumbers, length_m, ratio_wavenumbers):
    """Evaluate :func:`sidewall_stiffness_matrices` on one chunk of frequencies."""
    f, omega = _omega(frequency_hz)
    m = sidewall_moduli(sw, length_m)
    k_in = np.empty((f.size, 2, 2), dtype=complex)
    k_tr = np.empty((f.size, 2, 2), dtype=complex)
    if wavenumbers is None:
        dyn = f > 0.0
        poor = np.zeros(f.size, dtype=bool)
        if dyn.all():
            k = solve_wavenumbers(m.radius_m, m.shear, m.tension, m.pressure_radius, m.axial, m.bending,
                                  m.mass_per_area, m.rotational_inertia, omega)
            k_in, k_tr, rcond = _wave_stiffness(m, f, omega, k, warn=False, fallback=True)
            poor = rcond < WARN_RCOND
        elif dyn.any():
            k = solve_wavenumbers(m.radius_m, m.shear, m.tension, m.pressure_radius, m.axial, m.bending,
                                  m.mass_per_area, m.rotational_inertia, omega[dyn])
            k_in[dyn], k_tr[dyn], rcond = _wave_stiffness(m, f[dyn], omega[dyn], k, warn=False, fallback=True)
            poor[np.flatnonzero(dyn)[rcond < WARN_RCOND]] = True
        # 0 Hz (degenerate wave basis) and ill-conditioned or numerically singular frequencies (far
        # below 0.1 Hz, where k_2 l_s -> 0; the reciprocal condition number falls as f): the
        # state-space solution of the same ODEs, exact and well conditioned.
        fallback = ~dyn | poor
        if fallback.any():
            k_in, k_tr = k_in.copy(), k_tr.copy()
            st = _state_space(m, f[fallback], omega[fallback])
            k_in[fallback] = st.input_n_per_m2
            k_tr[fallback] = st.transfer_n_per_m2
    else:
        k = np.asarray(wavenumbers, dtype=complex)
        if k.shape != (f.size, 3):
            raise ValueError(f'wavenumbers must have shape (n_freq, 3) = ({f.size}, 3), got {k.shape}')
        kr = None if ratio_wavenumbers is None else np.asarray(ratio_wavenumbers, dtype=complex)
        if kr is not None and kr.shape != k.shape:
            raise ValueError(f'ratio_wavenumbers must have shape {k.shape}, got {kr.shape}')
        k_in, k_tr, _ = _wave_stiffness(m, f, omega, k, k_ratio=kr)
    return SidewallStiffness(f, k_in, k_tr)
