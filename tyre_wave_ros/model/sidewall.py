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

from ..core.errors import TyreWaveError
from .parameters import SidewallParameters
from .wave_equation import (
    LOSSLESS_RTOL,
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


class SidewallSingularError(TyreWaveError, np.linalg.LinAlgError):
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
    3 (rotational), Section 2.2; see :func:`.wave_equation.order_roots`.  Computed by the
    vectorised form of :func:`.wave_equation.solve_wavenumbers` used by the stiffness path
    (:func:`_plain_roots`, the same numbers to about 1e-15 relative and the same labels), so that
    roots passed back as ``free_wavenumbers`` give exactly the numbers of the plain path.
    """
    _, omega = _omega(frequency_hz)
    m = sidewall_moduli(sw)
    k = np.empty((omega.size, 3), dtype=complex)
    for start in range(0, omega.size, BLOCK_CHUNK_FREQUENCIES):                # cache-sized temporaries
        sl = slice(start, start + BLOCK_CHUNK_FREQUENCIES)
        k[sl] = _plain_roots(m, omega[sl]).T
    return k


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
# contiguous vector and every operation is a plain vectorised product.  The rows of P, Q, R, S are
# 1, +-A_p and a rotation row (Eqs. 16-22), so only A_p and the rotation rows are stored and the
# products by the ones are skipped.  The plain roots of Eq. (2) come from :func:`_plain_roots` in the
# same layout, chunk by chunk with the blocks; plain-root frequencies the guard does not certify are
# solved by the guarded LAPACK path with the roots of :func:`.wave_equation.solve_wavenumbers` (the
# landed numbers exactly, as these ill-conditioned rows amplify any rounding of the roots).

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

    ``a0 b0 + a1 b1 + a2 b2`` summed left to right, one output row at a time into preallocated
    buffers (an (...) entry times a (m, ...) row of ``b``: cheaper for numpy than the one-call
    broadcast ``a[:, 0, None] * b[0]``).  Same numbers.
    """
    out = np.empty((a.shape[0], b.shape[1]) + a.shape[2:], dtype=np.result_type(a, b))
    tmp = np.empty(b.shape[1:], dtype=out.dtype)
    b0, b1, b2 = b[0], b[1], b[2]
    for i in range(a.shape[0]):
        o = out[i]
        np.multiply(a[i, 0], b0, out=o)
        np.multiply(a[i, 1], b1, out=tmp)
        o += tmp
        np.multiply(a[i, 2], b2, out=tmp)
        o += tmp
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


def _mag(x: np.ndarray) -> np.ndarray:
    return np.abs(x.real) + np.abs(x.imag)


def _rowmax3(x: np.ndarray) -> np.ndarray:
    """Largest of the three entries along axis 0 of ``x`` (3, ...)."""
    out = np.maximum(x[0], x[1])
    return np.maximum(out, x[2], out=out)


#: Imaginary part of the complex cube roots of unity, -1/2 +- i sqrt(3)/2 (Cardano's other two roots).
_SQRT3_2 = math.sqrt(3.0) / 2.0


def _plain_roots(m: SidewallModuli, omega: np.ndarray) -> np.ndarray:
    """Return the side-wall's roots 1, 2, 3 of Eq. (2) towards ``+s`` at ``omega``, shape ``(3, n)``, 1/m.

    The method of :func:`.wave_equation.solve_wavenumbers`, written for (n,) and (3, n) arrays (no
    ``(n, 4)`` stack, no sort, no complex ``log``/``exp``): Cardano with the cancellation-free
    branch, one Newton step on the cubic accepted where it reduces ``|p|``, the smallest root from
    Vieta's ``x1 x2 x3 = -c0/c3`` (relative accuracy near the static limit; exactly 0 at 0 Hz),
    ``k = sqrt(z^2)/a`` and the root of each pair with ``Im k < 0`` (``Re k > 0`` where lossless to
    ``1e-12 |k|``), labelled as :func:`.wave_equation.order_roots` does.  It agrees with
    :func:`.wave_equation.solve_wavenumbers` to about 1e-15 relative.
    """
    a = m.radius_m
    axial, bend = complex(m.axial), complex(m.bending)
    s_bar, n_bar, pa = m.shear / axial, m.tension / axial, m.pressure_radius / axial
    r_bar = a * a * m.shear / bend
    sn = s_bar + n_bar
    aw2 = a * omega
    aw2 *= aw2
    zl2 = aw2 * (m.mass_per_area / axial)
    zs2 = aw2 * (m.rotational_inertia / bend)
    inv_c3 = 1.0 / sn
    # Monic cubic x^3 + b x^2 + c x + d of Eq. (2) in x = z^2 (wave_equation_coefficients / c3)
    b = (zl2 + (pa - n_bar * r_bar) + sn * (1.0 + zs2 + zl2)) * (-inv_c3)
    zs2r = zs2 - r_bar
    c = ((-zl2) * ((1.0 - pa - s_bar + n_bar * r_bar) - zl2 - zs2 * sn) + zs2r * (zl2 + (n_bar + pa))) * inv_c3
    d = ((1.0 - pa) - zl2) * zs2r * zl2 * inv_c3
    b3 = b * (1.0 / 3.0)
    p = c - b * b3
    h = b * (c * (1.0 / 6.0) - b * b * (1.0 / 27.0)) - d * 0.5                # -q/2
    disc = np.sqrt(h * h + p * p * p * (1.0 / 27.0))
    # u = -q/2 +- disc, the sign giving the larger |u|, then its principal cube root
    flip = h.real * disc.real + h.imag * disc.imag < 0.0
    np.negative(disc, out=disc, where=flip)
    u = h + disc
    ur, ui = u.real, u.imag
    rho = np.cbrt(np.sqrt(ur * ur + ui * ui))
    th = np.arctan2(ui, ur)
    th *= 1.0 / 3.0
    cc = np.empty_like(u)
    np.multiply(rho, np.cos(th), out=cc.real)
    np.multiply(rho, np.sin(th), out=cc.imag)
    with np.errstate(divide='ignore', invalid='ignore'):
        v = p / (3.0 * cc)
    v[cc == 0] = 0.0
    # y_j = c_j - p / (3 c_j) with c_j = cc rot_j: y_0 = cc - v, y_1,2 = -(cc - v)/2 +- i sqrt(3)/2 (cc + v)
    n = omega.shape[0]
    x = np.empty((3, n), dtype=complex)
    np.subtract(cc, v, out=x[0])
    cc += v
    cc *= 1j * _SQRT3_2
    half = x[0] * -0.5
    half -= b3
    x[0] -= b3
    np.add(half, cc, out=x[1])
    np.subtract(half, cc, out=x[2])
    # One Newton step on the cubic, accepted where it reduces |p(x)|
    val = x + b
    val *= x
    val += c
    val *= x
    val += d
    der = x * 3.0
    der += 2.0 * b
    der *= x
    der += c
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        np.divide(val, der, out=der)
        x_new = x - der
    ok = np.isfinite(x_new)
    np.copyto(x_new, x, where=~ok)
    val_new = x_new + b
    val_new *= x_new
    val_new += c
    val_new *= x_new
    val_new += d
    better = _abs2(val_new) <= _abs2(val)
    better &= ok
    np.copyto(x, x_new, where=better)
    # The root of smallest modulus from Vieta with the other two (relative accuracy as c0 -> 0)
    m2 = _abs2(x)
    s0 = (m2[0] <= m2[1]) & (m2[0] <= m2[2])
    s1 = ~s0 & (m2[1] <= m2[2])
    s2 = ~(s0 | s1)
    big = x[0] * x[1]
    np.copyto(big, x[0] * x[2], where=s1)
    np.copyto(big, x[1] * x[2], where=s0)
    with np.errstate(divide='ignore', invalid='ignore'):
        small = -d / big
    valid = np.isfinite(small) & (big != 0)
    for i, si in enumerate((s0, s1, s2)):
        np.copyto(x[i], small, where=si & valid)
    # k = sqrt(x) / a (real arithmetic, principal branch), then the member of +-k towards +s
    xr, xi = x.real, x.imag
    mod = np.sqrt(xr * xr + xi * xi)
    t = np.abs(xr)
    t += mod
    t *= 0.5
    np.sqrt(t, out=t)
    with np.errstate(divide='ignore', invalid='ignore'):
        o = xi / (2.0 * t)
    o[t == 0] = 0.0
    neg = xr < 0
    k = np.empty((3, n), dtype=complex)
    kre, kim = k.real, k.imag
    np.copyto(kre, t)
    np.copyto(kim, o)
    np.copyto(kre, np.abs(o), where=neg)
    np.copyto(kim, np.copysign(t, xi), where=neg)
    np.sqrt(mod, out=mod)                                                      # |k| a
    flip = kim > LOSSLESS_RTOL * mod                                           # Im k > 0 and not lossless
    scale = np.where(flip, -1.0 / a, 1.0 / a)
    kre *= scale
    kim *= scale
    # Labels (order_roots): root 2 has z^2 closest to z_L^2 - 1, root 3 the largest |E_p| (Eq. 11), i.e.
    # the smallest |z^2 - z_s^2 + R|, of the other two (a NaN ratio counts as the largest); z^2 = x.
    # Ties go to the first index, as with argmin/argmax.
    d0, d1, d2 = _abs2(x - (zl2 - 1.0))
    key = _abs2(x - zs2r)
    np.copyto(key, -1.0, where=np.isnan(key))
    e0, e1, e2 = key
    m0 = (d0 <= d1) & (d0 <= d2)                                               # root 2 is column 0
    m1 = ~m0 & (d1 <= d2)                                                      # root 2 is column 1
    a12, a02, a01 = e1 <= e2, e0 <= e2, e0 <= e1
    k0, k1, k2 = k
    out = np.empty_like(k)
    out[0] = np.where(m0, np.where(a12, k2, k1), np.where(m1, np.where(a02, k2, k0), np.where(a01, k1, k0)))
    out[1] = np.where(m0, k0, np.where(m1, k1, k2))
    out[2] = np.where(m0, np.where(a12, k1, k2), np.where(m1, np.where(a02, k0, k2), np.where(a01, k0, k1)))
    return out


def _abs2(x: np.ndarray) -> np.ndarray:
    re, im = x.real, x.imag
    out = re * re
    out += im * im
    return out


@dataclass(frozen=True)
class _WaveBlocks:
    """Length-independent parts of the wave solution at ``n`` frequencies (see the section comment).

    ``mik`` (3, n) ``-i k_p``; ``amp`` (3, n) ``A_p``; ``rh_a``, ``rh_b`` (3, n) the hub rotation rows of
    R and S and ``qb`` (3, n) the belt rotation row of Q (the other rows of P, Q, R, S are 1 and
    ``+-A_p``); ``p_inv = P^-1``, ``w = P^-1 Q`` (3, 3, n) and ``y0 = P^-1 b`` for the right-hand sides
    of Eq. (13); ``g_tr_a``, ``g_tr_b`` (k, 3, n) the hub-force rows of Eqs. (33)-(34) for the a and b
    waves; at the belt, with ``x_a = y0 - W D x_b`` substituted, ``K_in = k0_in + h_in D x_b``
    (``k0_in = G_a y0``, ``h_in = G_b - G_a W``); ``p_rowmax``, ``s_rowmax`` (3, n) the largest
    ``|Re| + |Im|`` per row of P and S; ``cond_p`` (n,) the 1-norm condition number of the
    row-equilibrated P.
    """

    mik: np.ndarray
    amp: np.ndarray
    rh_a: np.ndarray
    rh_b: np.ndarray
    qb: np.ndarray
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

    ``k`` (and ``k_ratio``) ``(n, 3)``.  ``vertical_only``: only the vertical input (right-hand side y)
    and the vertical end forces (``F_y1``, ``F_y2``) are prepared, so :func:`_block_stiffness` returns
    1x1 matrices.
    """
    return _wave_blocks_t(m, omega, np.ascontiguousarray(k.T),
                          None if k_ratio is None else np.ascontiguousarray(k_ratio.T), vertical_only)


def _wave_blocks_t(m: SidewallModuli, omega: np.ndarray, kt: np.ndarray, krt: np.ndarray | None,
                   vertical_only: bool) -> _WaveBlocks:
    """:func:`_wave_blocks` with the roots laid out ``(3, n)`` (contiguous rows)."""
    a = m.radius_m
    # Constants of Eq. (2) as in normalised_constants, and the ratios of amplitude_ratio_u_w and
    # bending_slope_ratio, in the (3, n) layout of the blocks.
    aw2 = a * omega
    aw2 *= aw2
    bend = complex(m.bending)
    zl2 = aw2 * (m.mass_per_area / complex(m.axial))
    r_bar = a ** 2 * m.shear / bend
    rzs = r_bar - aw2 * (m.rotational_inertia / bend)                          # R - z_s^2
    z = kt * a if krt is None else krt * a
    zz = z * z
    n = kt.shape[1]
    with np.errstate(all='ignore'):        # den = 0 (z = z_L): amp is not finite, the block guard rejects it
        amp = z * -1j
        amp /= zz - zl2                                                        # Eq. (9), (3, n)
        zz += rzs
        e = np.divide(1.0 + r_bar, zz, out=zz)                                 # Eq. (11)
    mik = kt * -1j                                                             # -i k (a waves)
    beta_a = e * mik                                                           # beta = E dw/ds, Eq. (11)
    dbeta = beta_a * mik
    beta_b = -beta_a
    rb_a = _rotation_row(m.belt_end_condition, m.belt_end_rotational_stiffness, m.bending, beta_a, dbeta, 'belt')
    rb_b = _rotation_row(m.belt_end_condition, m.belt_end_rotational_stiffness, m.bending, beta_b, dbeta, 'belt')
    rh_a = _rotation_row(m.hub_end_condition, m.hub_end_rotational_stiffness, m.bending, beta_a, dbeta, 'hub')
    rh_b = _rotation_row(m.hub_end_condition, m.hub_end_rotational_stiffness, m.bending, beta_b, dbeta, 'hub')
    # P = [1; A_p; rb_a] (Eqs. 16-18, a waves at s = 0), Q = [1; -A_p; rb_b] (b waves at s = 0, times alpha),
    # R = [rh_a; 1; A_p] (Eqs. 19-22, a waves at l_s, times alpha), S = [rh_b; 1; -A_p] (b waves at l_s).
    mag_amp = _mag(amp)
    mag_rb = _mag(rb_a)
    amp_max = _rowmax3(mag_amp)
    rb_max = _rowmax3(mag_rb)
    p_rowmax = np.empty((3, n))
    p_rowmax[0] = 1.0
    p_rowmax[1] = amp_max
    p_rowmax[2] = rb_max
    s_rowmax = np.empty((3, n))
    s_rowmax[0] = _rowmax3(_mag(rh_b))
    s_rowmax[1] = 1.0
    s_rowmax[2] = amp_max
    phi1, phi2 = _transforms(m)
    nc = 1 if vertical_only else 2
    with np.errstate(all='ignore'):        # a singular P is not certified (cond_p = inf) and solved as before
        # P^-1 = adj(P) / det(P); P's first row is all ones (cofactors as in _adjugate, without those products)
        (a0, a1, a2), (r0, r1, r2) = amp, rb_a
        p_inv = np.empty((3, 3, n), dtype=complex)
        for i, (x1, y2, x2, y1) in enumerate(((a1, r2, a2, r1), (a2, r0, a0, r2), (a0, r1, a1, r0))):
            np.subtract(x1 * y2, x2 * y1, out=p_inv[i, 0])
        for i, (j1, j2) in enumerate(((1, 2), (2, 0), (0, 1))):
            np.subtract(rb_a[j1], rb_a[j2], out=p_inv[i, 1])
            np.subtract(amp[j2], amp[j1], out=p_inv[i, 2])
        det = p_inv[0, 0] + p_inv[1, 0]
        det += p_inv[2, 0]
        p_inv *= 1.0 / det
        # W = P^-1 Q, Q = [1; -A_p; rb_b] (as _mul3, without the products by the ones of row 0)
        w = p_inv[:, 1, None] * amp
        np.subtract(p_inv[:, 0, None], w, out=w)
        w += p_inv[:, 2, None] * rb_b
        # y0 = P^-1 b, b = (Phi_1 rows (w, u) at s = 0; 0), Eq. (13): real factors, so on float views
        y0 = np.empty((3, nc, n), dtype=complex)
        pv0, pv1 = p_inv[:, 0].view(float), p_inv[:, 1].view(float)
        tv = np.empty_like(pv0)
        for j in range(nc):
            yv = y0[:, j].view(float)
            np.multiply(pv0, phi1[0, j], out=yv)
            np.multiply(pv1, phi1[1, j], out=tv)
            yv += tv
        # Condition of the row-equilibrated block diag(1/p_rowmax) P (rows scaled as in _solve_guarded):
        # column i of its inverse is p_rowmax_i P^-1[:, i].
        col = mag_amp / amp_max
        col += 1.0
        col += mag_rb / rb_max
        norm_p = _rowmax3(col)
        mag_inv = _mag(p_inv)
        inv_cols = mag_inv[0] + mag_inv[1]
        inv_cols += mag_inv[2]
        inv_cols *= p_rowmax
        cond_p = _rowmax3(inv_cols)
        cond_p *= norm_p
        cond_p[~np.isfinite(cond_p)] = np.inf
        # Forces per width, Eqs. (28)-(29) (corrected signs, module docstring):
        #   a waves F = (S (1 - E_p) + N_s) (-i k) - (N_s / a_s) A_p,  N = A_s (-i k A_p + 1 / a_s);
        #   b waves (-F, N) (K_pb: D and A_p both change sign).
        f_a = e * -m.shear
        f_a += m.shear + m.tension
        f_a *= mik
        f_a -= amp * (m.tension / a)
        n_a = mik * amp
        n_a += 1.0 / a
        n_a *= m.axial
        # End-force rows, Eqs. (14)-(15), (33)-(34): (F_y1, F_z1) = -Phi_1 (F, N), (F_y2, F_z2) = Phi_2 (F, N).
        # Real factors: products on float views.
        ends = np.concatenate([-phi1[:nc], phi2[:nc]])                          # rows in, then transfer
        g = np.empty((2, 2 * nc, 3, n), dtype=complex)                         # (a/b, row, root, n)
        gv, nv, fv = g.view(float), n_a.view(float), f_a.view(float)
        fa_i = np.empty_like(fv)
        for i in range(2 * nc):
            np.multiply(nv, ends[i, 1], out=gv[0, i])
            np.multiply(fv, ends[i, 0], out=fa_i)
            np.subtract(gv[0, i], fa_i, out=gv[1, i])
            gv[0, i] += fa_i
        g_in_a = g[0, :nc]
        k0_in = _mul3(g_in_a, y0)
        h_in = _mul3(g_in_a, w)                                                # h_in = G_b - G_a W
        np.subtract(g[1, :nc], h_in, out=h_in)
    return _WaveBlocks(mik, amp, rh_a, rh_b, rb_b, p_inv, w, y0, k0_in, h_in,
                       g[0, nc:], g[1, nc:], p_rowmax, s_rowmax, cond_p)


#: The +-1 probe of :func:`_solve_guarded` in the block order: rows (w, u, rotation) at s = 0, then at l_s.
_PROBE_TOP = (1.0, -1.0, 1.0)
_PROBE_BOTTOM = (-1.0, -1.0, 1.0)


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
        alpha = b.mik * length_m
        np.exp(alpha, out=alpha)                                               # Eq. (4), (3, n)
        n = alpha.shape[1]
        rd = np.empty((3, 3, n), dtype=complex)                                # R D = [rh_a; 1; A_p] alpha
        np.multiply(b.rh_a, alpha, out=rd[0])
        rd[1] = alpha
        np.multiply(b.amp, alpha, out=rd[2])
        # Row scales of _solve_guarded (largest |Re| + |Im| per row of the 6x6 matrix), for the probe:
        # Q D = [alpha; -A_p alpha; rb_b alpha] and R D share their w and u rows' moduli.
        rd_max = _rowmax3(np.moveaxis(_mag(rd), 1, 0))                         # (3, n) over the roots
        sc = np.maximum(b.p_rowmax[1], rd_max[2])                              # u rows (top and bottom)
        sw0 = np.maximum(1.0, rd_max[1])                                       # w rows (top and bottom)
        s_top2 = np.maximum(b.p_rowmax[2], _rowmax3(_mag(b.qb * alpha)))       # belt rotation row
        s_bot0 = np.maximum(b.s_rowmax[0], rd_max[0])                          # hub rotation row
        wd = b.w * alpha                                                       # P^-1 Q D
        t = _mul3(rd, wd)                                                      # Schur complement S - R D P^-1 Q D,
        np.subtract(b.rh_b, t[0], out=t[0])                                    # S = [rh_b; 1; -A_p]
        np.subtract(1.0, t[1], out=t[1])
        np.negative(t[2], out=t[2])
        t[2] -= b.amp
        nc = b.y0.shape[1]                                                     # 2 (y, z) or 1 (y only)
        y = np.empty((3, nc + 1, n), dtype=complex)                            # P^-1 (top right-hand sides)
        y[:, 0:nc] = b.y0
        yp = y[:, nc]
        np.multiply(b.p_inv[:, 0], sw0 * _PROBE_TOP[0], out=yp)
        yp += b.p_inv[:, 1] * (sc * _PROBE_TOP[1])
        yp += b.p_inv[:, 2] * (s_top2 * _PROBE_TOP[2])
        c = _mul3(rd, y)                          # minus the bottom right-hand sides: -(0 - R D y) = R D y
        cp = c[:, nc]
        cp[0] -= s_bot0 * _PROBE_BOTTOM[0]
        cp[1] -= sw0 * _PROBE_BOTTOM[1]
        cp[2] -= sc * _PROBE_BOTTOM[2]
        t_adj, t_det = _adjugate(t)
        x_b = _mul3(t_adj, c)                                                  # b-wave amplitudes
        x_b *= -1.0 / t_det                                                    # (the minus sign of c)
        x_a = _mul3(wd, x_b)
        np.subtract(y, x_a, out=x_a)                                           # a-wave amplitudes
        inv_norm = _mag(x_a[:, nc])
        inv_norm += _mag(x_b[:, nc])
        rcond = 1.0 / (inv_norm[0] + inv_norm[1] + inv_norm[2])
        x_a2, x_b2 = x_a[:, 0:nc], x_b[:, 0:nc]
        k_in = _mul3(b.h_in * alpha, x_b2)                                     # Eqs. (33)-(34)
        k_in += b.k0_in
        k_tr = _mul3(b.g_tr_a * alpha, x_a2)
        k_tr += _mul3(b.g_tr_b, x_b2)
        rcond[~np.isfinite(rcond)] = 0.0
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
    from scipy.linalg import expm  # here, not at import: scipy costs 0.3 s of every process's start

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
    all_dyn = bool(dyn.all())
    idx = np.flatnonzero(dyn)
    om_dyn = omega if all_dyn else omega[idx]
    # Roots laid out (3, n) (one contiguous row per root, as the blocks use them).  The plain problem
    # without roots from the caller computes them chunk by chunk with the blocks (kt = None).
    plain_only = wavenumbers is None and free_wavenumbers is None
    kt_full = np.zeros((3, 0 if plain_only else n), dtype=complex)
    krt_full = None
    sub = ~plain_rows
    if sub.any():
        kw = np.asarray(wavenumbers, dtype=complex)
        if kw.shape != (n, 3):
            raise ValueError(f'wavenumbers must have shape (n_freq, 3) = ({n}, 3), got {kw.shape}')
        kt_full[:, sub] = kw[sub].T
        if ratio_wavenumbers is not None:
            krw = np.asarray(ratio_wavenumbers, dtype=complex)
            if krw.shape != kw.shape:
                raise ValueError(f'ratio_wavenumbers must have shape {kw.shape}, got {krw.shape}')
            krt_full = kt_full.copy()
            krt_full[:, sub] = krw[sub].T
    free = plain_rows & dyn
    if not plain_only and free.any():
        if free_wavenumbers is None:
            all_free = bool(free.all())
            om_free = omega if all_free else omega[free]
            kt_free = np.empty((3, om_free.size), dtype=complex)
            for start in range(0, om_free.size, block_chunk):              # in chunks: cache-sized temporaries
                sl = slice(start, start + block_chunk)
                kt_free[:, sl] = _plain_roots(m, om_free[sl])
            if all_free:
                kt_full = kt_free
            else:
                kt_full[:, free] = kt_free
        else:
            kf = np.asarray(free_wavenumbers, dtype=complex)
            if kf.shape != (n, 3):
                raise ValueError(f'free_wavenumbers must have shape (n_freq, 3) = ({n}, 3), got {kf.shape}')
            kt_full[:, free] = kf[free].T
        if krt_full is not None:
            krt_full[:, free] = kt_full[:, free]
    kt = None if plain_only else (kt_full if all_dyn else np.ascontiguousarray(kt_full[:, dyn]))
    krt = None if krt_full is None else (krt_full if all_dyn else np.ascontiguousarray(krt_full[:, dyn]))
    n_len, nd = lengths.size, idx.size
    # Block solves on the dynamic frequencies (compact arrays), then scattered into the full grid.
    new = functools.partial(np.full, fill_value=np.nan + 0j) if vertical_only else np.empty
    kd_in = new((n_len, nd, 2, 2), dtype=complex)
    kd_tr = new((n_len, nd, 2, 2), dtype=complex)
    nr = 1 if vertical_only else 2
    ok = np.zeros((n_len, nd), dtype=bool)
    for start in range(0, nd, block_chunk):                       # chunks: the temporaries stay in cache
        sl = slice(start, start + block_chunk)
        kt_c = _plain_roots(m, om_dyn[sl]) if plain_only else kt[:, sl]
        blocks = _wave_blocks_t(m, om_dyn[sl], kt_c, None if krt is None else krt[:, sl], vertical_only)
        for li, length in enumerate(lengths):
            ki, kt_, _, ok[li, sl] = _block_stiffness(blocks, float(length))
            kd_in[li, sl, :nr, :nr] = ki.transpose(2, 0, 1)
            kd_tr[li, sl, :nr, :nr] = kt_.transpose(2, 0, 1)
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
            if plain_group:
                # Plain roots of the landed solver (solve_wavenumbers): these rows are ill-conditioned and
                # amplify the rounding of the roots, so they get exactly the landed numbers.
                k_bad = solve_wavenumbers(m.radius_m, m.shear, m.tension, m.pressure_radius, m.axial, m.bending,
                                          m.mass_per_area, m.rotational_inertia, omega[c])
                kr_bad = None if krt is None else k_bad                     # plain rows: ratios at the roots
            else:
                k_bad = kt[:, pos].T
                kr_bad = None if krt is None else krt[:, pos].T
            # plain roots: numerically singular frequencies go to the state space instead of raising
            ki, kt_, rcond = _wave_stiffness(m, f[c], omega[c], k_bad, warn=not plain_group, k_ratio=kr_bad,
                                             fallback=plain_group, lengths_m=lengths[li])
            k_in[li, c], k_tr[li, c] = ki, kt_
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
