"""The side-wall's roots of Eq. (2), computed in the layout of the block solver.

:func:`plain_roots` is the method of :func:`.wave_equation.solve_wavenumbers`
written for ``(n,)`` and ``(3, n)`` arrays, so that the stiffness path
(:mod:`.stiffness`) computes the roots chunk by chunk with its blocks;
:func:`sidewall_wavenumbers` is the public form, ``(n_freq, 3)``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from ..array_types import ComplexArray, FloatArray
from ..parameters import SidewallParameters
from ..wave_equation import LOSSLESS_RTOL
from .blocks import BLOCK_CHUNK_FREQUENCIES
from .moduli import SidewallModuli, as_complex, checked_frequencies, sidewall_moduli

__all__ = ['plain_roots', 'sidewall_wavenumbers']


def sidewall_wavenumbers(sw: SidewallParameters, frequency_hz: ArrayLike) -> ComplexArray:
    """Return the side-wall's three wavenumbers towards the hub, shape ``(n_freq, 3)``, 1/m.

    Columns are the paper's roots 1 (bulging/tension wave), 2 (longitudinal) and
    3 (rotational), Section 2.2; see :func:`.wave_equation.order_roots`.  Computed by the
    vectorised form of :func:`.wave_equation.solve_wavenumbers` used by the stiffness path
    (:func:`plain_roots`, the same numbers to about 1e-15 relative and the same labels), so that
    roots passed back as ``free_wavenumbers`` give exactly the numbers of the plain path.
    """
    _, omega = checked_frequencies(frequency_hz)
    m = sidewall_moduli(sw)
    k = np.empty((omega.size, 3), dtype=complex)
    for start in range(0, omega.size, BLOCK_CHUNK_FREQUENCIES):                # cache-sized temporaries
        sl = slice(start, start + BLOCK_CHUNK_FREQUENCIES)
        k[sl] = plain_roots(m, omega[sl]).T
    return k



#: Imaginary part of the complex cube roots of unity, -1/2 +- i sqrt(3)/2 (Cardano's other two roots).
_SQRT3_2 = math.sqrt(3.0) / 2.0


def plain_roots(m: SidewallModuli, omega: FloatArray) -> ComplexArray:
    """Return the side-wall's roots 1, 2, 3 of Eq. (2) towards ``+s`` at ``omega``, shape ``(3, n)``, 1/m.

    The method of :func:`.wave_equation.solve_wavenumbers`, written for (n,) and (3, n) arrays (no
    ``(n, 4)`` stack, no sort, no complex ``log``/``exp``): Cardano with the cancellation-free
    branch, one Newton step on the cubic accepted where it reduces ``|p|``, the smallest root from
    Vieta's ``x1 x2 x3 = -c0/c3`` (relative accuracy near the static limit; exactly 0 at 0 Hz),
    ``k = sqrt(z^2)/a`` and the root of each pair with ``Im k < 0`` (``Re k > 0`` where lossless to
    ``1e-12 |k|``), labelled as :func:`.wave_equation.order_roots` does.  It agrees with
    :func:`.wave_equation.solve_wavenumbers` to about 1e-15 relative.
    """
    m = m.at(omega)                                                           # the damping law at omega
    a = m.radius_m
    axial, bend = as_complex(m.axial), as_complex(m.bending)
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


def _abs2(x: ComplexArray) -> FloatArray:
    re, im = x.real, x.imag
    out = re * re
    out += im * im
    return out
