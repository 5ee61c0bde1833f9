"""The side-wall's 6x6 boundary problem (Eq. 23) of the wave solution, solved by a guarded LAPACK solve.

Six waves (three roots, each towards the hub and back, Eqs. 3-4) with
amplitudes from six boundary conditions (Eqs. 16-22); the end forces
(Eqs. 28-34) give the input and transfer stiffness.  The solve is
row-equilibrated and guarded by an estimate of the reciprocal condition number
(:func:`solve_guarded`), which decides the warnings, errors and state-space
fallbacks of the package.  :mod:`.blocks` solves the same problem faster where
its own guard certifies the result.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from ..array_types import ComplexArray, FloatArray
from ..wave_equation import amplitude_ratio_u_w, bending_slope_ratio
from .errors import SINGULAR_RCOND, WARN_RCOND, SidewallConditioningWarning, SidewallSingularError
from .moduli import SidewallModuli, end_transforms, per_frequency, rotation_row, wave_constants

__all__ = ['solve_guarded', 'wave_matrices', 'wave_stiffness']


def wave_matrices(m: SidewallModuli, omega: FloatArray, k: ComplexArray, k_ratio: ComplexArray | None = None,
                  lengths_m: FloatArray | None = None) -> tuple[ComplexArray, ComplexArray]:
    """Build the boundary matrix (n,6,6) and the Cartesian end-force matrix (n,4,6) of the wave solution.

    Column order ``[1a, 1b, 2a, 2b, 3a, 3b]`` (Eq. 3); force rows ``(F_y1, F_z1, F_y2, F_z2)``.  Wave ``pa`` is
    ``exp(-i k_p s)``, wave ``pb`` is ``exp(-i k_p (l_s - s))`` (Eq. 4 with
    ``alpha_p``), so both have modulus <= 1 on the side-wall.  ``lengths_m`` (n,) optionally gives
    each row its own arc length instead of ``m.length_m``.
    """
    n = k.shape[0]
    m = m.at(omega)                                                            # the damping law at omega
    shear, tension, axial, bending = (per_frequency(x, 2) for x in (m.shear, m.tension, m.axial, m.bending))
    a, ls = m.radius_m, (m.length_m if lengths_m is None else np.asarray(lengths_m, dtype=float)[:, None])
    const = wave_constants(m, omega)
    kr = k if k_ratio is None else k_ratio
    amp = amplitude_ratio_u_w(kr, a, const.zl2)                              # Eq. (9), (n,3)
    e = bending_slope_ratio(kr, a, const.r_bar, const.zs2)                     # Eq. (11), (n,3)
    alpha = np.exp(-1j * k * ls)                                               # Eq. (4): alpha_p
    # Per wave pair: a waves (columns 0, 2, 4) have D = -i k, u/w = A_p, L(0) = 1, L(l_s) = alpha;
    # b waves (columns 1, 3, 5) have D = +i k, u/w = -A_p, L(0) = alpha, L(l_s) = 1 (Eqs. 4, 7, 10, 12).
    d_a = -1j * k
    bmat = np.empty((n, 6, 6), dtype=complex)

    def put(mat: ComplexArray, row: int, x_a: Any, x_b: Any) -> None:
        mat[:, row, 0::2] = x_a
        mat[:, row, 1::2] = x_b

    beta_a, beta_b = e * d_a, -e * d_a                                         # beta = E dw/ds, Eq. (11)
    dbeta = e * d_a * d_a                                                      # beta', the same for a and b
    put(bmat, 0, 1.0, alpha)                                                   # Eq. (16): w(0)
    put(bmat, 1, amp, -amp * alpha)                                            # Eq. (17): u(0)
    put(bmat, 2, rotation_row(m.belt_end_condition, m.belt_end_rotational_stiffness, bending, beta_a, dbeta,
                               'belt'),
        rotation_row(m.belt_end_condition, m.belt_end_rotational_stiffness, bending, beta_b, dbeta,
                      'belt') * alpha)                                         # Eq. (18)
    put(bmat, 3, rotation_row(m.hub_end_condition, m.hub_end_rotational_stiffness, bending, beta_a, dbeta,
                               'hub') * alpha,
        rotation_row(m.hub_end_condition, m.hub_end_rotational_stiffness, bending, beta_b, dbeta,
                      'hub'))                                                  # Eqs. (19)-(20)
    put(bmat, 4, alpha, 1.0)                                                   # Eq. (21): w(l_s) = 0
    put(bmat, 5, amp * alpha, -amp)                                            # Eq. (22): u(l_s) = 0
    # Forces per width, Eqs. (28) and (29) (corrected signs, see module docstring):
    #   F = (S (1 - E_p) + N_s) dw/ds - (N_s / a_s) u,   N = A_s (du/ds + w / a_s)
    f_a = (shear * (1.0 - e) + tension) * d_a - (tension / a) * amp           # Eq. (28), K_pa row 1 (Eq. 32)
    n_a = axial * (d_a * amp + 1.0 / a)                                        # Eq. (29), K_pa row 2 (Eq. 32)
    f_b, n_b = -f_a, n_a                                                       # K_pb: D and A_p both change sign
    # End forces in the Cartesian frame: rows (F_y1, F_z1) = -Phi_1 K_p L_ps(0) and
    # (F_y2, F_z2) = Phi_2 K_p L_ps(l_s), Eqs. (33)-(34), folded here so one product gives both.
    phi1, phi2 = end_transforms(m)
    g = np.empty((n, 4, 6), dtype=complex)
    for i in range(2):
        put(g, i, -(phi1[i, 0] * f_a + phi1[i, 1] * n_a),
            -(phi1[i, 0] * f_b + phi1[i, 1] * n_b) * alpha)                    # Eqs. (14), (33)
        put(g, 2 + i, (phi2[i, 0] * f_a + phi2[i, 1] * n_a) * alpha,
            phi2[i, 0] * f_b + phi2[i, 1] * n_b)                               # Eqs. (15), (34)
    return bmat, g


#: Fixed +-1 probe vector for the estimate of ||B^-1||_1 (solved together with the right-hand sides).
_PROBE = np.array([1, -1, 1, -1, -1, 1], dtype=complex)


def solve_guarded(bmat: ComplexArray, rhs: ComplexArray, frequency_hz: FloatArray,
                  warn: bool = True, fallback: bool = False) -> tuple[ComplexArray, FloatArray]:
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


def wave_stiffness(m: SidewallModuli, f: FloatArray, omega: FloatArray, k: ComplexArray, warn: bool = True,
                   k_ratio: ComplexArray | None = None, fallback: bool = False,
                   lengths_m: FloatArray | None = None) -> tuple[ComplexArray, ComplexArray, FloatArray]:
    """Solve the boundary problem at ``f`` (Hz; ``omega`` rad/s) with the roots ``k`` ``(n, 3)``, 1/m.

    ``k_ratio``: roots at which the ratios ``A_p``, ``E_p`` are evaluated (default ``k``);
    ``lengths_m`` ``(n,)``: an arc length per row (default ``m.length_m``); ``warn`` and
    ``fallback`` as for :func:`solve_guarded`.

    Returns
    -------
    (k_in, k_tr, rcond):
        Input and transfer stiffness ``(n, 2, 2)``, N/m^2 (layout of :class:`.SidewallStiffness`),
        and the estimated reciprocal condition number ``(n,)``.
    """
    bmat, g = wave_matrices(m, omega, k, k_ratio, lengths_m)
    phi1 = end_transforms(m)[0]
    rhs = np.zeros((k.shape[0], 6, 2), dtype=complex)
    rhs[:, 0:2, :] = phi1                                                      # Eq. (13), columns y, z
    wp, rcond = solve_guarded(bmat, rhs, f, warn, fallback)                   # Eq. (24)
    forces = g @ wp                                                            # Eqs. (33)-(34), (n,4,2)
    k_in = forces[:, 0:2]
    k_tr = forces[:, 2:4]
    return k_in, k_tr, rcond
