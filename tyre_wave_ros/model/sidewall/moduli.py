"""The side-wall's complex moduli, its end frames and boundary rows, and the stiffness it yields.

Shared by every solution path of the package (:mod:`.wave_solution`,
:mod:`.blocks`, :mod:`.state_space`): the lossy moduli of a
:class:`~tyre_wave_ros.model.parameters.SidewallParameters`, the frequency
check, the Cartesian transforms of Eqs. (13) and (15), the rotational boundary
rows of Eqs. (18)-(20) and the :class:`SidewallStiffness` result.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..array_types import ComplexArray, FloatArray
from ..damping import damped_modulus_omega
from ..parameters import PAPER_DAMPING, DampingParameters, SidewallParameters
from ..wave_equation import WaveConstants, angular_frequency, normalised_constants

__all__ = [
    'SidewallModuli',
    'SidewallStiffness',
    'as_complex',
    'checked_frequencies',
    'end_transforms',
    'per_frequency',
    'rotation_row',
    'sidewall_moduli',
    'wave_constants',
]


@dataclass(frozen=True)
class SidewallStiffness:
    """Side-wall dynamic stiffness per unit length of belt.

    Attributes
    ----------
    frequency_hz:
        Shape ``(n_freq,)``, Hz.
    input_n_per_m2:
        ``K_in[n, i, j]``: force per length at the belt end in direction ``i`` per unit belt
        displacement in direction ``j``; 0 = vertical ``y``, 1 = horizontal ``z``.
        Shape ``(n_freq, 2, 2)``, complex, N/m^2.
    transfer_n_per_m2:
        ``K_T[n, i, j]``: force per length at the hub (Eqs. 15, 34), same layout.
    """

    frequency_hz: FloatArray
    input_n_per_m2: ComplexArray
    transfer_n_per_m2: ComplexArray

    @property
    def vertical_input(self) -> ComplexArray:
        """Vertical input stiffness ``F_y1 / w_y1``, shape ``(n_freq,)``, N/m^2."""
        return self.input_n_per_m2[:, 0, 0]

    @property
    def vertical_transfer(self) -> ComplexArray:
        """Vertical transfer stiffness ``F_y2 / w_y1``, shape ``(n_freq,)``, N/m^2."""
        return self.transfer_n_per_m2[:, 0, 0]

    @property
    def horizontal_input(self) -> ComplexArray:
        """Horizontal input stiffness ``F_z1 / u_z1``, shape ``(n_freq,)``, N/m^2."""
        return self.input_n_per_m2[:, 1, 1]

    @property
    def horizontal_transfer(self) -> ComplexArray:
        """Horizontal transfer stiffness ``F_z2 / u_z1``, shape ``(n_freq,)``, N/m^2."""
        return self.transfer_n_per_m2[:, 1, 1]


@dataclass(frozen=True)
class SidewallModuli:
    """Complex moduli and geometry of a side-wall (lossy values, SI units).

    With the paper's law (``damping.law: loss_factor``) the four lossy moduli are complex numbers,
    the same at every frequency.  With the causal law they depend on frequency: the fields
    hold the paper's values until :meth:`at` binds them to the angular frequencies of a
    solution, where they become arrays of shape ``(n,)``; every solution path calls
    :meth:`at` with its own frequencies (a no-op for the paper's law).
    """

    radius_m: float
    length_m: float
    shear: complex | ComplexArray          # S_s (1 + i eta_shear), N/m
    bending: complex | ComplexArray        # B_s (1 + i eta_bending), N m
    axial: complex | ComplexArray          # A_s (1 + i eta_axial), N/m
    tension: complex | ComplexArray        # N_s (1 + i eta_tension), N/m
    pressure_radius: float  # P a_s, N/m
    mass_per_area: float    # mu_s, kg/m^2
    rotational_inertia: float  # I_s = mu_s t_s^2/12, kg
    contact_angle_rad: float   # phi_1
    hub_angle_rad: float       # phi_2
    belt_end_condition: str
    belt_end_rotational_stiffness: float
    hub_end_condition: str
    hub_end_rotational_stiffness: float
    damping: DampingParameters = PAPER_DAMPING
    #: The paper's (shear, bending, axial, tension) once the fields are bound to frequencies by :meth:`at`.
    paper_moduli: tuple[complex, complex, complex, complex] | None = None

    def at(self, omega: ArrayLike) -> SidewallModuli:
        """Return the moduli at the angular frequencies ``omega`` (rad/s, shape ``(n,)``) of the damping law.

        The paper's law: ``self``.  The causal law (:func:`.damping.damped_modulus_omega`): a copy
        whose shear, bending, axial and tension are ``(n,)`` arrays (real at ``omega = 0``),
        always computed from the paper's values, so binding a bound copy again is safe.
        """
        if not self.damping.causal:
            return self
        paper = self.paper_moduli or (complex(self.shear), complex(self.bending), complex(self.axial),
                                      complex(self.tension))
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        shear, bending, axial, tension = (np.asarray(damped_modulus_omega(x, w, self.damping, tension=i == 3),
                                                     dtype=complex) for i, x in enumerate(paper))
        return dataclasses.replace(self, shear=shear, bending=bending, axial=axial, tension=tension,
                                   paper_moduli=paper)


def per_frequency(value: complex | ComplexArray, ndim: int) -> complex | ComplexArray:
    """Return a modulus ready to broadcast against arrays of ``ndim`` axes whose first axis is frequency.

    A scalar (the paper's law) is returned as it is; an ``(n,)`` array (the causal law, bound by
    :meth:`SidewallModuli.at`) gets ``ndim - 1`` trailing axes of length 1.
    """
    if np.ndim(value) == 0:
        return value
    out: ComplexArray = np.reshape(value, np.shape(value) + (1,) * (ndim - 1))
    return out


def as_complex(value: complex | ComplexArray) -> complex | ComplexArray:
    """``complex(value)`` for a scalar modulus, the complex array for a bound one."""
    if np.ndim(value) == 0:
        return complex(value)
    return np.asarray(value, dtype=complex)


def sidewall_moduli(sw: SidewallParameters, length_m: float | None = None) -> SidewallModuli:
    """Return the complex moduli of ``sw`` (loss factors from the schema), the paper's values.

    ``length_m`` overrides the arc length in the boundary problem only (radius,
    angles and wavenumbers unchanged); used by the width-fluctuation average.
    ``sw.damping`` travels with them: :meth:`SidewallModuli.at` applies its law.
    """
    return SidewallModuli(
        radius_m=sw.radius_m,
        length_m=sw.length_m if length_m is None else float(length_m),
        shear=sw.shear_stiffness_n_per_m * (1 + 1j * sw.loss_factor_shear),
        bending=sw.bending_stiffness_n_m * (1 + 1j * sw.loss_factor_bending),
        axial=sw.axial_stiffness_n_per_m * (1 + 1j * sw.loss_factor_axial),
        tension=sw.tension_n_per_m * (1 + 1j * sw.loss_factor_tension),
        pressure_radius=sw.pressure_pa * sw.radius_m,
        mass_per_area=sw.mass_per_area_kg_per_m2,
        rotational_inertia=sw.rotational_inertia_kg,
        contact_angle_rad=sw.contact_angle_rad,
        hub_angle_rad=sw.hub_angle_rad,
        belt_end_condition=sw.belt_end_condition,
        belt_end_rotational_stiffness=sw.belt_end_rotational_stiffness_n_per_rad,
        hub_end_condition=sw.hub_end_condition,
        hub_end_rotational_stiffness=sw.hub_end_rotational_stiffness_n_per_rad,
        damping=sw.damping,
    )


def checked_frequencies(frequency_hz: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Return ``frequency_hz`` as a 1-D float array (Hz) and its angular frequency (rad/s).

    Raises
    ------
    ValueError
        Not 1-D, not finite or negative.
    """
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    if f.ndim != 1 or np.any(~np.isfinite(f)) or np.any(f < 0):
        raise ValueError('frequency_hz must be a 1-D array of finite frequencies >= 0 Hz')
    return f, angular_frequency(f)


def wave_constants(m: SidewallModuli, omega: FloatArray) -> WaveConstants:
    """Return the non-dimensional constants of Eq. (2) of the side-wall at ``omega`` (rad/s)."""
    m = m.at(omega)
    return normalised_constants(m.radius_m, m.shear, m.tension, m.pressure_radius, m.axial, m.bending,
                                m.mass_per_area, m.rotational_inertia, omega)


def end_transforms(m: SidewallModuli) -> tuple[FloatArray, FloatArray]:
    """Return the 2x2 transforms between the Cartesian (y, z) and the side-wall (w, u) frames.

    ``Phi_1`` at the belt end (Eq. 13; its own inverse) and ``Phi_2`` at the hub (Eq. 15).
    """
    c1, s1 = math.cos(m.contact_angle_rad), math.sin(m.contact_angle_rad)
    c2, s2 = math.cos(m.hub_angle_rad), math.sin(m.hub_angle_rad)
    phi1 = np.array([[-c1, s1], [s1, c1]])                                     # Eq. (13), Phi_1 = Phi_1^-1
    phi2 = np.array([[c2, s2], [s2, -c2]])                                     # Eq. (15)
    return phi1, phi2


def rotation_row(condition: str, spring: float, bending: complex | ComplexArray, beta: ComplexArray,
                 dbeta: ComplexArray, end: str) -> ComplexArray:
    """Row of the rotational boundary condition from the ``beta`` and ``beta'`` rows.

    The paper's moment at the ends is ``M = B_s beta'`` (Eq. 18).  An elastic
    rotational spring ``k`` (N/rad per width) gives ``B beta'(0) = k beta(0)``
    at the belt end and ``B beta'(l_s) = -k beta(l_s)`` at the hub end
    (both from the boundary terms of the strain energy, so the spring is passive).
    """
    if end == 'belt':
        if condition == 'free':
            return dbeta                                                      # Eq. (18): beta'(0) = 0
        if condition == 'clamped':
            return beta
        if condition == 'elastic':
            return bending * dbeta - spring * beta
    else:
        if condition == 'clamped':
            return beta                                                       # Eq. (19): beta(l_s) = 0
        if condition == 'pinned':
            return dbeta
        if condition == 'elastic':
            return bending * dbeta + spring * beta
    raise ValueError(f'unknown {end}-end rotational condition {condition!r}')
