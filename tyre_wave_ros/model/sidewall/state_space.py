"""The side-wall's ODE system in state-space form, solved by matrix exponentials (multiple shooting).

The same equations as the wave solution, without wavenumbers: exact at 0 Hz,
where the wave basis is degenerate (roots 2a/2b coincide at ``k = 0``), and at
frequencies whose boundary matrix is ill-conditioned; also an independent
check of the wave solution.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..array_types import ComplexArray, FloatArray
from ..parameters import SidewallParameters
from .errors import SidewallSingularError
from .moduli import (
    SidewallModuli,
    SidewallStiffness,
    checked_frequencies,
    end_transforms,
    per_frequency,
    rotation_row,
    sidewall_moduli,
)

__all__ = ['STATE_SPACE_MAX_BYTES', 'state_space_matrix', 'state_space_solution', 'state_space_stiffness_matrices']

#: Largest block matrix of the state-space fallback, bytes (it grows as (6 n_sub)^2 per frequency, and
#: n_sub with frequency): beyond it the fallback is refused rather than exhausting memory.
STATE_SPACE_MAX_BYTES = 256 * 1024 * 1024


def state_space_matrix(m: SidewallModuli, omega: ArrayLike) -> ComplexArray:
    """Return ``M`` of ``y' = M y``, ``y = (w, w', u, u', beta, beta')``, shape ``(n, 6, 6)``.

    The three equations are those whose determinant is Eq. (2) (see
    :mod:`.wave_equation`): longitudinal, moment and radial equilibrium.
    """
    omega = np.atleast_1d(omega)
    n = omega.size
    m = m.at(omega)                                                            # the damping law at omega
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


def _state_rows(m: SidewallModuli) -> tuple[ComplexArray, ComplexArray, ComplexArray]:
    """Return boundary rows at s=0 (3,6), at s=l_s (3,6) and force rows (2,6) on the state.

    With moduli bound to ``n`` frequencies (the causal law) the rows that hold a modulus are
    ``(n, 6)`` and the results ``(n, 3, 6)``, ``(n, 3, 6)`` and ``(n, 2, 6)``.
    """
    e = np.eye(6, dtype=complex)
    w, dw, u, du, beta, dbeta = e
    shear, tension, axial, bending = (per_frequency(x, 2) for x in (m.shear, m.tension, m.axial, m.bending))

    def stack(rows: list[Any]) -> ComplexArray:
        shape = np.broadcast_shapes(*(np.shape(r) for r in rows))
        out: ComplexArray = np.stack([np.broadcast_to(r, shape) for r in rows], axis=-2)
        return out

    r0 = stack([w, u, rotation_row(m.belt_end_condition, m.belt_end_rotational_stiffness, bending,
                                   beta, dbeta, 'belt')])
    rl = stack([rotation_row(m.hub_end_condition, m.hub_end_rotational_stiffness, bending,
                             beta, dbeta, 'hub'), w, u])
    a = m.radius_m
    forces = stack([shear * (dw - beta) + tension * (dw - u / a),              # Eqs. (25)-(27)
                    axial * (du + w / a)])                                      # Eq. (29)
    return r0, rl, forces


def state_space_stiffness_matrices(sw: SidewallParameters, frequency_hz: ArrayLike, n_sub: int | None = None,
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
    f, omega = checked_frequencies(frequency_hz)
    m = sidewall_moduli(sw, length_m)
    return state_space_solution(m, f, omega, n_sub)


def state_space_solution(m: SidewallModuli, f: FloatArray, omega: FloatArray,
                         n_sub: int | None = None) -> SidewallStiffness:
    """:func:`state_space_stiffness_matrices` of the moduli ``m`` at ``f`` (Hz; ``omega`` rad/s).

    Raises
    ------
    SidewallSingularError
        ``n_sub`` not given and the block matrix would exceed :data:`STATE_SPACE_MAX_BYTES`.
    """
    m = m.at(omega)                                                            # the damping law at omega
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
    from scipy.linalg import expm  # here, not at import: scipy is slow to import and rarely needed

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
    phi1, phi2 = end_transforms(m)
    rhs = np.zeros((nf, size, 2), dtype=complex)
    rhs[:, 6 * n_sub:6 * n_sub + 2, :] = phi1                                  # Eq. (13)
    y = np.linalg.solve(big, rhs)
    k_in = -phi1 @ (forces @ y[:, 0:6, :])                                     # Eq. (14)
    k_tr = phi2 @ (forces @ y[:, 6 * n_sub:, :])                               # Eq. (15)
    return SidewallStiffness(f, k_in, k_tr)
