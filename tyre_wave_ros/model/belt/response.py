"""Responses of the belt ring: the closed ring driven by a line force, and the free belt of a loaded tyre.

The closed ring is solved two independent ways, by six waves around the ring
(:func:`ring_forced_response`) and by a Fourier series over circumferential
orders (:func:`ring_forced_response_fourier`); the tests compare them.  The
free belt between the contact edges (:func:`free_belt_waves`) feeds the hub
force (:mod:`tyre_wave_ros.model.hubforce`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import numpy as np
from numpy.typing import ArrayLike

from ..array_types import ComplexArray, FloatArray
from ..wave_equation import angular_frequency
from .ring import STATIC_FREQUENCY_HZ, RingProperties, ring_matrix, state_columns, wave_ratios, wavenumbers

__all__ = [
    'FreeBeltWaves',
    'RingResponse',
    'free_belt_waves',
    'hurwitz_zeta',
    'ring_displacement_response',
    'ring_forced_response',
    'ring_forced_response_fourier',
]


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

    theta_rad: FloatArray
    w_m: ComplexArray
    u_m: ComplexArray
    beta_rad: ComplexArray


def ring_forced_response(ring: RingProperties, frequency_hz: ArrayLike, theta_rad: ArrayLike,
                         k_r: ArrayLike = 0.0, k_c: ArrayLike = 0.0,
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
    ring = ring.at(f)                                                # the damping law on this grid
    theta = np.atleast_1d(np.asarray(theta_rad, dtype=float))
    k_r = np.broadcast_to(np.asarray(k_r, dtype=complex), f.shape)
    k_c = np.broadcast_to(np.asarray(k_c, dtype=complex), f.shape)
    k = wavenumbers(ring, f, k_r, k_c)
    ru, rb = wave_ratios(ring, f, k, k_r, k_c)
    length = 2.0 * np.pi * ring.radius_m
    e_l = np.exp(-1j * k * length)[..., None, :]                     # (n, 1, 3)
    if infinite:
        e_l = np.zeros_like(e_l)
    y_fwd = state_columns(ring, k, ru, rb, +1)
    y_bwd = state_columns(ring, k, ru, rb, -1)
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


def ring_displacement_response(ring: RingProperties, frequency_hz: ArrayLike, theta_rad: ArrayLike,
                               k_r: ArrayLike = 0.0, k_c: ArrayLike = 0.0,
                               load: str = 'radial') -> tuple[RingResponse, ComplexArray]:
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


def _order_compliance(ring: RingProperties, omega: FloatArray, n: FloatArray, k_r: ComplexArray, k_c: ComplexArray,
                      load: str) -> ComplexArray:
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
    ``scipy.special.zeta(s, q)`` within 1e-15 (``test/model/test_belt.py``), without
    importing scipy.special (slow to import, for every process that evaluates the belt).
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
    value: float = head + total
    return value


def ring_forced_response_fourier(ring: RingProperties, frequency_hz: ArrayLike,
                                 k_r: ArrayLike = 0.0, k_c: ArrayLike = 0.0,
                                 load: str = 'radial', n_max: int = 400, tail: bool = True
                                 ) -> tuple[ComplexArray, ComplexArray]:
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
    ring = ring.at(f)                                                # the damping law on this grid
    omega = angular_frequency(f, STATIC_FREQUENCY_HZ)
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

    k: ComplexArray
    forward: ComplexArray
    backward: ComplexArray
    ratio_u: ComplexArray
    length_m: float


def free_belt_waves(ring: RingProperties, frequency_hz: ArrayLike, k_r: ArrayLike, k_c: ArrayLike,
                    contact_half_angle_rad: float, edge_condition: str = 'clamped') -> FreeBeltWaves:
    """Solve the free belt between the contact edges for a unit outward edge displacement (six-wave method)."""
    if edge_condition not in ('clamped', 'pinned'):
        raise ValueError(f"edge_condition must be 'clamped' or 'pinned', not {edge_condition!r}")
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    ring = ring.at(f)                                                # the damping law on this grid
    k_r = np.broadcast_to(np.asarray(k_r, dtype=complex), f.shape)
    k_c = np.broadcast_to(np.asarray(k_c, dtype=complex), f.shape)
    k = wavenumbers(ring, f, k_r, k_c)
    ru, rb = wave_ratios(ring, f, k, k_r, k_c)
    length = 2.0 * ring.radius_m * (np.pi - contact_half_angle_rad)
    e_l = np.exp(-1j * k * length)[..., None, :]
    y_fwd = state_columns(ring, k, ru, rb, +1)
    y_bwd = state_columns(ring, k, ru, rb, -1)
    rows = [0, 1, 2 if edge_condition == 'clamped' else 5]          # w, u, beta or M
    at0 = np.concatenate([y_fwd[..., rows, :], y_bwd[..., rows, :] * e_l], axis=-1)
    atl = np.concatenate([y_fwd[..., rows, :] * e_l, y_bwd[..., rows, :]], axis=-1)
    system = np.concatenate([at0, atl], axis=-2)
    rhs = np.zeros(f.shape + (6, 1), dtype=complex)
    rhs[..., 0, 0] = 1.0
    rhs[..., 3, 0] = 1.0
    amp = cast(ComplexArray, np.linalg.solve(system, rhs)[..., 0])
    return FreeBeltWaves(k, amp[..., :3], amp[..., 3:], ru, length)
