"""Tyre parameter sets: the dataclasses, their validation and ROS 2 parameter-YAML loading.

One declarative schema (:data:`PARAMETER_SPECS`, in :mod:`.parameter_specs`
and re-exported here) serves three users:

* the library and the ``tyre-wave`` CLI, which load a ROS 2 parameter YAML file
  (``tyre_wave_node: ros__parameters: ...``) with :func:`load_tyre_yaml`;
* the ROS node, which declares one ROS parameter per spec (description with
  the unit, ``FloatingPointRange`` from the bounds) and rebuilds a
  :class:`TyreParameters` from the flat name/value mapping on every update;
* the documentation (``docs/parameters.md`` is checked against it by a test).

Every name carries its SI unit.  Every value is validated once, at
construction, and a bad value raises :class:`ParameterError` naming the
parameter, the value and the allowed range.  Values missing from a file take
the defaults of the schema, which are the measured tyre of the paper's
Section 5 (Tables 2 and 3); a key the schema does not know is an error, so a
typo never passes silently.

Derived quantities (side-wall radius, tension, shear and bending stiffness,
rotational inertia) are properties of the dataclasses, with the paper's
equation beside each.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..core.safe_files import InputFileError, read_yaml_file
from .damping import DampingDesignError, certified_spectrum
from .parameter_specs import (
    DAMPING_LAWS,
    MAX_TYRE_NAME_CHARACTERS,
    PARAMETER_SPECS,
    SIDEWALL_STIFFNESS_MODELS,
    SPECS_BY_NAME,
    ParameterError,
    ParameterSpec,
    spec_by_name,
)

__all__ = [
    'DAMPING_LAWS',
    'MAX_PARAMETER_FILE_BYTES',
    'MAX_TYRE_NAME_CHARACTERS',
    'NODE_NAME',
    'NODE_ONLY_PARAMETERS',
    'NODE_ONLY_PARAMETER_PREFIXES',
    'PARAMETER_SPECS',
    'SIDEWALL_STIFFNESS_MODELS',
    'SPECS_BY_NAME',
    'BeltParameters',
    'CavityParameters',
    'ContactParameters',
    'CouplingParameters',
    'DampingParameters',
    'ParameterError',
    'ParameterSpec',
    'SidewallParameters',
    'SurrogateParameters',
    'TimeDomainParameters',
    'TyreParameters',
    'flatten_parameters',
    'dump_tyre_yaml',
    'is_node_only_parameter',
    'load_tyre_yaml',
    'read_parameter_yaml',
    'spec_by_name',
]

#: Node name under which the parameter YAML files store their parameters.
NODE_NAME = 'tyre_wave_node'


# ---------------------------------------------------------------------------
# Dataclasses
# ---------------------------------------------------------------------------

def _section_fields(prefix: str) -> dict[str, str]:
    """Map the dataclass field names of section ``prefix`` to their flat names."""
    return {s.name[len(prefix) + 1:]: s.name for s in PARAMETER_SPECS if s.name.startswith(prefix + '.')}


def _checked(cls: type, obj: Any, prefix: str) -> None:
    for field in dataclasses.fields(cls):
        flat = f'{prefix}.{field.name}' if prefix else field.name
        spec = SPECS_BY_NAME.get(flat)
        if spec is None:
            continue
        object.__setattr__(obj, field.name, spec.check(getattr(obj, field.name)))


@dataclass(frozen=True)
class DampingParameters:
    """The damping law of every lossy modulus (:mod:`.damping`, ``docs/damping.md``).

    ``law = 'loss_factor'``: the paper's ``X (1 + i eta)``; ``'causal'``: a generalized Maxwell law
    whose loss factor follows eta over ``band_min_hz..band_max_hz`` within ``loss_factor_tolerance``
    and whose real part is the paper's X at ``reference_frequency_hz`` (the tensions: at
    ``tension_reference_frequency_hz``).
    """

    law: str = 'loss_factor'
    reference_frequency_hz: float = 100.0
    tension_reference_frequency_hz: float = 0.0
    band_min_hz: float = 1.0
    band_max_hz: float = 3000.0
    terms_per_decade: int = 3
    loss_factor_tolerance: float = 0.01

    def __post_init__(self) -> None:
        """Validate every field and the order of the band."""
        _checked(DampingParameters, self, 'damping')
        if not self.band_min_hz < self.band_max_hz:
            raise ParameterError(
                f'parameters damping.band_min_hz ({self.band_min_hz:g} Hz) and damping.band_max_hz '
                f'({self.band_max_hz:g} Hz): the lower end of the band must be below the upper end')

    @property
    def causal(self) -> bool:
        """True for the causal law."""
        return self.law == 'causal'


#: The paper's law: the default of every group that carries lossy moduli.
PAPER_DAMPING = DampingParameters()


@dataclass(frozen=True)
class SidewallParameters:
    """A curved side-wall (paper Section 2, Fig. 1) with its inflation pressure.

    Primary geometry is the arc length ``length_m`` (l_s) and the half angle
    ``half_angle_rad`` (phi_s); the radius follows from Eq. (1).
    """

    pressure_pa: float
    thickness_m: float
    length_m: float
    half_angle_rad: float
    contact_angle_rad: float
    shear_modulus_pa: float
    axial_stiffness_n_per_m: float
    mass_per_area_kg_per_m2: float
    loss_factor_shear: float
    loss_factor_bending: float
    loss_factor_axial: float
    loss_factor_tension: float
    belt_end_condition: str = 'free'
    belt_end_rotational_stiffness_n_per_rad: float = 0.0
    hub_end_condition: str = 'clamped'
    hub_end_rotational_stiffness_n_per_rad: float = 0.0
    width_fluctuation_relative_std: float = 0.003
    width_fluctuation_samples: int = 9
    #: The tyre's damping law (not a ``sidewall.*`` parameter: :class:`TyreParameters` sets it from ``damping.*``).
    damping: DampingParameters = PAPER_DAMPING

    def __post_init__(self) -> None:
        """Validate every field and the angle consistency of Eq. (1)."""
        object.__setattr__(self, 'pressure_pa', SPECS_BY_NAME['pressure_pa'].check(self.pressure_pa))
        _checked(SidewallParameters, self, 'sidewall')
        hub_angle = math.pi - self.contact_angle_rad - 2.0 * self.half_angle_rad
        if hub_angle < -1e-12:
            raise ParameterError(
                'parameters sidewall.contact_angle_rad and sidewall.half_angle_rad: '
                f'phi_1 + 2 phi_s = {self.contact_angle_rad + 2 * self.half_angle_rad:.6g} rad exceeds '
                f'pi; the hub angle phi_2 = pi - phi_1 - 2 phi_s (Eq. 1) must be >= 0')

    @property
    def radius_m(self) -> float:
        """Side-wall radius a_s = l_s / (2 phi_s), Eq. (1)."""
        return self.length_m / (2.0 * self.half_angle_rad)

    @property
    def hub_angle_rad(self) -> float:
        """Hub-end angle phi_2 = pi - phi_1 - 2 phi_s, Eq. (1)."""
        return max(0.0, math.pi - self.contact_angle_rad - 2.0 * self.half_angle_rad)

    @property
    def tension_n_per_m(self) -> float:
        """Static tension per width N_s = P a_s (Table 1), lossless value."""
        return self.pressure_pa * self.radius_m

    @property
    def shear_stiffness_n_per_m(self) -> float:
        """Shear stiffness per width S_s = G_s t_s (Table 1), lossless value."""
        return self.shear_modulus_pa * self.thickness_m

    @property
    def bending_stiffness_n_m(self) -> float:
        """Bending stiffness per width B_s = G_s t_s^3 / 4 (Table 1), lossless value."""
        return self.shear_modulus_pa * self.thickness_m ** 3 / 4.0

    @property
    def rotational_inertia_kg(self) -> float:
        """Rotational inertia per area I_s = mu_s t_s^2 / 12 (Section 2.1; Table 1 misprints it)."""
        return self.mass_per_area_kg_per_m2 * self.thickness_m ** 2 / 12.0


@dataclass(frozen=True)
class BeltParameters:
    """The belt ring (paper Part 1, Table 3 of Part 2)."""

    radius_m: float
    thickness_m: float
    width_m: float
    mass_per_area_kg_per_m2: float
    shear_modulus_circumferential_pa: float
    shear_modulus_transverse_pa: float
    bending_stiffness_circumferential_n_m: float
    bending_stiffness_transverse_n_m: float
    axial_stiffness_circumferential_n_per_m: float
    loss_factor_bending_shear: float
    loss_factor_axial: float
    loss_factor_tension: float
    tension_model: str = 'radial_balance'
    tension_n_per_m: float = 0.0
    #: The tyre's damping law (not a ``belt.*`` parameter: :class:`TyreParameters` sets it from ``damping.*``).
    damping: DampingParameters = PAPER_DAMPING

    def __post_init__(self) -> None:
        """Validate every field."""
        _checked(BeltParameters, self, 'belt')

    @property
    def shear_stiffness_circumferential_n_per_m(self) -> float:
        """S_c = G_c t (Table 3)."""
        return self.shear_modulus_circumferential_pa * self.thickness_m

    @property
    def rotational_inertia_kg(self) -> float:
        """I_c = mu t^2 / 3 (Table 3)."""
        return self.mass_per_area_kg_per_m2 * self.thickness_m ** 2 / 3.0


@dataclass(frozen=True)
class ContactParameters:
    """The contact patch of a loaded tyre (Section 4, Fig. 13)."""

    length_m: float
    edge_condition: str = 'clamped'

    def __post_init__(self) -> None:
        """Validate every field."""
        _checked(ContactParameters, self, 'contact')


@dataclass(frozen=True)
class CavityParameters:
    """The air cavity (Appendix A)."""

    hub_radius_m: float
    acoustic_radius_m: float = 0.0
    pressure_reference: str = 'absolute'
    ambient_pressure_pa: float = 101325.0
    air_temperature_k: float = 293.15
    adiabatic_index: float = 1.4
    loss_factor: float = 0.04

    def __post_init__(self) -> None:
        """Validate every field."""
        _checked(CavityParameters, self, 'cavity')


@dataclass(frozen=True)
class CouplingParameters:
    """Which side-wall stiffness acts where, and which terms of Eq. (50) are kept."""

    belt_sidewall_stiffness: str = 'belt_wavenumber_averaged'
    hub_sidewall_stiffness: str = 'belt_wavenumber_averaged'
    include_circumferential_term: bool = False

    def __post_init__(self) -> None:
        """Validate every field."""
        _checked(CouplingParameters, self, 'coupling')


@dataclass(frozen=True)
class SurrogateParameters:
    """Band and tolerance of the certified surrogate (:mod:`.surrogate`); no effect on the physics."""

    enabled: bool = True
    max_frequency_hz: float = 3000.0
    tolerance: float = 1.0e-7

    def __post_init__(self) -> None:
        """Validate every field."""
        _checked(SurrogateParameters, self, 'surrogate')


@dataclass(frozen=True)
class TimeDomainParameters:
    """Band and tolerance of the certified time-domain models (:mod:`.time_domain`); no effect on the physics."""

    max_frequency_hz: float = 3000.0
    tolerance: float = 1.0e-3

    def __post_init__(self) -> None:
        """Validate every field."""
        _checked(TimeDomainParameters, self, 'time_domain')


@dataclass(frozen=True)
class TyreParameters:
    """A whole tyre: side-wall, belt, contact patch, cavity, coupling choices and damping law.

    ``damping`` is also handed to the side-wall and the belt (their ``damping`` field), which
    the model's functions receive on their own; a causal law is certified for every loss
    factor of the tyre when the tyre is built (:func:`.damping.certified_spectrum`).
    """

    name: str
    sidewall: SidewallParameters
    belt: BeltParameters
    contact: ContactParameters
    cavity: CavityParameters
    coupling: CouplingParameters
    surrogate: SurrogateParameters = SurrogateParameters()
    damping: DampingParameters = PAPER_DAMPING
    time_domain: TimeDomainParameters = TimeDomainParameters()

    def __post_init__(self) -> None:
        """Hand the damping law to the side-wall and belt, certify it and check the consistency between sections."""
        if self.sidewall.damping != self.damping:
            object.__setattr__(self, 'sidewall', dataclasses.replace(self.sidewall, damping=self.damping))
        if self.belt.damping != self.damping:
            object.__setattr__(self, 'belt', dataclasses.replace(self.belt, damping=self.damping))
        if self.damping.causal:
            for name, eta in self.loss_factors().items():
                try:
                    certified_spectrum(eta, self.damping, name, tension='tension' in name)
                except DampingDesignError as exc:
                    raise ParameterError(str(exc)) from None
        if self.cavity.hub_radius_m >= self.belt.radius_m:
            raise ParameterError(
                f'parameters cavity.hub_radius_m ({self.cavity.hub_radius_m:g} m) and belt.radius_m '
                f'({self.belt.radius_m:g} m): the hub radius must be smaller than the belt radius')
        a_a = self.cavity.acoustic_radius_m
        if a_a != 0.0 and not (self.cavity.hub_radius_m <= a_a <= self.belt.radius_m):
            raise ParameterError(
                f'parameter cavity.acoustic_radius_m: value {a_a!r} is not allowed; expected 0 (mean) '
                f'or a radius in [{self.cavity.hub_radius_m:g}, {self.belt.radius_m:g}] m, between '
                'the hub and the belt')
        if self.contact.length_m >= math.pi * self.belt.radius_m:
            raise ParameterError(
                f'parameter contact.length_m: value {self.contact.length_m!r} is not allowed; the '
                f'contact must be shorter than half the belt circumference ({math.pi * self.belt.radius_m:.4g} m)')

    def loss_factors(self) -> dict[str, float]:
        """Every loss factor of the tyre by its parameter name (what the damping law applies to)."""
        sw, bt = self.sidewall, self.belt
        return {'sidewall.loss_factor_shear': sw.loss_factor_shear,
                'sidewall.loss_factor_bending': sw.loss_factor_bending,
                'sidewall.loss_factor_axial': sw.loss_factor_axial,
                'sidewall.loss_factor_tension': sw.loss_factor_tension,
                'belt.loss_factor_bending_shear': bt.loss_factor_bending_shear,
                'belt.loss_factor_axial': bt.loss_factor_axial,
                'belt.loss_factor_tension': bt.loss_factor_tension,
                'cavity.loss_factor': self.cavity.loss_factor}

    @property
    def pressure_pa(self) -> float:
        """Inflation pressure above ambient, Pa."""
        return self.sidewall.pressure_pa

    @property
    def acoustic_radius_m(self) -> float:
        """The radius a_a used for the acoustic wave (A.10), resolving 0 to the mean radius."""
        if self.cavity.acoustic_radius_m > 0.0:
            return self.cavity.acoustic_radius_m
        return 0.5 * (self.cavity.hub_radius_m + self.belt.radius_m)

    @property
    def contact_half_angle_rad(self) -> float:
        """theta_ct = l_ct / (2 a), Section 4."""
        return self.contact.length_m / (2.0 * self.belt.radius_m)

    # -- flat name/value mapping (ROS parameter names) --
    @classmethod
    def from_flat(cls, values: Mapping[str, Any] | None = None) -> TyreParameters:
        """Build a tyre from a flat mapping ``{'sidewall.thickness_m': 0.0085, ...}``.

        Missing names take the schema default; unknown names raise
        :class:`ParameterError`.
        """
        values = dict(values or {})
        for key in values:
            spec_by_name(key)
        merged = {spec.name: values.get(spec.name, spec.default) for spec in PARAMETER_SPECS}
        # Check every value before building, so the first error names the parameter.
        checked = {name: SPECS_BY_NAME[name].check(v) for name, v in merged.items()}

        def section(prefix: str) -> dict[str, Any]:
            return {field: checked[flat] for field, flat in _section_fields(prefix).items()}

        damping = DampingParameters(**section('damping'))
        return cls(
            name=checked['tyre_name'],
            sidewall=SidewallParameters(pressure_pa=checked['pressure_pa'], damping=damping, **section('sidewall')),
            belt=BeltParameters(damping=damping, **section('belt')),
            contact=ContactParameters(**section('contact')),
            cavity=CavityParameters(**section('cavity')),
            coupling=CouplingParameters(**section('coupling')),
            surrogate=SurrogateParameters(**section('surrogate')),
            damping=damping,
            time_domain=TimeDomainParameters(**section('time_domain')),
        )

    def to_flat(self) -> dict[str, Any]:
        """Return the flat ROS-parameter mapping of this tyre (inverse of :meth:`from_flat`)."""
        out: dict[str, Any] = {'tyre_name': self.name, 'pressure_pa': self.pressure_pa}
        for prefix in ('sidewall', 'belt', 'contact', 'cavity', 'coupling', 'damping', 'surrogate',
                       'time_domain'):
            obj = getattr(self, prefix)
            for field, flat in _section_fields(prefix).items():
                out[flat] = getattr(obj, field)
        return out

    def replace(self, **flat_updates: Any) -> TyreParameters:
        """Return a copy with some flat parameters changed, e.g. ``replace(pressure_pa=1e5)``.

        Keyword names use ``__`` for the dot: ``replace(sidewall__thickness_m=0.01)``.
        """
        values = self.to_flat()
        values.update({k.replace('__', '.'): v for k, v in flat_updates.items()})
        return TyreParameters.from_flat(values)

    def summary(self) -> str:
        """One line naming the tyre and its main dimensions, for logs."""
        sw = self.sidewall
        return (f"'{self.name}': P={self.pressure_pa / 1e5:g} bar, side-wall l_s={sw.length_m * 1e3:g} mm "
                f't_s={sw.thickness_m * 1e3:g} mm phi_s={sw.half_angle_rad:g} rad, belt a={self.belt.radius_m:g} m '
                f'b={self.belt.width_m:g} m, contact {self.contact.length_m:g} m')


def default_tyre() -> TyreParameters:
    """Return the schema's default tyre (the paper's measured tyre, Tables 2 and 3)."""
    return TyreParameters.from_flat({})


# ---------------------------------------------------------------------------
# YAML files
# ---------------------------------------------------------------------------

def flatten_parameters(tree: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Flatten nested mappings to dotted names, as ROS 2 does for parameter files."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, Mapping):
            flat.update(flatten_parameters(value, name))
        else:
            flat[name] = value
    return flat


def _ros_parameters(document: Any, source: str, node_name: str) -> dict[str, Any]:
    if not isinstance(document, Mapping):
        raise ParameterError(f'{source}: expected a ROS 2 parameter file, a mapping '
                             f'"{node_name}: ros__parameters: ..."')
    candidates: Iterable[str] = [node_name, '/**', f'/{node_name}']
    for key in candidates:
        block = document.get(key)
        if isinstance(block, Mapping) and isinstance(block.get('ros__parameters'), Mapping):
            return flatten_parameters(block['ros__parameters'])
    raise ParameterError(f'{source}: no "{node_name}: ros__parameters:" block found '
                         f'(top-level keys: {", ".join(map(str, document)) or "none"})')


#: Parameters a params file may hold for the ROS node that are not tyre parameters: the
#: node's own settings (``node.NODE_SETTINGS``; a test checks they are all listed here)
#: and those rclpy declares itself.  :func:`load_tyre_yaml` ignores them, so one file
#: serves the node and every CLI command (docs/parameters.md).
NODE_ONLY_PARAMETERS = frozenset({
    'max_frequencies', 'cache_size', 'qos_depth', 'diagnostics_period_s', 'allow_duplicate_name', 'duplicate_check_s',
    'executor_threads', 'service_queue_depth', 'uncertainty.file', 'uncertainty.confidence',
    'use_sim_time', 'start_type_description_service',
})
#: Prefixes of node-only parameter families (rclpy's QoS overrides, ``qos_overrides./topic.publisher.depth``).
NODE_ONLY_PARAMETER_PREFIXES = ('qos_overrides.',)

#: Largest tyre parameter file read, bytes (a whole tyre is about 3 kB). The node reads its params files with
#: the same bound (``params_file.MAX_FILE_BYTES``), so one file serves both or neither.
MAX_PARAMETER_FILE_BYTES = 256 * 1024


def is_node_only_parameter(name: str) -> bool:
    """Return True if ``name`` is a node setting or an rclpy parameter, not a tyre parameter."""
    return name in NODE_ONLY_PARAMETERS or name.startswith(NODE_ONLY_PARAMETER_PREFIXES)


def read_parameter_yaml(path: str | Path, max_bytes: int = MAX_PARAMETER_FILE_BYTES) -> Any:
    """Return the YAML document of a parameter file, read safely, or raise :class:`ParameterError`.

    The rules of :func:`.safe_files.read_yaml_file`: at most ``max_bytes``,
    UTF-8, YAML 1.2 floats (``2.0e5``), no aliases, bounded nesting; every
    failure is one line naming the file (and the line and column for YAML
    errors).  For other front ends (the node's params files) as well.
    """
    try:
        return read_yaml_file(path, 'tyre parameter file', max_bytes)
    except InputFileError as exc:
        raise ParameterError(str(exc)) from None


def load_tyre_yaml(path: str | Path, node_name: str = NODE_NAME,
                   overrides: Mapping[str, Any] | None = None) -> TyreParameters:
    """Load a tyre from a ROS 2 parameter YAML file.

    Parameters
    ----------
    path:
        File with a ``<node_name>: ros__parameters:`` block (``/**`` also
        accepted, as ROS does).  Node settings and rclpy's own parameters
        (:func:`is_node_only_parameter`) are ignored; any other unknown name is
        an error.
    node_name:
        Node whose block is read.
    overrides:
        Flat parameter values applied on top of the file.

    Raises
    ------
    ParameterError
        The file is missing, unreadable, too large, not UTF-8, not valid YAML
        (aliases are refused), or a value is invalid; the message names the
        file and the parameter.
    """
    path = Path(path)
    document = read_parameter_yaml(path)
    values = {k: v for k, v in _ros_parameters(document, str(path), node_name).items()
              if not is_node_only_parameter(k)}
    values.update(overrides or {})
    try:
        return TyreParameters.from_flat(values)
    except ParameterError as exc:
        raise ParameterError(f'{path}: {exc}') from None


def dump_tyre_yaml(tyre: TyreParameters, path: str | Path, node_name: str = NODE_NAME,
                   header: str = '') -> None:
    """Write ``tyre`` as a ROS 2 parameter YAML file that :func:`load_tyre_yaml` reads back exactly.

    ``header`` is written as comment lines at the top.
    """
    import yaml

    tree: dict[str, Any] = {}
    for name, value in tyre.to_flat().items():
        node = tree
        *parents, leaf = name.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    text = yaml.safe_dump({node_name: {'ros__parameters': tree}}, sort_keys=False, default_flow_style=False)
    comments = ''.join(f'# {line}\n' if line else '#\n' for line in header.splitlines())
    Path(path).write_text(comments + text, encoding='utf-8')
