"""Edge-excited strip and the belt-wavenumber correction of the side-wall (paper Section 3).

A strip of width ``l_y`` (the side-wall, ``l_y = l_s``) is driven along its
edge ``y = 0`` by a displacement ``U_0 exp(-i k_x x)`` travelling with the
belt; it is fixed at ``y = l_y`` (the hub).  The wave normal to the edge has
the modified wavenumber of Eq. (38a), ``k_y = sqrt(k^2 - k_x^2)`` with the
free (complex) wavenumber ``k`` and the *real* imposed ``k_x``.

Conventions as in :mod:`.sidewall`: ``exp(+i omega t)``, waves ``exp(-i k y)``
towards the hub with ``Im k < 0``, complex moduli ``X (1 + i eta)``.

Typos of the transcription (Eq. 38a is used directly, as the paper advises)
--------------------------------------------------------------------------
* Eq. (39): the bracket must be ``(1 + cot^2 theta)``, not ``(1 + cot theta)^2``
  (from Eq. 38c with ``k_x = k_y cot theta``).
* Eq. (40): the last term ``i eta k_x cot(theta) / 2`` is not dimensionless;
  expanding Eq. (38a) for ``eta << 1`` gives
  ``k_y (1 - i eta (1 + cot^2 theta) / 2)``.
* Eq. (42): expanding Eq. (38a) for ``k_x >> k`` with ``kbar^2 = k^2 / (1 + i eta)`` gives
  ``-i k_x + (eta + i) k^2 / (2 k_x (1 + eta^2))``: the printed real part lacks
  the factor 1/2 (and the small imaginary correction is dropped).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .array_types import ComplexArray, FloatArray
from .damping import damped_modulus
from .parameters import BeltParameters, SidewallParameters
from .sidewall import SidewallStiffness, sidewall_stiffness_lengths, sidewall_wavenumbers
from .wave_equation import select_positive_going, solve_wavenumbers

__all__ = [
    'belt_wavenumber_modified_stiffness',
    'belt_wavenumber_modified_stiffness_lengths',
    'dominant_belt_wavenumber',
    'free_shear_wavenumber',
    'modified_wavenumber',
    'sidewall_circumferential_stiffness',
    'strip_shear_stiffness',
]


def modified_wavenumber(k_free: ArrayLike, k_x: ArrayLike) -> ComplexArray:
    """Return the wavenumber normal to the edge, Eq. (38a): ``sqrt(k_free^2 - k_x^2)``.

    Parameters
    ----------
    k_free:
        Free complex wavenumber(s) of the strip, 1/m (``Im <= 0``), any shape.
    k_x:
        Real excitation wavenumber along the edge, 1/m, broadcasting against ``k_free``.

    Returns
    -------
    ndarray, complex
        The root towards the hub: ``Im < 0``, or ``Re > 0`` if lossless.
    """
    k = np.asarray(k_free, dtype=complex)
    kx = np.asarray(k_x, dtype=float)
    return select_positive_going(np.sqrt(k * k - kx * kx))                   # Eq. (38a)


def strip_shear_stiffness(k_y: ArrayLike, shear_stiffness: complex | ComplexArray,
                          width_m: float) -> tuple[ComplexArray, ComplexArray]:
    """Return the input and transfer stiffness of the strip fixed at ``y = l_y``, Eq. (48a,b).

    ``K_0 = i k_y S (1 + a^2)/(1 - a^2) = S k_y cot(k_y l_y)`` and
    ``K_T = 2 i k_y S a/(1 - a^2) = S k_y / sin(k_y l_y)``, ``a = exp(-i k_y l_y)``
    (Eq. 37c).  The ``alpha`` form is used (no overflow for large ``|Im k_y|``);
    for ``|k_y l_y| < 1e-3`` the series ``S/l (1 - x^2/3)`` and ``S/l (1 + x^2/6)``
    (``x = k_y l_y``, error ``< 1e-13`` relative) give the exact static limit ``S/l_y``.

    Parameters
    ----------
    k_y:
        Modified wavenumber(s), 1/m, any shape.
    shear_stiffness:
        ``S_sy`` (complex allowed), N/m; a scalar or an array broadcasting against ``k_y``.
    width_m:
        ``l_y``, m.

    Returns
    -------
    (K_0, K_T):
        Complex arrays of the shape of ``k_y``, force per unit length of edge per unit
        displacement, N/m^2.  ``K_T`` is the force on the fixed edge in the direction of ``U_0``.
    """
    x = np.asarray(k_y, dtype=complex) * width_m
    small = np.abs(x) < 1e-3
    xs = np.where(small, 1.0, x)
    alpha = np.exp(-1j * xs)                                                  # Eq. (37c)
    a2 = alpha * alpha
    k0 = 1j * xs * (1 + a2) / (1 - a2)                                        # Eq. (48a) * l_y / S
    kt = 2j * xs * alpha / (1 - a2)                                           # Eq. (48b) * l_y / S
    k0 = np.where(small, 1 - x * x / 3.0, k0)
    kt = np.where(small, 1 + x * x / 6.0, kt)
    scale = shear_stiffness / width_m
    k_input: ComplexArray = scale * k0
    k_transfer: ComplexArray = scale * kt
    return k_input, k_transfer


def free_shear_wavenumber(sw: SidewallParameters, frequency_hz: ArrayLike) -> ComplexArray:
    """Return the side-wall's free in-plane shear wavenumber ``omega sqrt(mu_s / (S_s (1 + i eta)))``, 1/m.

    The shear loss factor is ``sw.loss_factor_shear`` under the damping law ``sw.damping``.
    Shape ``(n_freq,)``, ``Im <= 0``.
    """
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    omega = 2 * np.pi * f
    s = damped_modulus(sw.shear_stiffness_n_per_m * (1 + 1j * sw.loss_factor_shear), f, sw.damping)
    return select_positive_going(omega * np.sqrt(sw.mass_per_area_kg_per_m2 / s))


def sidewall_circumferential_stiffness(sw: SidewallParameters, frequency_hz: ArrayLike,
                                       belt_wavenumber_per_m: ArrayLike = 0.0) -> tuple[ComplexArray, ComplexArray]:
    """Return the circumferential (shear) input and transfer stiffness of a side-wall, N/m^2.

    Model (Section 3.1-3.2, used as ``K_c`` of the belt): the side-wall is a
    flat strip of width ``l_s`` sheared in-plane by the belt's circumferential
    displacement ``U_0 exp(-i k_x x)`` at ``y = 0`` and fixed at the hub
    ``y = l_s``.  Free shear wavenumber ``k_s = omega sqrt(mu_s / S_s)`` with
    ``S_s (1 + i eta_shear)``; normal wavenumber from Eq. (38a); stiffness from
    Eq. (48).  Curvature, tension and the coupling to the radial motion are
    neglected, as in the paper's Section 3.

    Parameters
    ----------
    belt_wavenumber_per_m:
        Real ``k_x`` of the belt wave, 1/m, scalar or shape ``(n_freq,)``.

    Returns
    -------
    (K_0, K_T):
        Shape ``(n_freq,)``, complex, N/m^2; at 0 Hz and ``k_x = 0``, ``S_s (1 + i eta)/l_s``.
    """
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    ks = free_shear_wavenumber(sw, f)
    ky = modified_wavenumber(ks, np.broadcast_to(np.asarray(belt_wavenumber_per_m, dtype=float), ks.shape))
    s = damped_modulus(sw.shear_stiffness_n_per_m * (1 + 1j * sw.loss_factor_shear), f, sw.damping)
    return strip_shear_stiffness(ky, s, sw.length_m)


def belt_wavenumber_modified_stiffness(sw: SidewallParameters, frequency_hz: ArrayLike,
                                       belt_wavenumber_per_m: ArrayLike, length_m: float | None = None,
                                       free_wavenumbers: ArrayLike | None = None) -> SidewallStiffness:
    """Return the side-wall stiffness with all three roots modified by the belt wavenumber (Section 3.3).

    Each root ``k_p`` of Eq. (2) is replaced by ``sqrt(k_p^2 - k_x^2)`` (Eq. 38a) and the
    boundary problem of Section 2 is solved with the modified roots
    (:func:`.sidewall.sidewall_stiffness_matrices` with ``wavenumbers``).

    Parameters
    ----------
    belt_wavenumber_per_m:
        Real belt wavenumber ``k_x``, 1/m, scalar or ``(n_freq,)``; e.g.
        :func:`dominant_belt_wavenumber`.
    length_m:
        Optional arc length override (width-fluctuation average).
    free_wavenumbers:
        Optional roots of Eq. (2), ``(n_freq, 3)``, 1/m (:func:`.sidewall.sidewall_wavenumbers`),
        if the caller has them already.
    """
    lengths = np.array([sw.length_m if length_m is None else float(length_m)])
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    k_in, k_tr = belt_wavenumber_modified_stiffness_lengths(sw, f, belt_wavenumber_per_m, lengths, free_wavenumbers)
    return SidewallStiffness(f, k_in[0], k_tr[0])


def belt_wavenumber_modified_stiffness_lengths(sw: SidewallParameters, frequency_hz: ArrayLike,
                                               belt_wavenumber_per_m: ArrayLike, lengths_m: ArrayLike,
                                               free_wavenumbers: ArrayLike | None = None,
                                               vertical_only: bool = False) -> tuple[ComplexArray, ComplexArray]:
    """:func:`belt_wavenumber_modified_stiffness` for several arc lengths at once, each ``(n_len, n_freq, 2, 2)``.

    The roots of Eq. (2) and their modification by ``k_x`` (Eq. 38a) do not depend on the arc
    length, so they are computed once for all ``lengths_m`` (m, ``(n_len,)``); the boundary
    problems are solved by :func:`.sidewall.sidewall_stiffness_lengths`.  Frequencies with
    ``k_x = 0`` use the unmodified roots through the plain path (which also handles 0 Hz exactly).
    ``vertical_only`` as for :func:`.sidewall.sidewall_stiffness_lengths`.
    """
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    k = sidewall_wavenumbers(sw, f) if free_wavenumbers is None else np.asarray(free_wavenumbers, dtype=complex)
    kx = np.broadcast_to(np.asarray(belt_wavenumber_per_m, dtype=float), f.shape)
    plain = kx == 0.0            # unmodified roots: the plain path also handles 0 Hz exactly
    k_mod = k.copy()
    k_mod[~plain] = modified_wavenumber(k[~plain], kx[~plain, None])          # Eq. (38a), three roots
    return sidewall_stiffness_lengths(sw, f, lengths_m, wavenumbers=k_mod, free_wavenumbers=k, free_rows=plain,
                                      vertical_only=vertical_only)


def dominant_belt_wavenumber(belt: BeltParameters, pressure_pa: float, frequency_hz: ArrayLike) -> FloatArray:
    """Return a provisional dominant travelling transverse belt wavenumber, 1/m, shape ``(n_freq,)``.

    Eq. (2) with the belt's Table 3 constants and radius, without foundation:
    ``S_c = G_c t``, ``N_c = P a`` (provisional), ``A_c``, ``B_c``, ``mu``,
    ``I = mu t^2 / 3``; losses ``eta_bending_shear`` on ``S_c, B_c``,
    ``eta_axial`` on ``A_c``, ``eta_tension`` on ``N_c``.  The belt's root 1
    (the transverse/tension wave) is taken, and its real part returned, since
    Eq. (38a) uses the real imposed wavenumber.  The belt model may supply a
    better one: every consumer accepts the wavenumber as an argument.
    """
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    omega = 2 * np.pi * f
    a = belt.radius_m
    eb = 1 + 1j * belt.loss_factor_bending_shear

    def law(paper_value: complex, tension: bool = False) -> complex | ComplexArray:
        return damped_modulus(paper_value, f, belt.damping, tension)

    k = solve_wavenumbers(a, law(belt.shear_stiffness_circumferential_n_per_m * eb),
                          law(pressure_pa * a * (1 + 1j * belt.loss_factor_tension), tension=True), pressure_pa * a,
                          law(belt.axial_stiffness_circumferential_n_per_m * (1 + 1j * belt.loss_factor_axial)),
                          law(belt.bending_stiffness_circumferential_n_m * eb), belt.mass_per_area_kg_per_m2,
                          belt.rotational_inertia_kg, omega)
    k_x: FloatArray = np.abs(k[:, 0].real)
    return k_x
