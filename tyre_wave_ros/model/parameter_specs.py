"""The tyre parameter schema: one :class:`ParameterSpec` per parameter, with its unit, bounds and meaning.

:data:`PARAMETER_SPECS` is the one declarative table that the dataclasses of
:mod:`.parameters`, the ROS node's parameter declarations and
``docs/parameters.md`` (checked by a test) are built from.  Defaults are the
measured tyre of the paper's Section 5 (Tables 2 and 3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..core.errors import TyreWaveError

__all__ = [
    'DAMPING_LAWS',
    'MAX_TYRE_NAME_CHARACTERS',
    'PARAMETER_SPECS',
    'SIDEWALL_STIFFNESS_MODELS',
    'SPECS_BY_NAME',
    'ParameterError',
    'ParameterSpec',
    'spec_by_name',
]

#: Choices of ``damping.law``: the paper's constant loss factor, or the causal relaxation law (:mod:`.damping`).
DAMPING_LAWS = ('loss_factor', 'causal')

#: Choices of side-wall stiffness model seen by the belt or the hub.
SIDEWALL_STIFFNESS_MODELS = ('plain', 'belt_wavenumber', 'belt_wavenumber_averaged')


class ParameterError(TyreWaveError, ValueError):
    """A tyre parameter is missing, of the wrong type, out of range or inconsistent."""


@dataclass(frozen=True)
class ParameterSpec:
    """One tyre parameter: its name, type, default, unit, bounds and meaning.

    Bounds are inclusive.  ``choices`` restricts a string parameter; for a free
    string ``maximum`` is the largest length in characters.
    """

    name: str
    kind: type
    default: Any
    unit: str
    description: str
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] = ()

    def range_text(self) -> str:
        """Return the allowed values as text, for error messages and help."""
        if self.choices:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        if self.kind is bool:
            return 'true or false'
        if self.kind is str:
            return 'a string' + (f' of at most {self.maximum:g} characters' if self.maximum is not None else '')
        lo = '-inf' if self.minimum is None else f'{self.minimum:g}'
        hi = 'inf' if self.maximum is None else f'{self.maximum:g}'
        kind = 'an integer' if self.kind is int else 'a finite number'
        return f'{kind} in [{lo}, {hi}]' + (f' {self.unit}' if self.unit and self.unit != '-' else '')

    def check(self, value: Any) -> Any:
        """Return ``value`` converted to the spec's type, or raise :class:`ParameterError`."""
        shown = repr(value)
        if len(shown) > 80:   # a value is echoed in logs and diagnostics: never without bound
            shown = shown[:80] + f'... ({len(shown)} characters)'
        bad = ParameterError(f'parameter {self.name!r}: value {shown} is not allowed; expected {self.range_text()}')
        if self.kind is bool:
            if not isinstance(value, bool):
                raise bad
            return value
        if self.kind is str:
            if not isinstance(value, str) or (self.choices and value not in self.choices):
                raise bad
            if self.maximum is not None and len(value) > self.maximum:
                raise ParameterError(f'parameter {self.name!r}: a string of {len(value)} characters is not '
                                     f'allowed; expected {self.range_text()}')
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad
        if self.kind is int:
            if isinstance(value, float) and not value.is_integer():
                raise bad
            value = int(value)
        else:
            value = float(value)
            if not math.isfinite(value):
                raise bad
        if self.minimum is not None and value < self.minimum:
            raise bad
        if self.maximum is not None and value > self.maximum:
            raise bad
        return value


def _f(name: str, default: float, unit: str, description: str,
       minimum: float | None = None, maximum: float | None = None) -> ParameterSpec:
    return ParameterSpec(name, float, default, unit, description, minimum, maximum)


def _s(name: str, default: str, description: str, choices: tuple[str, ...]) -> ParameterSpec:
    return ParameterSpec(name, str, default, '-', description, choices=choices)


def _i(name: str, default: int, description: str, minimum: int, maximum: int) -> ParameterSpec:
    return ParameterSpec(name, int, default, '-', description, minimum, maximum)


_HALF_PI = math.pi / 2

#: Longest tyre_name accepted, characters (it is echoed in logs, reports and diagnostics).
MAX_TYRE_NAME_CHARACTERS = 256

#: The schema.  Defaults are the measured tyre of the paper's Section 5
#: (Table 2: side-wall, Table 3: belt, as reconstructed in docs/parameters.md).
PARAMETER_SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec('tyre_name', str, 'Pinnington (2006) measured tyre, Tables 2 and 3', '-',
                  'Free text naming the tyre; logged by the node and printed in reports.',
                  maximum=MAX_TYRE_NAME_CHARACTERS),
    _f('pressure_pa', 2.0e5, 'Pa',
       'Inflation pressure P above ambient (gauge). Sets the side-wall tension N_s = P a_s '
       '(Table 1) and the belt tension.', 1.0e3, 2.0e6),
    # --- side-wall (paper Section 2, Tables 1 and 2) ---
    _f('sidewall.thickness_m', 0.85e-2, 'm', 'Side-wall thickness t_s.', 1.0e-4, 0.1),
    _f('sidewall.length_m', 0.1, 'm', 'Side-wall arc length l_s between belt and hub.', 1.0e-3, 1.0),
    _f('sidewall.half_angle_rad', 0.68, 'rad',
       'Half the angle phi_s subtended by the side-wall arc; radius a_s = l_s/(2 phi_s), Eq. (1). '
       'Table 1 calls it the side-wall angle theta_s.', 1.0e-3, _HALF_PI),
    _f('sidewall.contact_angle_rad', 0.36, 'rad',
       'Angle phi_1 of the side-wall normal from the vertical at the belt (Eq. 13); the hub angle '
       'is phi_2 = pi - phi_1 - 2 phi_s (Eq. 1), which must be >= 0.', 0.0, math.pi),
    _f('sidewall.shear_modulus_pa', 2.5e6, 'Pa',
       'Shear modulus G_s; shear stiffness S_s = G_s t_s, bending stiffness B_s = G_s t_s^3/4.',
       1.0e3, 1.0e11),
    _f('sidewall.axial_stiffness_n_per_m', 4.5e6, 'N/m', 'Axial (membrane) stiffness per width A_s.',
       1.0e2, 1.0e11),
    _f('sidewall.mass_per_area_kg_per_m2', 9.35, 'kg/m^2',
       'Mass per area mu_s; rotational inertia I_s = mu_s t_s^2/12.', 1.0e-3, 1.0e3),
    _f('sidewall.loss_factor_shear', 0.1, '-', 'Loss factor of the shear stiffness S_s.', 0.0, 2.0),
    _f('sidewall.loss_factor_bending', 0.1, '-', 'Loss factor of the bending stiffness B_s.', 0.0, 2.0),
    _f('sidewall.loss_factor_axial', 0.2, '-',
       'Loss factor of the axial stiffness A_s (Table 2: in-plane shear loss factor).', 0.0, 2.0),
    _f('sidewall.loss_factor_tension', 0.04, '-', 'Loss factor of the tension N_s.', 0.0, 2.0),
    _s('sidewall.belt_end_condition', 'free',
       'Rotational condition at the belt end s = 0: zero moment (paper), clamped, or an elastic '
       'rotational spring of stiffness sidewall.belt_end_rotational_stiffness_n_per_rad.',
       ('free', 'clamped', 'elastic')),
    _f('sidewall.belt_end_rotational_stiffness_n_per_rad', 0.0, 'N/rad',
       'Rotational stiffness per width at the belt end (moment per width per radian); used when '
       'sidewall.belt_end_condition is elastic.', 0.0, 1.0e9),
    _s('sidewall.hub_end_condition', 'clamped',
       'Rotational condition at the hub end s = l_s: clamped (paper), pinned (zero moment), or an '
       'elastic rotational spring of stiffness sidewall.hub_end_rotational_stiffness_n_per_rad.',
       ('clamped', 'pinned', 'elastic')),
    _f('sidewall.hub_end_rotational_stiffness_n_per_rad', 0.0, 'N/rad',
       'Rotational stiffness per width at the hub end; used when sidewall.hub_end_condition is '
       'elastic.', 0.0, 1.0e9),
    _f('sidewall.width_fluctuation_relative_std', 0.003, '-',
       'Relative standard deviation of the side-wall length l_s around the circumference '
       '(Section 3.3: 0.3 %); 0 disables the averaging.', 0.0, 0.2),
    _i('sidewall.width_fluctuation_samples', 9,
       'Number of Gauss-Hermite nodes of the width-fluctuation average (Section 3.3: nine).', 1, 64),
    # --- belt (paper Part 1 via Section 5, Table 3) ---
    _f('belt.radius_m', 0.3, 'm', 'Belt radius a (Table 3: belt outer radius).', 0.05, 2.0),
    _f('belt.thickness_m', 1.6e-2, 'm', 'Belt thickness t.', 1.0e-4, 0.2),
    _f('belt.width_m', 0.18, 'm', 'Belt width b.', 1.0e-3, 1.0),
    _f('belt.mass_per_area_kg_per_m2', 20.0, 'kg/m^2',
       'Belt mass per area mu; rotational inertia I_c = mu t^2/3 (Table 3).', 1.0e-3, 1.0e3),
    _f('belt.shear_modulus_circumferential_pa', 3.0e7, 'Pa',
       'Shear modulus G_c; shear stiffness S_c = G_c t.', 1.0e3, 1.0e11),
    _f('belt.shear_modulus_transverse_pa', 2.0e7, 'Pa',
       'Cross-belt shear modulus G_z; S_z = G_z t.', 1.0e3, 1.0e11),
    _f('belt.bending_stiffness_circumferential_n_m', 90.0, 'N m', 'Bending stiffness per width B_c.',
       1.0e-3, 1.0e7),
    _f('belt.bending_stiffness_transverse_n_m', 90.0, 'N m', 'Cross-belt bending stiffness B_z.',
       1.0e-3, 1.0e7),
    _f('belt.axial_stiffness_circumferential_n_per_m', 1.8e6, 'N/m',
       'Circumferential axial stiffness per width A_c.', 1.0e2, 1.0e12),
    _f('belt.loss_factor_bending_shear', 0.1, '-', 'Loss factor of belt bending and shear (eta_c).',
       0.0, 2.0),
    _f('belt.loss_factor_axial', 0.2, '-', 'Loss factor of the belt axial stiffness.', 0.0, 2.0),
    _f('belt.loss_factor_tension', 0.04, '-', 'Loss factor of the belt tension (eta_tc).', 0.0, 2.0),
    _s('belt.tension_model', 'radial_balance',
       'How the static circumferential belt tension N_c follows from the pressure (the paper cites '
       "Part 1's Eq. A.4, which we do not have): 'pressure_radius' N_c = P a; 'radial_balance' "
       'a static radial balance of the pressure on the belt against belt and side-wall tension '
       "(docs/belt.md); 'explicit' uses belt.tension_n_per_m.",
       ('pressure_radius', 'radial_balance', 'explicit')),
    _f('belt.tension_n_per_m', 0.0, 'N/m',
       'Static circumferential belt tension per width N_c when belt.tension_model is explicit.',
       0.0, 1.0e8),
    # --- contact patch (Section 4) ---
    _f('contact.length_m', 0.1, 'm',
       'Contact patch length l_ct = 2 theta_ct a (Fig. 21 uses 0.1 m).', 0.0, 1.0),
    _s('contact.edge_condition', 'clamped',
       'Belt condition at the contact-patch edges: clamped (displacement and slope imposed) or '
       'pinned (displacement imposed, zero moment).', ('clamped', 'pinned')),
    # --- air cavity (Appendix A) ---
    _f('cavity.hub_radius_m', 0.18, 'm', 'Cavity inner (hub) radius a_h (Table 3).', 0.01, 2.0),
    _f('cavity.acoustic_radius_m', 0.0, 'm',
       'Radius a_a of the acoustic path (A.10); 0 means the mean of hub and belt radius.', 0.0, 2.0),
    _s('cavity.pressure_reference', 'absolute',
       'Pressure in the adiabatic bulk modulus gamma P of Eq. (A.6): absolute (gauge + ambient, '
       'physically right) or gauge (the paper\'s P as printed).', ('absolute', 'gauge')),
    _f('cavity.ambient_pressure_pa', 101325.0, 'Pa', 'Ambient pressure added to pressure_pa.',
       0.0, 2.0e5),
    _f('cavity.air_temperature_k', 293.15, 'K',
       'Air temperature; density rho = P_abs/(R T), so the sound speed is sqrt(gamma R T).',
       150.0, 500.0),
    _f('cavity.adiabatic_index', 1.4, '-', 'Ratio of specific heats gamma of the cavity gas.',
       1.0, 2.0),
    _f('cavity.loss_factor', 0.04, '-', 'Acoustic loss factor eta_a (Table 3).', 0.0, 2.0),
    # --- coupling choices (Sections 3.3, 4) ---
    _s('coupling.belt_sidewall_stiffness', 'belt_wavenumber_averaged',
       'Side-wall stiffness acting on the belt as a foundation: plain (Section 2), modified for '
       'the belt wavenumber (Section 3.3), or modified and averaged over width fluctuation.',
       SIDEWALL_STIFFNESS_MODELS),
    _s('coupling.hub_sidewall_stiffness', 'belt_wavenumber_averaged',
       'Side-wall stiffness carrying force to the hub (K_r of Eqs. 49-55); same choices.',
       SIDEWALL_STIFFNESS_MODELS),
    ParameterSpec('coupling.include_circumferential_term', bool, False, '-',
                  'Keep the circumferential side-wall term 2 K_c a int u sin(theta) of Eq. (50), '
                  'which the paper drops.'),
    # --- damping law (model/damping.py, docs/damping.md; a departure from the paper when causal) ---
    _s('damping.law', 'loss_factor',
       "Law of every lossy modulus and tension (side-wall shear, bending, axial, tension; belt; cavity air): "
       "'loss_factor' X (1 + i eta) at every frequency (the paper's; not causal), or 'causal' a generalized "
       'Maxwell (Prony) law with the loss factor eta over the band damping.band_min_hz..band_max_hz, real at '
       '0 Hz and Kramers-Kronig consistent (docs/damping.md).', DAMPING_LAWS),
    _f('damping.reference_frequency_hz', 100.0, 'Hz',
       "Causal law: the real part of each modulus equals the paper's X at this frequency (0: the static, "
       'relaxed value is the paper\'s).', 0.0, 20000.0),
    _f('damping.tension_reference_frequency_hz', 0.0, 'Hz',
       'Causal law: the same for the tensions (side-wall N_s = P a_s, belt N_c and N_z): 0 keeps their static '
       'value the equilibrium with the pressure, as the paper\'s.', 0.0, 20000.0),
    _f('damping.band_min_hz', 1.0, 'Hz',
       'Causal law: lower end of the band over which the loss factor follows the paper\'s eta (below it, it '
       'falls to 0 at 0 Hz).', 1.0e-3, 1.0e4),
    _f('damping.band_max_hz', 3000.0, 'Hz',
       'Causal law: upper end of the band over which the loss factor follows the paper\'s eta.', 1.0, 1.0e5),
    _i('damping.terms_per_decade', 3,
       'Causal law: relaxation terms per decade of frequency (log-spaced, half a decade beyond each end of '
       'the band).', 1, 12),
    _f('damping.loss_factor_tolerance', 0.01, '-',
       'Causal law: largest relative error |eta(f)/eta - 1| of each loss factor over the band, checked when '
       'the tyre is built (a tyre whose law cannot meet it is refused).', 1.0e-6, 0.5),
    # --- certified surrogate (model/surrogate.py; not physics: how the model is evaluated) ---
    ParameterSpec('surrogate.enabled', bool, True, '-',
                  'Build the certified surrogate and use it for method auto (the node, tyre-wave stiffness '
                  'and validate); false: always evaluate the model exactly.'),
    _f('surrogate.max_frequency_hz', 3000.0, 'Hz',
       'Upper end of the band 0..max covered by the Chebyshev-panel surrogate; higher frequencies '
       'are always evaluated exactly.', 1.0, 20000.0),
    _f('surrogate.tolerance', 1.0e-7, '-',
       'Certified maximum relative error of the surrogate (coefficient tail x 8 and exact checks '
       'between nodes, relative to the smallest modulus on the panel); panels are split until met.',
       1.0e-12, 1.0e-2),
    # --- time domain (model/time_domain.py, docs/time_domain.md; not physics: how the time domain is built) ---
    _f('time_domain.max_frequency_hz', 3000.0, 'Hz',
       'Upper end of the band 0..max on which the streaming hub-force filter (and the rational model of '
       'tyre-wave modes) is certified against the exact causal transfer; a filter certifies at most 0.8 x '
       'half its sample rate.', 1.0, 20000.0),
    _f('time_domain.tolerance', 1.0e-3, '-',
       'Certified maximum relative error of the time-domain models on their band, relative to the total hub '
       'force at each frequency.', 1.0e-9, 0.1),
)

#: Every spec by its flat name, in schema order.
SPECS_BY_NAME: dict[str, ParameterSpec] = {spec.name: spec for spec in PARAMETER_SPECS}


def spec_by_name(name: str) -> ParameterSpec:
    """Return the spec of parameter ``name`` or raise :class:`ParameterError` listing the known ones."""
    try:
        return SPECS_BY_NAME[name]
    except KeyError:
        raise ParameterError(f'unknown parameter {name!r}; known parameters: '
                             + ', '.join(SPECS_BY_NAME)) from None
