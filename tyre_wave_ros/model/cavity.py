"""The air cavity of the tyre (paper Appendix A): cross-section, free and forced acoustic waves.

The cavity is a torus of cross-section A (Fig. 22: two circular side-wall
segments and a central rectangle, A.1-A.3) and mean acoustic radius ``a_a``.
The air is a one-dimensional acoustic waveguide around the circumference,
driven by the change of cross-section ``dA/dw`` with the belt's radial
displacement ``w`` (A.4-A.8).

Corrections to the transcription (each also noted beside the code):

* A.9: printed ``k_a**2 = omega**2 gamma P / rho``; dimensionally it is
  ``k_a = omega / c_0`` with ``c_0**2 = gamma P / rho``.
* A.14: printed ``exp(-i k_a c) + alpha**2 exp(i k_a c)``; A.11
  (``u_ab = -u_aa alpha**2``) gives a minus sign.  A.16 (pressure) is then right
  as printed and so are A.17-A.19.
* A.17-A.19: ``k_a a`` is read as ``k_a a_a`` with the acoustic radius ``a_a``
  (A.10: ``c = a_a theta``); the pressure integral is taken over the same radius.
* A.20 lacks its exponentials; A.22-A.23 follow from the full cavity pressure
  of A.5-A.6 (``p = -gamma P (w dA/(A dw) + du_a/dc)``), which gives A.22 as
  printed (using A.15 alone would not).
* Losses: complex bulk modulus ``gamma P (1 + i eta_a)``, so ``Im k_a < 0``; with
  ``damping.law: causal`` the bulk modulus follows the causal relaxation law of
  :mod:`.damping` instead (frequency dependent, real at 0 Hz).

Pressure in ``gamma P``: absolute (gauge + ambient; default, physically
right) or gauge (the paper's P), ``cavity.pressure_reference``.  The density
is ``rho = P_abs / (R T)`` in both cases, so with absolute pressure
``c_0 = sqrt(gamma R T)`` (343 m/s at 20 C) whatever the inflation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .array_types import ComplexArray, FloatArray
from .damping import damped_modulus
from .parameters import PAPER_DAMPING, DampingParameters, TyreParameters

__all__ = [
    'GAS_CONSTANT_AIR_J_PER_KG_K',
    'CavityAir',
    'cavity_air',
    'cross_section_area',
    'cross_section_area_derivative',
    'forced_acoustic_stiffness',
    'free_acoustic_hub_force',
    'fractional_area_derivative',
]

#: Specific gas constant of dry air, J/(kg K).
GAS_CONSTANT_AIR_J_PER_KG_K = 287.05


def cross_section_area(sidewall_length_m: float, half_angle_rad: ArrayLike, belt_width_m: float) -> FloatArray | float:
    """Cavity cross-section A = A_1 + A_2, m^2 (A.1-A.3).

    ``A_1 = a_s**2 (2 phi_s - sin 2 phi_s)`` (two circular segments of the
    side-wall arcs, radius ``a_s = l_s / (2 phi_s)``), ``A_2 = w_s b`` with the
    side-wall height (chord) ``w_s = l_s sin(phi_s) / phi_s`` (A.2a,b).
    ``half_angle_rad`` may be an array.
    """
    phi = np.asarray(half_angle_rad, dtype=float)
    a_s = sidewall_length_m / (2.0 * phi)                                # A.2a
    w_s = sidewall_length_m * np.sin(phi) / phi                          # A.2b
    area: FloatArray | float = a_s ** 2 * (2.0 * phi - np.sin(2.0 * phi)) + w_s * belt_width_m   # A.1 + A.3
    return area


def cross_section_area_derivative(sidewall_length_m: float, half_angle_rad: float, belt_width_m: float) -> float:
    """``dA/dw`` (m) of the cross-section with the side-wall height w_s, at constant l_s (A.4).

    ``dA/dw = (dA_1/dphi_s) / (dw_s/dphi_s) + b`` with
    ``dA_1/dphi_s = l_s**2/(2 phi_s**2) (sin(2 phi_s)/phi_s - 1 - cos(2 phi_s))`` and
    ``dw_s/dphi_s = l_s (phi_s cos(phi_s) - sin(phi_s)) / phi_s**2``.
    ``w`` is positive outwards (A.4: the rectangle contributes +b).
    """
    ls, phi = sidewall_length_m, half_angle_rad
    da1 = ls ** 2 / (2.0 * phi ** 2) * (np.sin(2.0 * phi) / phi - 1.0 - np.cos(2.0 * phi))   # A.4
    dws = ls * (phi * np.cos(phi) - np.sin(phi)) / phi ** 2                                 # A.4
    return float(da1 / dws + belt_width_m)


def fractional_area_derivative(tyre: TyreParameters) -> float:
    """``dA / (A dw)``, 1/m, for ``tyre`` (A.4 divided by A.3)."""
    sw, b = tyre.sidewall, tyre.belt.width_m
    return (cross_section_area_derivative(sw.length_m, sw.half_angle_rad, b)
            / float(cross_section_area(sw.length_m, sw.half_angle_rad, b)))


@dataclass(frozen=True)
class CavityAir:
    """Air properties used in Appendix A.

    Attributes
    ----------
    bulk_modulus_pa : complex
        ``gamma P (1 + i eta_a)`` with P absolute or gauge (schema), Pa: the paper's value
        (:meth:`bulk_modulus_at` applies the damping law).
    density_kg_per_m3 : float
        ``rho = P_abs / (R T)``.
    sound_speed_m_per_s : float
        Lossless ``c_0 = sqrt(Re(bulk) / rho)``.
    acoustic_radius_m : float
        ``a_a`` (A.10).
    damping : DampingParameters
        The damping law of the bulk modulus.
    """

    bulk_modulus_pa: complex
    density_kg_per_m3: float
    sound_speed_m_per_s: float
    acoustic_radius_m: float
    damping: DampingParameters = PAPER_DAMPING

    def bulk_modulus_at(self, frequency_hz: ArrayLike) -> complex | ComplexArray:
        """Return the bulk modulus under the damping law at ``frequency_hz`` (Hz), Pa: the paper's value or an array."""
        return damped_modulus(self.bulk_modulus_pa, frequency_hz, self.damping)

    def wavenumber(self, frequency_hz: ArrayLike) -> ComplexArray:
        """Acoustic wavenumber ``k_a = omega sqrt(rho / (gamma P (1 + i eta_a)))``, 1/m, ``Im k_a <= 0`` (A.9)."""
        omega = 2.0 * np.pi * np.asarray(frequency_hz, dtype=float)
        # A.9 corrected: k_a = omega / c_0, c_0**2 = gamma P / rho (printed inverted)
        k_a: ComplexArray = omega * np.sqrt(self.density_kg_per_m3 / self.bulk_modulus_at(frequency_hz))
        return k_a


def cavity_air(tyre: TyreParameters) -> CavityAir:
    """Return the cavity air of ``tyre`` (pressure reference, temperature and loss from the schema)."""
    cav = tyre.cavity
    p_abs = tyre.pressure_pa + cav.ambient_pressure_pa
    p = p_abs if cav.pressure_reference == 'absolute' else tyre.pressure_pa
    rho = p_abs / (GAS_CONSTANT_AIR_J_PER_KG_K * cav.air_temperature_k)
    bulk = cav.adiabatic_index * p * (1.0 + 1j * cav.loss_factor)
    return CavityAir(bulk, rho, float(np.sqrt(cav.adiabatic_index * p / rho)), tyre.acoustic_radius_m, tyre.damping)


def free_acoustic_hub_force(tyre: TyreParameters, frequency_hz: ArrayLike) -> ComplexArray:
    """Hub force of the free acoustic wave per contact-patch displacement, N/m, shape (n,) (A.19).

    ``F_a / w_0 = -l_ct b (dA/(A dw)) gamma P (k_a a_a)**2 / (1 - (k_a a_a)**2)``: the
    contact patch (length l_ct, displacement w_0 into the tyre) pushes the air
    volume ``w_0 l_ct dA/dw`` into the two acoustic waves (A.12), which are zero
    at the far side (A.11, symmetry); the pressure weighted by ``cos(theta)`` over
    the circumference (A.17-A.18) gives a single resonance at ``k_a a_a = 1``.
    Sign as printed in A.19 (the component of Eq. 49).
    """
    air = cavity_air(tyre)
    kappa = air.wavenumber(frequency_hz) * air.acoustic_radius_m          # A.18-A.19: k_a a -> k_a a_a
    force: ComplexArray = (-tyre.contact.length_m * tyre.belt.width_m * fractional_area_derivative(tyre)
                           * air.bulk_modulus_at(frequency_hz) * kappa ** 2 / (1.0 - kappa ** 2))     # A.19
    return force


def forced_acoustic_stiffness(tyre: TyreParameters, frequency_hz: ArrayLike,
                              belt_wavenumber_per_m: ArrayLike) -> ComplexArray:
    """Air stiffness per length of belt K_a (N/m^2) for belt waves of wavenumber k_p (A.20-A.23).

    A belt wave ``w_p exp(-i k_p c)`` forces ``u_a`` through A.8:
    ``(k_a**2 - k_p**2) u_ap = i k_p w_p dA/(A dw)`` (A.21); the full pressure of
    A.5-A.6, ``p = -gamma P (w dA/(A dw) + du_a/dc)``, gives
    ``p_ap = -gamma P k_a**2/(k_a**2 - k_p**2) dA/(A dw) w_p = -omega**2 rho/(k_a**2 - k_p**2) dA/(A dw) w_p``
    (A.22), and ``K_a = -p_ap b / w_p`` (the restoring stiffness, A.23 as printed).

    Parameters
    ----------
    belt_wavenumber_per_m : ndarray, shape (n, m)
        Wavenumbers of the belt waves (one row per frequency).

    Returns
    -------
    ndarray, shape (n, m), complex, N/m^2.
    """
    air = cavity_air(tyre)
    k_a = air.wavenumber(frequency_hz)[..., None]
    k_p = np.asarray(belt_wavenumber_per_m)
    bulk = air.bulk_modulus_at(frequency_hz)
    bulk = bulk if np.ndim(bulk) == 0 else np.asarray(bulk)[..., None]
    # omega**2 rho = gamma P (1 + i eta_a) k_a**2 exactly, which keeps the loss consistent.
    stiffness: ComplexArray = (bulk * k_a ** 2 * tyre.belt.width_m * fractional_area_derivative(tyre)
                               / (k_a ** 2 - k_p ** 2))                                     # A.23
    return stiffness
