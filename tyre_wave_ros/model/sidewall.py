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

import functools
import math
import warnings
from dataclasses import dataclass

import numpy as np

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
    'sidewall_stiffness_lengths',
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


def _wave_matrices(m: SidewallModuli, omega: np.ndarray, k: np.ndarray, k_ratio: np.ndarray | None = None,
                   lengths_m: np.ndarray | None = None):
    """Build the boundary matrix (n,6,6) and the Cartesian end-force matrix (n,4,6) of the wave solution.

    Column order ``[1a, 1b, 2a, 2b, 3a, 3b]`` (Eq. 3); force rows ``(F_y1, F_z1, F_y2, F_z2)``.  Wave ``pa`` is
    ``exp(-i k_p s)``, wave ``pb`` is ``exp(-i k_p (l_s - s))`` (Eq. 4 with
    ``alpha_p``), so both have modulus <= 1 on the side-wall.  ``lengths_m`` (n,) optionally gives
    each row its own arc length instead of ``m.length_m``.
    """
    n = k.shape[0]
    a, ls = m.radius_m, (m.length_m if lengths_m is None else np.asarray(lengths_m, dtype=float)[:, None])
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
                    k_ratio: np.ndarray | None = None, fallback: bool = False, lengths_m: np.ndarray | None = None):
    bmat, g = _wave_matrices(m, omega, k, k_ratio, lengths_m)
    phi1 = _transforms(m)[0]
    rhs = np.zeros((k.shape[0], 6, 2), dtype=complex)
    rhs[:, 0:2, :] = phi1                                                      # Eq. (13), columns y, z
    wp, rcond = _solve_guarded(bmat, rhs, f, warn, fallback)                   # Eq. (24)
    forces = g @ wp                                                            # Eqs. (33)-(34), (n,4,2)
    k_in = forces[:, 0:2]
    k_tr = forces[:, 2:4]
    return k_in, k_tr, rcond


# ---------------------------------------------------------------------------
# Fast path: 3x3 block (Schur complement) solves, shared by several arc lengths
# ---------------------------------------------------------------------------
#
# With the unknowns ordered (1a, 2a, 3a | 1b, 2b, 3b) and D = diag(alpha_p), the boundary matrix of
# Eq. (23) is  [[P, Q D], [R D, S]]: the rows at s = 0 (w, u, rotation) see the a waves with
# weight 1 and the b waves with alpha; the rows at s = l_s (rotation, w, u) the reverse.  P, Q, R, S
# depend on the roots and the moduli only, not on the arc length, so the width-fluctuation average
# (Section 3.3) shares them across its nine lengths; only D changes.  Block elimination with the
# closed-form 3x3 inverse of P gives the Schur complement T = S - R D P^-1 Q D, solved by its
# closed-form inverse.  Arrays are laid out (row, column, ..., n_freq), so each entry is one
# contiguous vector and every operation is a plain vectorised product.

#: 1-norm condition number of the belt-end block P (Eq. 23, rows 16-18) above which block elimination
#: is not trusted and the frequency goes through the guarded LAPACK solve (:func:`_solve_guarded`).
BLOCK_COND_LIMIT = 1e4
#: Estimated reciprocal condition number of the whole 6x6 problem (the estimate of
#: :func:`_solve_guarded`, to a factor sqrt(2)) below which the guarded LAPACK solve is used instead,
#: so that every warning, error and state-space fallback is decided by the same code as before.
BLOCK_RCOND_LIMIT = 1e-6
#: Largest number of frequencies evaluated in one vectorised pass of the block solver.
BLOCK_CHUNK_FREQUENCIES = 1024


def _mul3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Product of 3x3 blocks ``a`` (k, 3, ...) and ``b`` (3, m, ...) laid out entry-first, shape (k, m, ...).

    ``a0 b0 + a1 b1 + a2 b2`` summed left to right into one buffer (fewer temporaries, same numbers).
    """
    out = a[:, 0, None] * b[0]
    tmp = np.multiply(a[:, 1, None], b[1])
    out += tmp
    np.multiply(a[:, 2, None], b[2], out=tmp)
    out += tmp
    return out


def _adjugate(mat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Adjugate ``adj`` (3, 3, ...) and determinant of 3x3 blocks ``mat`` (3, 3, ...): ``mat^-1 = adj / det``."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = mat
    adj = np.empty_like(mat)
    np.subtract(m11 * m22, m12 * m21, out=adj[0, 0])                          # cofactor (i, j) goes to (j, i)
    np.subtract(m12 * m20, m10 * m22, out=adj[1, 0])
    np.subtract(m10 * m21, m11 * m20, out=adj[2, 0])
    np.subtract(m02 * m21, m01 * m22, out=adj[0, 1])
    np.subtract(m00 * m22, m02 * m20, out=adj[1, 1])
    np.subtract(m01 * m20, m00 * m21, out=adj[2, 1])
    np.subtract(m01 * m12, m02 * m11, out=adj[0, 2])
    np.subtract(m02 * m10, m00 * m12, out=adj[1, 2])
    np.subtract(m00 * m11, m01 * m10, out=adj[2, 2])
    det = m00 * adj[0, 0] + m01 * adj[1, 0] + m02 * adj[2, 0]
    return adj, det


def _adjugate_ones_row(row1: np.ndarray, row2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_adjugate` of ``[[1, 1, 1], row1, row2]`` (the belt-end block P, whose w row is all ones).

    The same operations as :func:`_adjugate` without the multiplications by 1, so the same numbers.
    """
    i1, i2 = [1, 2, 0], [2, 0, 1]
    adj = np.empty((3, 3) + row1.shape[1:], dtype=complex)
    adj[:, 0] = row1[i1] * row2[i2] - row1[i2] * row2[i1]
    adj[:, 1] = row2[i1] - row2[i2]
    adj[:, 2] = row1[i2] - row1[i1]
    det = adj[0, 0] + adj[1, 0] + adj[2, 0]
    return adj, det


def _mag(x: np.ndarray) -> np.ndarray:
    return np.abs(x.real) + np.abs(x.imag)


@dataclass(frozen=True)
class _WaveBlocks:
    """Length-independent parts of the wave solution at ``n`` frequencies (see the section comment).

    ``mik`` (3, n) ``-i k_p``; ``p, q, r, s`` (3, 3, n) blocks of Eq. (23), ``p_inv = P^-1``,
    ``w = P^-1 Q`` and ``y0 = P^-1 b`` for the two right-hand sides of Eq. (13); ``g_tr_a``, ``g_tr_b``
    (2, 3, n) the hub-force rows of Eqs. (33)-(34) for the a and b waves; at the belt, with
    ``x_a = y0 - W D x_b`` substituted, ``K_in = k0_in + h_in D x_b`` (``k0_in = G_a y0``,
    ``h_in = G_b - G_a W``); ``p_rowmax``, ``s_rowmax`` (3, n) the largest ``|Re| + |Im|`` per row
    of P and S; ``cond_p`` (n,) the 1-norm condition number of the row-equilibrated P.
    """

    mik: np.ndarray
    r: np.ndarray
    s: np.ndarray
    q: np.ndarray
    p_inv: np.ndarray
    w: np.ndarray
    y0: np.ndarray
    k0_in: np.ndarray
    h_in: np.ndarray
    g_tr_a: np.ndarray
    g_tr_b: np.ndarray
    p_rowmax: np.ndarray
    s_rowmax: np.ndarray
    cond_p: np.ndarray


def _wave_blocks(m: SidewallModuli, omega: np.ndarray, k: np.ndarray,
                 k_ratio: np.ndarray | None = None, vertical_only: bool = False) -> _WaveBlocks:
    """Build the blocks of Eq. (23) and the end-force rows once per frequency (entries as :func:`_wave_matrices`).

    ``vertical_only``: only the vertical input (right-hand side y) and the vertical end forces
    (``F_y1``, ``F_y2``) are prepared, so :func:`_block_stiffness` returns 1x1 matrices.
    """
    a = m.radius_m
    # Constants of Eq. (2) as in normalised_constants (same expressions, so the same numbers), and the
    # ratios of amplitude_ratio_u_w and bending_slope_ratio, in the (3, n) layout of the blocks.
    aw2 = (a * omega) ** 2
    axial = complex(m.axial)
    bend = complex(m.bending)
    zl2 = aw2 * m.mass_per_area / axial
    zs2 = aw2 * m.rotational_inertia / bend
    r_bar = a ** 2 * m.shear / bend
    kt = np.ascontiguousarray(k.T)
    z = kt * a if k_ratio is None else np.ascontiguousarray(k_ratio.T) * a
    zz = z * z
    den = zz - zl2
    with np.errstate(divide='ignore', invalid='ignore'):
        amp = -1j * z / den                                                    # Eq. (9), (3, n)
    amp = np.where(den == 0, np.inf + 0j, amp)
    e = (1.0 + r_bar) / (zz - zs2 + r_bar)                                     # Eq. (11)
    d_a = -1j * kt
    beta_a = e * d_a                                                           # beta = E dw/ds, Eq. (11)
    dbeta = beta_a * d_a
    one = np.ones_like(amp)
    rb_a = _rotation_row(m.belt_end_condition, m.belt_end_rotational_stiffness, m.bending, beta_a, dbeta, 'belt')
    rb_b = _rotation_row(m.belt_end_condition, m.belt_end_rotational_stiffness, m.bending, -beta_a, dbeta, 'belt')
    rh_a = _rotation_row(m.hub_end_condition, m.hub_end_rotational_stiffness, m.bending, beta_a, dbeta, 'hub')
    rh_b = _rotation_row(m.hub_end_condition, m.hub_end_rotational_stiffness, m.bending, -beta_a, dbeta, 'hub')
    p = np.stack([one, amp, np.broadcast_to(rb_a, amp.shape)])                 # Eqs. (16)-(18), a waves at s = 0
    q = np.stack([one, -amp, np.broadcast_to(rb_b, amp.shape)])                # b waves at s = 0 (times alpha)
    r = np.stack([np.broadcast_to(rh_a, amp.shape), one, amp])                 # Eqs. (19)-(22), a waves at l_s
    s = np.stack([np.broadcast_to(rh_b, amp.shape), one, -amp])                # b waves at l_s
    f_a = (m.shear * (1.0 - e) + m.tension) * d_a - (m.tension / a) * amp     # Eq. (28), K_pa row 1 (Eq. 32)
    n_a = m.axial * (d_a * amp + 1.0 / a)                                      # Eq. (29), K_pa row 2 (Eq. 32)
    phi1, phi2 = _transforms(m)
    # End-force rows, Eqs. (14)-(15), (33)-(34): (F_y1, F_z1) = -Phi_1 (F, N), (F_y2, F_z2) = Phi_2 (F, N),
    # a waves (F, N) = (f_a, n_a), b waves (-f_a, n_a) (K_pb: D and A_p change sign); one product each.
    # (No BLAS call here: a threaded OpenBLAS on a busy machine makes small products very slow.)
    ends = np.concatenate([-phi1, phi2]).astype(complex)[:, :, None, None]   # (4, 2, 1, 1), complex
    n_freq = kt.shape[1]
    g_n = ends[:, 1] * n_a
    g_a = ends[:, 0] * f_a + g_n                                               # (4, 3, n)
    g_b = g_n - ends[:, 0] * f_a
    rows_in, rows_tr, n_rhs = (slice(0, 1), slice(2, 3), 1) if vertical_only else (slice(0, 2), slice(2, 4), 2)
    g_in_a, g_in_b = g_a[rows_in], g_b[rows_in]
    g_tr_a, g_tr_b = g_a[rows_tr], g_b[rows_tr]
    rhs = np.zeros((3, n_rhs, n_freq), dtype=complex)
    rhs[0:2] = phi1[:, :n_rhs, None]                                           # Eq. (13), columns y, z
    mag_p = _mag(p)
    p_rowmax = np.max(mag_p, axis=1)
    with np.errstate(all='ignore'):        # a singular P is not certified (cond_p = inf) and solved as before
        p_adj, p_det = _adjugate_ones_row(p[1], p[2])
        p_inv = p_adj * (1.0 / p_det)
        w = _mul3(p_inv, q)
        y0 = _mul3(p_inv, rhs)
        # Condition of the row-equilibrated block diag(1/p_rowmax) P (rows scaled as in _solve_guarded):
        # column i of its inverse is p_rowmax_i P^-1[:, i].
        norm_p = np.max(np.sum(mag_p / p_rowmax[:, None], axis=0), axis=0)
        norm_p_inv = np.max(p_rowmax * np.sum(_mag(p_inv), axis=0), axis=0)
        cond_p = norm_p * norm_p_inv
        k0_in = _mul3(g_in_a, y0)
        h_in = g_in_b - _mul3(g_in_a, w)
    return _WaveBlocks(d_a, r, s, q, p_inv, w, y0, k0_in, h_in, g_tr_a, g_tr_b,
                       p_rowmax, np.max(_mag(s), axis=1), np.where(np.isfinite(cond_p), cond_p, np.inf))


#: The +-1 probe of :func:`_solve_guarded` in the block order: rows (w, u, rotation) at s = 0, then at l_s.
_PROBE_TOP = np.array([1.0, -1.0, 1.0])[:, None]
_PROBE_BOTTOM = np.array([-1.0, -1.0, 1.0], dtype=complex)[:, None]


def _block_stiffness(blocks: _WaveBlocks, length_m: float):
    """Solve Eq. (23) by blocks for the arc length ``length_m`` (m) at the ``n`` frequencies of ``blocks``.

    Returns ``k_in``, ``k_tr`` of shape (2, 2, n) (force row, input column, frequency; (1, 1, n) for
    blocks built with ``vertical_only``), the
    reciprocal condition estimate (n,) of :func:`_solve_guarded` (same row scaling, same probe) and a
    mask (n,) of the results certified accurate: finite, ``cond_p <= BLOCK_COND_LIMIT`` and estimate
    ``>= BLOCK_RCOND_LIMIT``.  Uncertified entries must be recomputed by the guarded solve.
    """
    b = blocks
    with np.errstate(all='ignore'):
        alpha = np.exp(b.mik * length_m)                                       # Eq. (4), (3, n)
        rd = b.r * alpha                                                       # R D, (3, 3, n)
        wd = b.w * alpha                                                       # P^-1 Q D
        t = b.s - _mul3(rd, wd)                                                # Schur complement
        # Row scales of _solve_guarded (largest |Re| + |Im| per row of the 6x6 matrix), for the probe.
        scale_top = np.maximum(b.p_rowmax, np.max(_mag(b.q * alpha), axis=1))
        scale_bot = np.maximum(b.s_rowmax, np.max(_mag(rd), axis=1))
        n = alpha.shape[1]
        nc = b.y0.shape[1]                                                     # 2 (y, z) or 1 (y only)
        y = np.empty((3, nc + 1, n), dtype=complex)                            # P^-1 (top right-hand sides)
        y[:, 0:nc] = b.y0
        y[:, nc] = _mul3(b.p_inv, (scale_top * _PROBE_TOP).astype(complex)[:, None])[:, 0]
        c = _mul3(rd, y)
        np.negative(c, out=c)
        c[:, nc] += scale_bot * _PROBE_BOTTOM
        t_adj, t_det = _adjugate(t)
        x_b = _mul3(t_adj, c)                                                  # b-wave amplitudes
        x_b *= 1.0 / t_det
        x_a = y - _mul3(wd, x_b)                                               # a-wave amplitudes
        rcond = 1.0 / (np.sum(_mag(x_a[:, nc]), axis=0) + np.sum(_mag(x_b[:, nc]), axis=0))
        x_a2, x_b2 = x_a[:, 0:nc], x_b[:, 0:nc]
        k_in = _mul3(b.h_in * alpha, x_b2)                                     # Eqs. (33)-(34)
        k_in += b.k0_in
        k_tr = _mul3(b.g_tr_a * alpha, x_a2) + _mul3(b.g_tr_b, x_b2)
        rcond = np.where(np.isfinite(rcond), rcond, 0.0)
        ok = ((rcond >= BLOCK_RCOND_LIMIT) & (b.cond_p <= BLOCK_COND_LIMIT)
              & np.isfinite(k_in).all(axis=(0, 1)) & np.isfinite(k_tr).all(axis=(0, 1)))
    return k_in, k_tr, rcond, ok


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
    from scipy.linalg import expm   # here, not at import: scipy costs 0.3 s of every process's start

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
                                length_m: float | None = None, ratio_wavenumbers=None,
                                free_wavenumbers=None) -> SidewallStiffness:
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
    free_wavenumbers:
        Optional ``(n_freq, 3)`` roots of Eq. (2) of ``sw`` at ``frequency_hz``, as returned by
        :func:`sidewall_wavenumbers`, when the caller has them already (they are not recomputed);
        ignored with ``wavenumbers``.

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
    wavenumbers the guard warns or raises instead.  The solution method is that
    of :func:`sidewall_stiffness_lengths`.
    """
    lengths = np.array([sw.length_m if length_m is None else float(length_m)])
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float)).reshape(-1)
    k_in, k_tr = sidewall_stiffness_lengths(sw, f, lengths, wavenumbers, ratio_wavenumbers, free_wavenumbers)
    return SidewallStiffness(f, k_in[0], k_tr[0])


#: Largest number of frequencies evaluated in one vectorised pass of the guarded LAPACK solve.
CHUNK_FREQUENCIES = 1024


def sidewall_stiffness_lengths(sw: SidewallParameters, frequency_hz, lengths_m, wavenumbers=None,
                               ratio_wavenumbers=None, free_wavenumbers=None,
                               free_rows=None, vertical_only: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Return the side-wall stiffness matrices for several arc lengths at once, each ``(n_len, n_freq, 2, 2)``.

    The same boundary problem as :func:`sidewall_stiffness_matrices` (which calls this with one
    length) for each arc length in ``lengths_m`` (m, shape ``(n_len,)``), with radius, moduli and
    roots those of ``sw``: the roots of Eq. (2) do not depend on the arc length of the boundary
    problem (only the phases ``alpha_p = exp(-i k_p l)`` of Eq. 4 do), so they are computed once
    (or taken from ``free_wavenumbers`` / ``wavenumbers``), and so are the length-independent
    blocks of Eq. (23).

    Method: block elimination of Eq. (23) with closed-form 3x3 inverses (see the fast-path
    section of this module).  A result is used where it is certified: the belt-end block is
    well conditioned (1-norm condition <= :data:`BLOCK_COND_LIMIT`), the estimated reciprocal
    condition number of the 6x6 problem is >= :data:`BLOCK_RCOND_LIMIT` and everything is finite.
    Every other frequency is solved by the guarded, row-equilibrated LAPACK solve, which then
    decides warnings, errors and (plain roots only) the state-space fallback exactly as before.

    Parameters
    ----------
    wavenumbers, ratio_wavenumbers, free_wavenumbers:
        As for :func:`sidewall_stiffness_matrices`.
    free_rows:
        Optional boolean mask ``(n_freq,)``, only with ``wavenumbers``: at these frequencies the
        plain problem is solved instead (the free roots, from ``free_wavenumbers`` or Eq. (2);
        0 Hz and ill-conditioned frequencies by the state-space solution), as with
        ``wavenumbers=None``; their rows of ``wavenumbers`` are not used.  One pass serves both,
        e.g. the belt-wavenumber model where ``k_x = 0``.
    vertical_only:
        Compute only the vertical entries ``[..., 0, 0]`` (what the belt foundation needs); the
        other entries are NaN.  The vertical entries are the same numbers as without it.

    Returns
    -------
    (input_n_per_m2, transfer_n_per_m2):
        Complex arrays ``(n_len, n_freq, 2, 2)``, N/m^2, layout as :class:`SidewallStiffness`.
    """
    return _stiffness_lengths(sw, frequency_hz, lengths_m, wavenumbers, ratio_wavenumbers, free_wavenumbers,
                              BLOCK_CHUNK_FREQUENCIES, CHUNK_FREQUENCIES, free_rows, vertical_only)


def _stiffness_matrices(sw: SidewallParameters, frequency_hz, wavenumbers, length_m, ratio_wavenumbers):
    """Evaluate :func:`sidewall_stiffness_matrices` in one vectorised pass (no chunks; for tests)."""
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float)).reshape(-1)
    lengths = np.array([sw.length_m if length_m is None else float(length_m)])
    chunk = max(1, f.size)
    k_in, k_tr = _stiffness_lengths(sw, f, lengths, wavenumbers, ratio_wavenumbers, None, chunk, chunk)
    return SidewallStiffness(f, k_in[0], k_tr[0])


def _stiffness_lengths(sw, frequency_hz, lengths_m, wavenumbers, ratio_wavenumbers, free_wavenumbers,
                       block_chunk: int, lapack_chunk: int, free_rows=None, vertical_only: bool = False):
    f, omega = _omega(np.atleast_1d(np.asarray(frequency_hz, dtype=float)).reshape(-1))
    lengths = np.atleast_1d(np.asarray(lengths_m, dtype=float)).reshape(-1)
    if lengths.size == 0 or not np.all(np.isfinite(lengths) & (lengths > 0)):
        raise ValueError(f'lengths_m must be finite arc lengths > 0 m, got {lengths!r}')
    m = sidewall_moduli(sw)
    n = f.size
    if wavenumbers is None:
        plain_rows = np.ones(n, dtype=bool)
    elif free_rows is None:
        plain_rows = np.zeros(n, dtype=bool)
    else:
        plain_rows = np.asarray(free_rows, dtype=bool).reshape(-1)
        if plain_rows.shape != (n,):
            raise ValueError(f'free_rows must have shape (n_freq,) = ({n},), got {plain_rows.shape}')
    dyn = ~plain_rows | (f > 0.0)                 # plain problems at 0 Hz: state space only
    k_full = np.zeros((n, 3), dtype=complex)
    kr_full = None
    sub = ~plain_rows
    if sub.any():
        kw = np.asarray(wavenumbers, dtype=complex)
        if kw.shape != (n, 3):
            raise ValueError(f'wavenumbers must have shape (n_freq, 3) = ({n}, 3), got {kw.shape}')
        k_full[sub] = kw[sub]
        if ratio_wavenumbers is not None:
            krw = np.asarray(ratio_wavenumbers, dtype=complex)
            if krw.shape != kw.shape:
                raise ValueError(f'ratio_wavenumbers must have shape {kw.shape}, got {krw.shape}')
            kr_full = k_full.copy()
            kr_full[sub] = krw[sub]
    free = plain_rows & dyn
    if free.any():
        if free_wavenumbers is None:
            k_full[free] = solve_wavenumbers(m.radius_m, m.shear, m.tension, m.pressure_radius, m.axial,
                                             m.bending, m.mass_per_area, m.rotational_inertia, omega[free])
        else:
            kf = np.asarray(free_wavenumbers, dtype=complex)
            if kf.shape != (n, 3):
                raise ValueError(f'free_wavenumbers must have shape (n_freq, 3) = ({n}, 3), got {kf.shape}')
            k_full[free] = kf[free]
        if kr_full is not None:
            kr_full[free] = k_full[free]
    k = k_full[dyn]
    kr = None if kr_full is None else kr_full[dyn]
    idx = np.flatnonzero(dyn)
    n_len, nd = lengths.size, idx.size
    # Block solves on the dynamic frequencies (compact arrays), then scattered into the full grid.
    new = functools.partial(np.full, fill_value=np.nan + 0j) if vertical_only else np.empty
    kd_in = new((n_len, nd, 2, 2), dtype=complex)
    kd_tr = new((n_len, nd, 2, 2), dtype=complex)
    nr = 1 if vertical_only else 2
    ok = np.zeros((n_len, nd), dtype=bool)
    for start in range(0, nd, block_chunk):                       # chunks: the temporaries stay in cache
        sl = slice(start, start + block_chunk)
        blocks = _wave_blocks(m, omega[idx[sl]], k[sl], None if kr is None else kr[sl], vertical_only)
        for li, length in enumerate(lengths):
            ki, kt, _, ok[li, sl] = _block_stiffness(blocks, float(length))
            kd_in[li, sl, :nr, :nr] = ki.transpose(2, 0, 1)
            kd_tr[li, sl, :nr, :nr] = kt.transpose(2, 0, 1)
    if nd == n:
        k_in, k_tr = kd_in, kd_tr
    else:
        k_in = new((n_len, n, 2, 2), dtype=complex)
        k_tr = new((n_len, n, 2, 2), dtype=complex)
        k_in[:, idx], k_tr[:, idx] = kd_in, kd_tr
    if nd == n and ok.all():
        return k_in, k_tr
    # Not certified: the guarded LAPACK solve of the landed code, all lengths in one batch (rows carry
    # their own arc length); it raises, warns (substituted roots) or flags the state-space fallback.
    li_bad, pos_bad = np.nonzero(~ok)
    fallback = np.broadcast_to(~dyn, (n_len, n)).copy()
    for plain_group in (True, False):
        sel = plain_rows[idx[pos_bad]] == plain_group
        li_g, pos_g = li_bad[sel], pos_bad[sel]
        for start in range(0, li_g.size, lapack_chunk):
            rows = slice(start, start + lapack_chunk)
            li, pos = li_g[rows], pos_g[rows]
            c = idx[pos]
            # plain roots: numerically singular frequencies go to the state space instead of raising
            ki, kt, rcond = _wave_stiffness(m, f[c], omega[c], k[pos], warn=not plain_group,
                                            k_ratio=None if kr is None else kr[pos], fallback=plain_group,
                                            lengths_m=lengths[li])
            k_in[li, c], k_tr[li, c] = ki, kt
            if plain_group:
                fallback[li[rcond < WARN_RCOND], c[rcond < WARN_RCOND]] = True
    # 0 Hz (degenerate wave basis) and ill-conditioned or numerically singular frequencies (far
    # below 0.1 Hz, where k_2 l_s -> 0; the reciprocal condition number falls as f): the
    # state-space solution of the same ODEs, exact and well conditioned.
    for li in np.flatnonzero(fallback.any(axis=1)):
        m_l = sidewall_moduli(sw, lengths[li])
        cols = fallback[li]
        st = _state_space(m_l, f[cols], omega[cols])
        k_in[li, cols] = st.input_n_per_m2
        k_tr[li, cols] = st.transfer_n_per_m2
    return k_in, k_tr
