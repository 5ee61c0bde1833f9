"""Force transmitted to the hub of a loaded tyre per contact-patch displacement (Section 4, Eqs. 49-55).

A loaded tyre rests on a contact patch of length ``l_ct = 2 theta_ct a``.  A
radial displacement ``w_0`` of the patch, positive *into the tyre* (towards the
hub), gives the vertical hub force, positive *towards the hub* (Eq. 49):

``F_s = F_ct + F_b + F_a (+ F_forced) (+ F_circ)``

* contact patch: ``F_ct = 2 K_r l_ct w_0`` (side-walls under the patch);
* free belt (Eq. 50, radial term): ``F_b = -2 K_r a int w cos(theta) d theta`` over
  ``theta_ct .. 2 pi - theta_ct`` with ``w`` the outward radial belt displacement;
  the free belt is the ring of :mod:`.belt` on its side-wall foundation between
  the contact edges, both edges moving with the patch (``w = -w_0``, ``u = 0``,
  and ``beta = 0`` (clamped) or ``M = 0`` (pinned), ``contact.edge_condition``);
* free acoustic wave (A.19, :mod:`.cavity`);
* forced acoustic wave: the ``K_a`` part of ``(2 K_r + K_a)`` in Eq. (50), with
  K_a evaluated for each belt wave inside the sum of Eq. (55) (A.23);
* circumferential term of Eq. (50): ``+2 K_c a int u sin(theta) d theta``,
  always computed, included in the total only if
  ``coupling.include_circumferential_term`` (the paper drops it).

Corrections to the transcription (see docs/reconstruction_choices.md):

* Eq. (50) prints the upper limit ``2(pi - theta_ct)``; the free belt ends at
  ``2 pi - theta_ct`` (``l_b = 2 a (pi - theta_ct)``, also misprinted without a).
* Eq. (51): "k_pc" is k_pb.
* Eq. (53) is right as printed (checked by quadrature in the tests).
* Eq. (55) prints ``F_b = +(2 K_r + K_a) a sum I_p w_p``; Eq. (50) has a minus
  sign.  The physics (an outward belt displacement at theta pulls the hub
  towards theta, whose component towards the hub from the patch is
  ``-cos(theta)``) agrees with Eq. (50); expressed per *inward* patch displacement
  (the belt edges move by ``-w_0``) the two signs coincide, which is what this
  module computes.
* K_r: the side-wall force reaching the hub is the transfer stiffness;
  ``K_r = -K_T[0, 0]`` of :mod:`.sidewall` (whose hub force ``F_y2`` is the
  force *on* the side-wall, opposite to the belt displacement statically), see
  :func:`.belt.belt_foundation`.  The same reading is used for the contact
  patch and the free belt.

Units: every component is N per metre of contact-patch displacement (N/m).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import ArrayLike

from . import belt as beltmod
from . import cavity
from .array_types import ComplexArray, FloatArray
from .parameters import TyreParameters

__all__ = [
    'HubForceSpectrum',
    'HubForceTransfer',
    'free_belt_integrals',
    'hub_force_spectrum',
    'hub_force_transfer',
    'integral_eq53',
]


@dataclass(frozen=True)
class HubForceTransfer:
    """Hub force per contact-patch displacement, N/m, complex arrays of shape (n,).

    ``total`` is the sum of ``contact_patch``, ``free_belt``, ``free_acoustic``,
    ``forced_acoustic`` and, only if ``coupling.include_circumferential_term``
    (``includes_circumferential``), ``circumferential`` (always computed so its
    size can be reported).
    """

    frequency_hz: FloatArray
    contact_patch: ComplexArray
    free_belt: ComplexArray
    free_acoustic: ComplexArray
    forced_acoustic: ComplexArray
    circumferential: ComplexArray
    total: ComplexArray
    includes_circumferential: bool = False


@dataclass(frozen=True)
class HubForceSpectrum:
    """Hub force spectra, N, component-wise, complex arrays of shape (n,).

    Unlike :class:`HubForceTransfer`, ``circumferential`` is the circumferential
    term only when it is part of the total (``coupling.include_circumferential_term``)
    and zeros otherwise, and ``total`` is exactly (bit for bit)
    ``contact_patch + free_belt + free_acoustic + forced_acoustic + circumferential``
    summed in that order, so a consumer of the message can rely on that sum.
    """

    frequency_hz: FloatArray
    contact_patch: ComplexArray
    free_belt: ComplexArray
    free_acoustic: ComplexArray
    forced_acoustic: ComplexArray
    circumferential: ComplexArray
    total: ComplexArray


def integral_eq53(kappa: ArrayLike, theta_ct: float) -> ComplexArray:
    """Eq. (53) as printed: ``I_p = -(alpha (sin + i kappa cos) + (sin - i kappa cos)) / (1 - kappa**2)``.

    ``kappa = k_p a``; ``alpha = exp(-i kappa 2 (pi - theta_ct))`` (Eq. 51 with
    ``l_b = 2 a (pi - theta_ct)``); sin and cos of theta_ct.  Equals
    ``int_{theta_ct}^{2 pi - theta_ct} exp(-i kappa (theta - theta_ct)) cos(theta) d theta``.
    """
    z = np.asarray(kappa, dtype=complex)
    alpha = np.exp(-1j * z * 2.0 * (np.pi - theta_ct))
    s, c = np.sin(theta_ct), np.cos(theta_ct)
    i_p: ComplexArray = -(alpha * (s + 1j * z * c) + (s - 1j * z * c)) / (1.0 - z ** 2)   # Eq. (53)
    return i_p


def free_belt_integrals(kappa: ArrayLike, theta_ct: float) -> tuple[ComplexArray, ComplexArray]:
    """Cos- and sin-weighted integrals of a forward wave over the free belt.

    ``I = int exp(-i kappa (theta - theta_ct)) cos(theta) d theta`` (Eq. 53) and
    ``J = int exp(-i kappa (theta - theta_ct)) sin(theta) d theta`` over
    ``theta_ct .. 2 pi - theta_ct``, from the antiderivatives
    ``exp(-i kappa t)(sin t - i kappa cos t)/(1 - kappa**2)`` and
    ``-exp(-i kappa t)(cos t + i kappa sin t)/(1 - kappa**2)``.
    The backward wave referenced at the far edge has the same I and ``-J``
    (mirror symmetry about theta = pi).
    """
    kappa = np.asarray(kappa, dtype=complex)
    alpha = np.exp(-1j * kappa * 2.0 * (np.pi - theta_ct))
    s, c = np.sin(theta_ct), np.cos(theta_ct)
    den = 1.0 - kappa ** 2
    i_cos = integral_eq53(kappa, theta_ct)
    j_sin = (alpha * (-c + 1j * kappa * s) + (c + 1j * kappa * s)) / den
    return i_cos, j_sin


def _components(tyre: TyreParameters, f: FloatArray,
                found: beltmod.BeltFoundation | None = None) -> HubForceTransfer:
    fe = np.maximum(f, beltmod.STATIC_FREQUENCY_HZ)
    a = tyre.belt.radius_m
    theta_ct = tyre.contact_half_angle_rad
    if found is None:
        found = beltmod.belt_foundation(tyre, f)                    # evaluates the ring at fe itself
    k_r, k_c = found.per_area(tyre.belt.width_m)
    k_hub_r = found.radial_transfer             # K_r at the hub (module docstring)
    k_hub_c = found.circumferential_transfer
    ring = beltmod.ring_properties(tyre.belt, tyre.sidewall).at(f)  # damping law at the requested f (real at 0 Hz)
    waves = beltmod.free_belt_waves(ring, fe, k_r, k_c, theta_ct, tyre.contact.edge_condition)
    i_cos, j_sin = free_belt_integrals(waves.k * a, theta_ct)
    # Unit *outward* edge displacement solved; the patch moves inwards by w_0: factor -1.
    amp = -(waves.forward + waves.backward)                         # (n, 3), radial amplitudes
    sum_w = np.sum(i_cos * amp, axis=-1)
    # Eq. (50) radial term with Eq. (53); minus sign of Eq. (50) (see module docstring).
    free_belt = -2.0 * k_hub_r * a * sum_w
    k_air = cavity.forced_acoustic_stiffness(tyre, fe, waves.k)    # (n, 3), K_a per wave (A.23)
    forced = -a * np.sum(k_air * i_cos * amp, axis=-1)
    # u of forward wave: ratio_u * a_f; backward: -ratio_u * a_b with integral -J -> same sign.
    circ = 2.0 * k_hub_c * a * np.sum(waves.ratio_u * j_sin * amp, axis=-1)
    contact = 2.0 * k_hub_r * tyre.contact.length_m                  # F_ct = 2 K_r l_ct w(0)
    free_ac = cavity.free_acoustic_hub_force(tyre, f)
    total = contact + free_belt + free_ac + forced
    if tyre.coupling.include_circumferential_term:
        total = total + circ
    return HubForceTransfer(f, contact, free_belt, free_ac, forced, circ, total,
                            bool(tyre.coupling.include_circumferential_term))


def hub_force_transfer(tyre: TyreParameters, frequency_hz: ArrayLike, chunk_size: int | None = None,
                       foundation: beltmod.BeltFoundation | None = None) -> HubForceTransfer:
    """Hub force per contact-patch displacement of ``tyre`` at ``frequency_hz`` (Hz, >= 0), N/m.

    At 0 Hz the static limit is returned (the structural parts are evaluated
    at :data:`.belt.STATIC_FREQUENCY_HZ`; the acoustic parts vanish as omega**2).
    ``chunk_size``, if given, evaluates at most that many frequencies at a time
    (each frequency is independent), which bounds the working memory of a long
    grid (about 2.5 kB per frequency in one pass).  ``foundation``: :func:`.belt.belt_foundation`
    of ``tyre`` at these frequencies, if already computed (e.g. for the line mobilities too; then
    in one pass).
    """
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float)).reshape(-1)
    if f.size and (not np.all(np.isfinite(f)) or np.any(f < 0)):
        raise ValueError('frequency_hz must be finite and >= 0 Hz')
    if foundation is not None or chunk_size is None or f.size <= chunk_size:
        return _components(tyre, f, foundation)
    parts = [_components(tyre, f[i:i + chunk_size]) for i in range(0, f.size, chunk_size)]
    arrays = {fl.name: np.concatenate([getattr(p, fl.name) for p in parts])
              for fl in fields(HubForceTransfer) if fl.name != 'includes_circumferential'}
    return HubForceTransfer(**arrays, includes_circumferential=parts[0].includes_circumferential)


def hub_force_spectrum(transfer: HubForceTransfer, displacement_m: ArrayLike) -> HubForceSpectrum:
    """Hub force spectra (N) for the contact-patch displacement spectrum ``displacement_m`` (m, shape (n,))."""
    x = np.asarray(displacement_m)
    if x.shape != transfer.frequency_hz.shape:
        raise ValueError(f'displacement_m has shape {x.shape}; the transfer has {transfer.frequency_hz.shape}')
    contact, belt, free_ac, forced = (getattr(transfer, name) * x for name in
                                      ('contact_patch', 'free_belt', 'free_acoustic', 'forced_acoustic'))
    circ = transfer.circumferential * x if transfer.includes_circumferential else np.zeros_like(contact)
    total = contact + belt + free_ac + forced + circ        # the exact sum the message documents
    return HubForceSpectrum(frequency_hz=transfer.frequency_hz, contact_patch=contact, free_belt=belt,
                            free_acoustic=free_ac, forced_acoustic=forced, circumferential=circ, total=total)
