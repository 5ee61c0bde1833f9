"""Mobilities of the unloaded tyre's belt on its side-wall foundation (Section 5.2-5.3, Figs. 15-19).

Line mobilities of the one-dimensional belt (:func:`belt_line_mobilities`) and
point mobilities with cross-belt modes, an approximation of ours
(:func:`belt_point_mobilities`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..array_types import ComplexArray, FloatArray
from ..damping import damped_modulus
from ..parameters import TyreParameters
from .foundation import BeltFoundation, belt_foundation
from .response import ring_forced_response
from .ring import ring_properties

__all__ = ['BeltLineMobilities', 'BeltPointMobilities', 'belt_line_mobilities', 'belt_point_mobilities']

@dataclass(frozen=True)
class BeltLineMobilities:
    """Line mobilities of Section 5.2 (Figs. 15-17), m^2/(N s), shape (n,).

    ``v / f`` with f the line force per metre of belt width (N/m) and v the
    velocity (m/s) of the belt centre line in the direction of the force (radial
    outwards, tangential towards +c); the transfer is the radial velocity at
    ``theta = pi`` (radially outwards there).
    """

    frequency_hz: FloatArray
    radial_input: ComplexArray
    radial_transfer_180deg: ComplexArray
    tangential_input: ComplexArray


def belt_line_mobilities(tyre: TyreParameters, frequency_hz: ArrayLike,
                         foundation: BeltFoundation | None = None) -> BeltLineMobilities:
    """Radial input, radial transfer to 180 deg and tangential input line mobility of the unloaded tyre."""
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    if foundation is None:
        foundation = belt_foundation(tyre, f)
    ring = ring_properties(tyre.belt, tyre.sidewall)
    k_r, k_c = foundation.per_area(tyre.belt.width_m)
    iw = 1j * 2.0 * np.pi * f
    rad = ring_forced_response(ring, f, np.array([0.0, np.pi]), k_r, k_c, 'radial')
    tan = ring_forced_response(ring, f, np.array([0.0]), k_r, k_c, 'tangential')
    return BeltLineMobilities(f, iw * rad.w_m[:, 0], iw * rad.w_m[:, 1], iw * tan.u_m[:, 0])


# ---------------------------------------------------------------------------
# Point mobilities with cross-belt modes (Section 5.3, Figs. 18-19): an approximation
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class BeltPointMobilities:
    """Radial point mobilities of the unloaded tyre, m/(N s), shape (n,) (approximate model).

    Attributes
    ----------
    input, transfer_180deg :
        Radial velocity per radial point force (N) at ``theta = 0`` and ``theta = pi``,
        both at the cross-belt position ``z`` of the force.
    cut_on_hz :
        Rough cut-on estimate of each cross-belt mode m = 0..m_max, Hz: the
        breathing (n = 0, k = 0) frequency of mode m with the side-wall stiffness
        at the first frequency of the grid.
    """

    frequency_hz: FloatArray
    input: ComplexArray
    transfer_180deg: ComplexArray
    cut_on_hz: FloatArray


def belt_point_mobilities(tyre: TyreParameters, frequency_hz: ArrayLike, m_max: int = 7,
                          offset_fraction: float = 0.1, foundation: BeltFoundation | None = None
                          ) -> BeltPointMobilities:
    """Radial point input and 180 deg transfer mobility with cross-belt modes m <= m_max (Section 5.3).

    **An approximation of ours**: Part 1's cross-belt model is not available,
    and the paper calls its own mode shapes simple and their cut-on frequencies
    inaccurate.  Across the width ``-b/2 <= z <= b/2`` the radial motion is
    expanded in the free-edge modes ``phi_0 = 1``, ``phi_m = sqrt(2) cos(m pi (z + b/2)/b)``
    (``(1/b) int phi_m**2 dz = 1``), each uncoupled from the others.  Mode m is
    the ring of :func:`ring_forced_response` with, added to the radial equation,

    * cross-belt tension and Timoshenko-corrected bending
      ``N_z k_m**2 + B_z k_m**4 / (1 + B_z k_m**2 / S_z)``, ``k_m = m pi / b``,
      ``N_z = P a_s`` (Table 3), ``S_z = G_z t``;
    * the plate coupling ``2 H k_m**2 w''`` with ``H = sqrt(B_c B_z)``;
    * the side-wall foundation at the two edges projected on the mode:
      ``sum_edges K_r phi_m(+-b/2)**2 / b``, i.e. ``2 K_r / b`` for m = 0 and
      ``4 K_r / b`` for m >= 1 (off-diagonal edge coupling neglected);
      circumferential likewise.

    The force and the response are at ``z = offset_fraction * b`` from the centre
    line (the paper: b/10, so that all modes are excited).  The point mobility is
    ``sum_m phi_m(z)**2 / b * Y_m`` with ``Y_m`` the line mobility of mode m.
    The in-plane cross shear of the belt (no parameter in Table 3) is neglected.
    """
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    if foundation is None:
        foundation = belt_foundation(tyre, f)
    bt, sw = tyre.belt, tyre.sidewall
    b = bt.width_m
    ring0 = ring_properties(bt, sw).at(f)                        # the damping law on this grid

    def law(paper_value: complex, tension: bool = False) -> complex | ComplexArray:
        return damped_modulus(paper_value, f, bt.damping, tension)

    eta_bs = 1 + 1j * bt.loss_factor_bending_shear
    b_z = law(bt.bending_stiffness_transverse_n_m * eta_bs)
    s_z = law(bt.shear_modulus_transverse_pa * bt.thickness_m * eta_bs)
    n_z = law(sw.pressure_pa * sw.radius_m * (1 + 1j * bt.loss_factor_tension), tension=True)  # Table 3: N_z = P a_s
    h_twist = law(np.sqrt(bt.bending_stiffness_circumferential_n_m * bt.bending_stiffness_transverse_n_m) * eta_bs)
    z = offset_fraction * b
    iw = 1j * 2.0 * np.pi * f
    y_in = np.zeros(f.shape, dtype=complex)
    y_tr = np.zeros(f.shape, dtype=complex)
    cut_on = []
    for m in range(m_max + 1):                      # a handful of cross-belt modes (loop allowed)
        km = m * np.pi / b
        phi2 = 1.0 if m == 0 else 2.0 * np.cos(m * np.pi * (z + b / 2) / b) ** 2
        edge = 1.0 if m == 0 else 2.0
        extra = n_z * km ** 2 + b_z * km ** 4 / (1 + b_z * km ** 2 / s_z)
        ring = dataclasses.replace(ring0, cross_twist_n_per_m=2.0 * h_twist * km ** 2)
        k_r = edge * 2.0 * foundation.radial_input / b + extra
        k_c = edge * 2.0 * foundation.circumferential_input / b
        r = ring_forced_response(ring, f, np.array([0.0, np.pi]), k_r, k_c, 'radial')
        y_in = y_in + phi2 / b * iw * r.w_m[:, 0]
        y_tr = y_tr + phi2 / b * iw * r.w_m[:, 1]
        # k = 0 breathing frequency of mode m (static foundation): mu w**2 = A/a**2 - P/a + k_r
        first = (np.ravel(x)[0] for x in (extra, ring0.axial_n_per_m))   # at the first frequency (causal law: arrays)
        extra_0, axial_0 = next(first), next(first)
        k_static = (edge * 2.0 * foundation.radial_input[0] / b + extra_0).real
        om2 = (axial_0.real / ring0.radius_m ** 2 - ring0.pressure_pa / ring0.radius_m
               + k_static) / ring0.mass_per_area_kg_per_m2
        cut_on.append(np.sqrt(max(om2, 0.0)) / (2 * np.pi))
    return BeltPointMobilities(f, y_in, y_tr, np.array(cut_on))
