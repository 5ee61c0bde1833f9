"""The wave equation of a curved, tensioned, pressurised Timoshenko strip (paper Eq. 2).

Pinnington (2006), Part 2, Section 2.1 gives the dispersion relation of the
side-wall as a cubic in ``z**2`` (``z = k a``).  The same equation, with the
belt's constants and radius, describes the belt ring without foundation
(Part 1, Eq. 31), so this module is generic: every function takes the
physical constants, never a parameter dataclass.

Conventions
-----------
* Time dependence ``exp(+i omega t)``.  A wave travelling towards ``+s`` is
  ``exp(-i k s)`` with ``Im k < 0`` (decaying in its direction of travel);
  a lossless propagating wave has ``Im k = 0`` and ``Re k > 0``.
* Losses enter as complex moduli ``X (1 + i eta)``; the caller passes the
  complex values.  ``pressure_radius`` (``P a``) is normally real.
* Stiffnesses are per unit width (N/m, N m), masses per unit area.

Governing equations
-------------------
The cubic of Eq. (2) is, to the letter, the determinant of the three
equations below (checked symbolically; ``u`` circumferential, ``w`` radial,
``beta`` bending slope, ``' = d/ds``), whose displacement ratios are Eqs. (9)
and (11)::

    A (u'' + w'/a) + mu omega^2 u = 0                                  (longitudinal)
    B (beta'' + w'/a^2) + S (w' - beta) + I omega^2 beta = 0           (moment)
    F' - N_d / a + P w / a + mu omega^2 w = 0                          (radial)
    F = S (w' - beta) + N_s (w' - u/a)        (Eqs. 25-27),  N_d = A (u' + w/a)  (Eq. 29)

:mod:`tyre_wave_ros.model.sidewall` and the tests use the same system.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .array_types import ComplexArray, FloatArray

__all__ = [
    'WaveConstants',
    'amplitude_ratio_u_w',
    'angular_frequency',
    'bending_slope_ratio',
    'normalised_constants',
    'order_roots',
    'select_positive_going',
    'solve_cubic',
    'solve_wavenumbers',
    'wave_equation_coefficients',
]

#: Relative size of ``Im k`` below which a root counts as lossless (then ``Re k > 0`` is chosen).
LOSSLESS_RTOL = 1e-12


def angular_frequency(frequency_hz: ArrayLike, floor_hz: float | None = None) -> FloatArray:
    """Return ``omega = 2 pi f`` (rad/s) of ``frequency_hz`` (Hz), as floats of the same shape.

    ``floor_hz``, if given, replaces every lower frequency by it first (``2 pi max(f, floor_hz)``):
    the belt evaluates its structure at a small positive frequency instead of 0 Hz.
    """
    f = np.asarray(frequency_hz, dtype=float)
    if floor_hz is not None:
        f = np.maximum(f, floor_hz)
    omega: FloatArray = 2.0 * np.pi * f
    return omega


@dataclass(frozen=True)
class WaveConstants:
    """Non-dimensional constants of Eq. (2), each of shape ``(n_freq,)`` (complex).

    Attributes
    ----------
    radius_m:
        Radius ``a`` of the strip's arc, m (a float).
    s_bar, n_bar, pa_bar:
        ``S/A``, ``N/A``, ``P a/A``.
    r_bar:
        ``a^2 S / B``.
    zl2:
        ``z_L^2 = (a omega)^2 mu / A`` (normalised longitudinal wavenumber squared).
    zs2:
        ``z_s^2 = (a omega)^2 I / B`` (normalised rotational wavenumber squared).
    """

    radius_m: float
    s_bar: ComplexArray
    n_bar: ComplexArray
    pa_bar: ComplexArray
    r_bar: ComplexArray
    zl2: ComplexArray
    zs2: ComplexArray


def normalised_constants(radius_m: float, shear_stiffness: ArrayLike, tension: ArrayLike, pressure_radius: ArrayLike,
                         axial_stiffness: ArrayLike, bending_stiffness: ArrayLike, mass_per_area: ArrayLike,
                         rotational_inertia: ArrayLike, omega: ArrayLike) -> WaveConstants:
    """Return the non-dimensional constants of Eq. (2) (Section 2.1).

    Parameters
    ----------
    radius_m:
        Arc radius ``a``, m.
    shear_stiffness, tension, pressure_radius, axial_stiffness:
        ``S``, ``N``, ``P a`` and ``A`` per unit width, N/m; complex allowed; scalars or
        arrays broadcasting against ``omega``.
    bending_stiffness:
        ``B`` per unit width, N m; complex allowed.
    mass_per_area, rotational_inertia:
        ``mu`` (kg/m^2) and ``I`` (kg, rotational inertia per area).
    omega:
        Angular frequency, rad/s, shape ``(n_freq,)``.
    """
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    a = float(radius_m)
    axial = np.asarray(axial_stiffness, dtype=complex)
    bend = np.asarray(bending_stiffness, dtype=complex)
    shape = w.shape

    def full(x: ArrayLike) -> ComplexArray:
        return np.broadcast_to(np.asarray(x, dtype=complex), shape).copy()

    aw2 = (a * w) ** 2
    return WaveConstants(
        radius_m=a,
        s_bar=full(np.asarray(shear_stiffness) / axial),
        n_bar=full(np.asarray(tension) / axial),
        pa_bar=full(np.asarray(pressure_radius) / axial),
        r_bar=full(a ** 2 * np.asarray(shear_stiffness) / bend),
        zl2=full(aw2 * np.asarray(mass_per_area) / axial),
        zs2=full(aw2 * np.asarray(rotational_inertia) / bend),
    )


def wave_equation_coefficients(constants: WaveConstants) -> ComplexArray:
    """Return the coefficients ``(c3, c2, c1, c0)`` of Eq. (2) as a cubic in ``x = z^2``.

    ``0 = c3 x^3 + c2 x^2 + c1 x + c0``, transcribed term by term from Eq. (2).

    Returns
    -------
    ndarray, complex, shape ``(n_freq, 4)``
    """
    c = constants
    sn = c.s_bar + c.n_bar
    zl2, zs2, pa, nb, r = c.zl2, c.zs2, c.pa_bar, c.n_bar, c.r_bar
    c3 = sn                                                                  # Eq. (2), z^6
    c2 = -(zl2 + pa - nb * r + sn * (1.0 + zs2 + zl2))                       # Eq. (2), z^4
    c1 = (-zl2) * (1.0 - pa - c.s_bar - zl2 + nb * r - zs2 * sn) + (zs2 - r) * (nb + pa + zl2)  # Eq. (2), z^2
    c0 = (1.0 - pa - zl2) * (zs2 - r) * zl2                                  # Eq. (2), z^0
    return np.stack([c3, c2, c1, c0], axis=-1)


def _horner(coef: ComplexArray, x: ComplexArray) -> tuple[ComplexArray, ComplexArray]:
    """Return p(x), p'(x) for cubic ``coef`` (n, 4) at roots ``x`` (n, 3)."""
    c3, c2, c1, c0 = (coef[:, i:i + 1] for i in range(4))
    p = ((c3 * x + c2) * x + c1) * x + c0
    dp = (3.0 * c3 * x + 2.0 * c2) * x + c1
    return p, dp


def solve_cubic(coef: ArrayLike, polish: int = 1) -> ComplexArray:
    """Return the three roots of each cubic ``c3 x^3 + c2 x^2 + c1 x + c0`` (vectorised).

    Closed form (Cardano, with the branch of the square root that avoids
    cancellation), then ``polish`` Newton steps on the undepressed cubic,
    each accepted only where it reduces ``|p(x)|``; finally the root of
    smallest modulus is recomputed from Vieta's ``x1 x2 x3 = -c0/c3``, which
    restores its relative accuracy near the static limit, where ``c0 -> 0``
    and Cardano alone has only absolute accuracy.

    Parameters
    ----------
    coef:
        Complex array ``(n, 4)``, ``c3 != 0``.

    Returns
    -------
    ndarray, complex, shape ``(n, 3)``, in no particular order.
    """
    cf = np.asarray(coef, dtype=complex)
    c3 = cf[:, 0]
    b = cf[:, 1] / c3
    c = cf[:, 2] / c3
    d = cf[:, 3] / c3
    p = c - b * b / 3.0
    q = 2.0 * b ** 3 / 27.0 - b * c / 3.0 + d
    disc = np.sqrt(q * q / 4.0 + p ** 3 / 27.0)
    u1 = -q / 2.0 + disc
    u2 = -q / 2.0 - disc
    u = np.where(np.abs(u1) >= np.abs(u2), u1, u2)
    with np.errstate(divide='ignore'):
        cc = np.exp(np.log(u) / 3.0)                 # principal cube root; u = 0 -> 0
    rot = np.exp(2j * np.pi / 3.0 * np.arange(3))
    cj = cc[:, None] * rot[None, :]
    with np.errstate(divide='ignore', invalid='ignore'):
        y = np.where(np.abs(cj) > 0, cj - p[:, None] / (3.0 * cj), 0.0)
    x = y - b[:, None] / 3.0
    for _ in range(polish):
        val, der = _horner(cf, x)
        with np.errstate(divide='ignore', invalid='ignore'):
            x_new = x - val / der
        ok = np.isfinite(x_new)
        val_new, _ = _horner(cf, np.where(ok, x_new, x))
        better = ok & (np.abs(val_new) <= np.abs(val))
        x = np.where(better, x_new, x)
    # The root of smallest modulus from Vieta, x_1 x_2 x_3 = -c0/c3, with the two larger (accurate)
    # roots: relative accuracy even when c0 -> 0 (static limit); exactly 0 when c0 == 0 (omega = 0).
    rows = np.arange(x.shape[0])
    order = np.argsort(np.abs(x), axis=1)
    i0, i1, i2 = order[:, 0], order[:, 1], order[:, 2]
    big = x[rows, i1] * x[rows, i2]
    with np.errstate(divide='ignore', invalid='ignore'):
        small = -d / big
    x[rows, i0] = np.where(np.isfinite(small) & (big != 0), small, x[rows, i0])
    roots: ComplexArray = x
    return roots


def select_positive_going(k: ArrayLike) -> ComplexArray:
    """Return the member of each pair ``+-k`` that travels or decays towards ``+s``.

    Rule: ``Im k < 0``; where ``|Im k| <= LOSSLESS_RTOL |k|`` (a lossless
    propagating wave, to rounding) ``Re k > 0`` instead.
    """
    kc = np.asarray(k, dtype=complex)
    lossless = np.abs(kc.imag) <= LOSSLESS_RTOL * np.abs(kc)
    flip = np.where(lossless, kc.real < 0, kc.imag > 0)
    return np.where(flip, -kc, kc)


def amplitude_ratio_u_w(k: ArrayLike, radius_m: float, zl2: ArrayLike) -> ComplexArray:
    """Return ``A_p = u/w`` of the wave ``exp(-i k s)``, Eq. (9): ``-i z / (z^2 - z_L^2)``.

    The wave ``exp(+i k s)`` has ``-A_p`` (Section 2.3.2).  Where ``z = z_L = 0``
    (the static double root) the ratio is infinite (the limit ``~ 1/omega``).

    Parameters
    ----------
    k:
        Wavenumbers, 1/m, shape ``(n, m)``.
    zl2:
        ``z_L^2``, shape ``(n,)``.
    """
    z = np.asarray(k) * radius_m
    den = z * z - np.asarray(zl2)[:, None]
    with np.errstate(divide='ignore', invalid='ignore'):
        out = -1j * z / den                                                   # Eq. (9)
    ratio: ComplexArray = np.where(den == 0, np.inf + 0j, out)
    return ratio


def bending_slope_ratio(k: ArrayLike, radius_m: float, r_bar: ArrayLike, zs2: ArrayLike) -> ComplexArray:
    """Return ``E_p = beta / (dw/ds)``, Eq. (11): ``(1 + R) / (z^2 - z_s^2 + R)``.

    The same for both directions of travel (Eq. 12).  Shapes as in
    :func:`amplitude_ratio_u_w`.
    """
    z = np.asarray(k) * radius_m
    r = np.asarray(r_bar)[:, None]
    ratio: ComplexArray = (1.0 + r) / (z * z - np.asarray(zs2)[:, None] + r)  # Eq. (11)
    return ratio


def order_roots(k: ComplexArray, constants: WaveConstants) -> ComplexArray:
    """Order three positive-going roots per frequency as the paper's roots 1, 2, 3.

    Rule (per frequency, so independent of the frequency grid):

    * root 2, the longitudinal wave (Section 2.2.2), is the root whose ``z^2`` is
      closest to the curved-rod longitudinal branch ``z^2 = z_L^2 - 1``
      (``k = 0`` at the ring frequency ``z_L = 1``);
    * of the other two, root 3, the rotational wave (Section 2.2.3), has the
      largest ``|E_p|`` (Eq. 11), i.e. the most section rotation per transverse slope;
    * the remaining root is root 1, the bulging/tension wave (Section 2.2.1).

    On a fine grid over 0.1 Hz - 10 kHz for the Table 1 and Table 2 side-walls and the
    Table 3 belt this labelling equals continuity tracking (``test/model/test_sidewall_wavenumbers.py``).
    (The ratio ``|u/w|`` is not used for root 2: at a ring frequency ``u/w -> 0``; nor ``|E|`` first:
    near 3.6 kHz the belt's longitudinal and rotational roots have equal ``|E|``.)

    Parameters
    ----------
    k:
        Shape ``(n, 3)``, positive-going roots, 1/m.
    """
    a = constants.radius_m
    rows = np.arange(k.shape[0])
    dist = np.abs((k * a) ** 2 - (constants.zl2[:, None] - 1.0))
    i2 = np.argmin(dist, axis=1)
    e = np.abs(bending_slope_ratio(k, a, constants.r_bar, constants.zs2))
    e = np.where(np.isnan(e), np.inf, e)
    e[rows, i2] = -np.inf
    i3 = np.argmax(e, axis=1)
    i1 = 3 - i2 - i3
    return np.stack([k[rows, i1], k[rows, i2], k[rows, i3]], axis=1)


def solve_wavenumbers(radius_m: float, shear_stiffness: ArrayLike, tension: ArrayLike, pressure_radius: ArrayLike,
                      axial_stiffness: ArrayLike, bending_stiffness: ArrayLike, mass_per_area: ArrayLike,
                      rotational_inertia: ArrayLike, omega: ArrayLike, ordering: str = 'physical') -> ComplexArray:
    """Return the three wavenumbers towards ``+s`` of Eq. (2), shape ``(n_freq, 3)``, 1/m.

    Parameters are those of :func:`normalised_constants`.  ``ordering`` is
    ``'physical'`` (the paper's roots 1, 2, 3, see :func:`order_roots`) or
    ``'magnitude'`` (ascending ``|k|``).  ``omega = 0`` gives the exact static
    roots, one of which is 0.
    """
    const = normalised_constants(radius_m, shear_stiffness, tension, pressure_radius, axial_stiffness,
                                 bending_stiffness, mass_per_area, rotational_inertia, omega)
    z2 = solve_cubic(wave_equation_coefficients(const))
    k = select_positive_going(np.sqrt(z2) / const.radius_m)                 # z = k a_s
    if ordering == 'physical':
        return order_roots(k, const)
    if ordering == 'magnitude':
        return np.take_along_axis(k, np.argsort(np.abs(k), axis=1), axis=1)
    raise ValueError(f"ordering {ordering!r} is not known; use 'physical' or 'magnitude'")
