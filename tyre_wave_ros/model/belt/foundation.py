"""The side-wall foundation of the belt and the dominant belt wavenumber of Section 3.3.

The belt sees each side-wall's input stiffness (radial: the side-wall of
Section 2, :mod:`tyre_wave_ros.model.sidewall`, optionally modified by the belt
wavenumber and width-averaged, :mod:`~tyre_wave_ros.model.averaging`;
circumferential: the edge-sheared strip of Section 3,
:mod:`~tyre_wave_ros.model.strip`); the hub receives the transfer stiffness.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..array_types import ComplexArray, FloatArray
from ..averaging import vertical_sidewall_stiffness
from ..parameters import SidewallParameters, TyreParameters
from ..sidewall import sidewall_wavenumbers
from ..strip import sidewall_circumferential_stiffness
from .ring import STATIC_FREQUENCY_HZ, RingProperties, ring_properties, wave_ratios, wavenumbers

__all__ = [
    'KX_P_TANGENTIAL',
    'KX_SIGMA',
    'KX_S_NONE',
    'KX_S_TRAVELLING',
    'BeltFoundation',
    'belt_foundation',
    'dominant_belt_wavenumber',
    'sidewall_pair',
]

#: Constants of the continuous dominant-wavenumber rule (:func:`dominant_belt_wavenumber`,
#: docs/belt.md "Dominant belt wavenumber"): score ``s = |Im k|/|Re k| + KX_P_TANGENTIAL T``
#: (``T`` the tangential share ``|u/w|**2/(1 + |u/w|**2)``); ranking temperature ``KX_SIGMA``;
#: a wave counts fully as travelling at ``s <= KX_S_TRAVELLING``, not at all at ``s >= KX_S_NONE``.
KX_P_TANGENTIAL = 0.3
KX_SIGMA = 0.02
KX_S_TRAVELLING = 0.5
KX_S_NONE = 1.0


def _smooth_step(x: FloatArray) -> FloatArray:
    """C-infinity step: 0 for ``x <= 0``, 1 for ``x >= 1``, ``e(x)/(e(x) + e(1-x))`` between, ``e(x) = exp(-1/x)``."""
    x = np.clip(x, 0.0, 1.0)
    with np.errstate(divide='ignore', over='ignore'):
        a = np.where(x > 0, np.exp(-1.0 / np.where(x > 0, x, 1.0)), 0.0)
        b = np.where(x < 1, np.exp(-1.0 / np.where(x < 1, 1.0 - x, 1.0)), 0.0)
    step: FloatArray = a / (a + b)
    return step


def dominant_belt_wavenumber(ring: RingProperties, frequency_hz: ArrayLike,
                             k_r: ArrayLike = 0.0, k_c: ArrayLike = 0.0) -> FloatArray:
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
    radial wave: the threshold of a discrete choice).  Hence k_x is exactly 0 where
    no root travels (below the belt cut-on, about 50 Hz), rises smoothly
    through the cut-on, and is a smooth function of frequency and of every tyre
    parameter, symmetric in the three roots (independent of their sorting), a
    pure function of (tyre, f) (no frequency grid, no root tracking).  As
    ``sigma -> 0`` and the two thresholds meet, it is the discrete choice of
    one root, which jumps.

    Why these constants (docs/belt.md): ``KX_S_NONE = 1`` keeps the
    complex near-field pairs (``k`` and ``-conj(k)``, ``q`` = 1.00-1.10 for the
    Table 1 tyre up to 110 Hz, 2.4 for the default tyre) out: a discrete rule with
    ``q < 1`` takes such a pair for 0.045 Hz near 107.7 Hz (k_x 4.3 -> 11.36 -> 4.3).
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
    k_x: FloatArray = np.sum(rank * travels * np.abs(k.real), axis=-1)
    return k_x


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

    radial_input: ComplexArray
    circumferential_input: ComplexArray
    radial_transfer: ComplexArray
    circumferential_transfer: ComplexArray
    belt_wavenumber_per_m: FloatArray

    def per_area(self, width_m: float) -> tuple[ComplexArray, ComplexArray]:
        """Return the belt foundation ``(2 K_r / b, 2 K_c / b)``, N/m^3."""
        return 2.0 * self.radial_input / width_m, 2.0 * self.circumferential_input / width_m


def sidewall_pair(sw: SidewallParameters, f: FloatArray, model: str, k_x: FloatArray,
                  free_wavenumbers: ComplexArray | None = None
                  ) -> tuple[ComplexArray, ComplexArray, ComplexArray, ComplexArray]:
    """Radial (vertical [0, 0]) input/hub and circumferential input/hub stiffness, N/m^2, each (n,).

    Hub sign: :mod:`.sidewall` returns ``F_y2``, the force on the side-wall at the
    hub, which is opposite to the belt displacement statically; the force
    delivered *to the hub* is ``-K_T[0, 0]``.  The strip's ``K_T`` of Eq. (48b) is
    already the force delivered to the fixed edge (``S_s / l_s`` statically).
    Both hub stiffnesses are therefore positive-real in the static limit (tested).
    ``free_wavenumbers``: the side-wall roots of Eq. (2) at ``f`` if already computed (not recomputed).
    """
    kx = None if model == 'plain' else k_x
    k_in, k_tr = vertical_sidewall_stiffness(sw, f, model=model, belt_wavenumber_per_m=kx,
                                             free_wavenumbers=free_wavenumbers)
    k_c_in, k_c_tr = sidewall_circumferential_stiffness(sw, f, belt_wavenumber_per_m=0.0 if kx is None else kx)
    return k_in, -k_tr, np.asarray(k_c_in), np.asarray(k_c_tr)


def belt_foundation(tyre: TyreParameters, frequency_hz: ArrayLike) -> BeltFoundation:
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

    The ring is evaluated at ``max(f, STATIC_FREQUENCY_HZ)``.  With the paper's damping law so
    is the side-wall; with the causal law the side-wall (which solves 0 Hz exactly) and the
    ring's moduli are evaluated at the requested frequencies, so that at 0 Hz the moduli, and
    with them the static stiffness, are real (the causal loss factor at 1e-3 Hz is not 0).
    """
    f_requested = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    f = np.maximum(f_requested, STATIC_FREQUENCY_HZ)
    sw = tyre.sidewall
    f_sw = f_requested if sw.damping.causal else f
    ring = ring_properties(tyre.belt, sw).at(f_requested)
    b = tyre.belt.width_m
    zero = np.zeros_like(f)
    k_free = sidewall_wavenumbers(sw, f_sw)                         # roots of Eq. (2), once for every model
    plain = sidewall_pair(sw, f_sw, 'plain', zero, k_free)
    k_x = dominant_belt_wavenumber(ring, f, 2 * plain[0] / b, 2 * plain[2] / b)
    results = {'plain': plain}
    for model in (tyre.coupling.belt_sidewall_stiffness, tyre.coupling.hub_sidewall_stiffness):
        if model not in results:
            results[model] = sidewall_pair(sw, f_sw, model, k_x, k_free)
    on_belt = results[tyre.coupling.belt_sidewall_stiffness]
    on_hub = results[tyre.coupling.hub_sidewall_stiffness]
    return BeltFoundation(on_belt[0], on_belt[2], on_hub[1], on_hub[3], k_x)
