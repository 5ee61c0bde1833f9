"""The ROS parameters of ``tyre_wave_node`` as one tyre: declared, checked at start-up, validated as a whole.

Every tyre parameter of :data:`~tyre_wave_ros.model.parameters.PARAMETER_SPECS`
and every node setting of :data:`~tyre_wave_ros.ros.settings.NODE_SETTINGS` is
declared with its descriptor (:func:`declare_parameters`); a value rclpy
refuses, a string longer than
:data:`~tyre_wave_ros.ros.params_file.MAX_STRING_CHARS`, an inconsistent tyre
and an unknown parameter (:func:`check_unknown_overrides`) stop the start with
a message naming the params file or the command line it came from
(:class:`ParameterSources`).  At run time :func:`check_update` accepts a set of
changes only if the whole resulting tyre is valid, so the node swaps in the new
tyre atomically or changes nothing.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..model.parameters import PARAMETER_SPECS, ParameterError, TyreParameters
from .params_file import MAX_STRING_CHARS, ParamsFile, parameter_source, value_text
from .qos import override_hint
from .settings import NODE_SETTINGS, declare_setting, parameter_descriptor

__all__ = ['SPEC_NAMES', 'ParameterSources', 'check_unknown_overrides', 'check_update', 'declare_parameters',
           'is_tyre_or_setting', 'tyre_values']

#: Names of the tyre parameters.
SPEC_NAMES = frozenset(s.name for s in PARAMETER_SPECS)


@dataclass(frozen=True)
class ParameterSources:
    """Where the node's parameter overrides came from: its params files (in order), its name, each value's origin.

    ``origins`` maps a parameter to the source of the value it got
    (:attr:`~tyre_wave_ros.ros.startup.CommandLineNode.parameter_origins`).
    """

    files: Sequence[ParamsFile]
    fully_qualified_name: str
    origins: Mapping[str, str] = field(default_factory=dict)

    def of(self, name: str) -> str:
        """Return where parameter ``name`` came from: ``params file X`` or the command line."""
        return self.origins.get(name) or parameter_source(self.files, self.fully_qualified_name, name)

    def text(self) -> str:
        """Return ``params file a.yaml, b.yaml``, or ``parameters`` without files."""
        paths = [f.path for f in self.files]
        return f'params file {", ".join(paths)}' if paths else 'parameters'


def _allowed(name: str) -> str:
    """Return what parameter ``name`` may be, for a refusal."""
    spec = next((s for s in PARAMETER_SPECS if s.name == name), None)
    if spec is not None:
        return spec.range_text()
    if name in NODE_SETTINGS:
        return NODE_SETTINGS[name].allowed()
    return 'see "tyre-wave params"'


def declare_parameters(node: Node, overrides: dict[str, Parameter], sources: ParameterSources) -> TyreParameters:
    """Declare every tyre parameter and node setting on ``node``; return the tyre they give.

    ``overrides`` are the node's parameter overrides.

    Raises
    ------
    ParameterError
        A value rclpy refuses (type, range), a string override that is too
        long, or a tyre that is not valid as a whole; the message names the source.
    """
    def declare(name: str, default: Any, descriptor: Any) -> None:
        def refusal(value: Any, reason: str) -> str:
            return (f'{sources.of(name)}: parameter {name!r}: value {value_text(value)} is not allowed; '
                    f'expected {_allowed(name)} ({reason})')
        declare_setting(node, overrides, name, default, descriptor, refusal)

    for spec in PARAMETER_SPECS:
        declare(spec.name, spec.default, parameter_descriptor(spec))
    for name, setting in NODE_SETTINGS.items():
        declare(name, setting.default, setting.descriptor(name))
    for name, override in overrides.items():
        if isinstance(override.value, str) and len(override.value) > MAX_STRING_CHARS:
            raise ParameterError(f'{sources.of(name)}: parameter {name!r} is a string of '
                                 f'{len(override.value)} characters; at most {MAX_STRING_CHARS} are allowed')
    try:
        return TyreParameters.from_flat(tyre_values(node))
    except ParameterError as exc:
        raise ParameterError(f'{sources.text()}: {exc}') from None


def check_unknown_overrides(overrides: Iterable[str], declared: Iterable[str], sources: ParameterSources,
                            qos_endpoints: Iterable[tuple[str, str]], own_topics: Iterable[str] = ()) -> None:
    """Refuse parameters from the command line that neither the node nor rclpy declared (typos).

    ``qos_endpoints`` are the ``(topic, 'publisher' | 'subscription')`` whose QoS may be overridden,
    named in the hint when an unknown parameter is a ``qos_overrides.*`` one.  ``own_topics`` are the
    resolved names of every topic with QoS overrides: overrides of the same topics in another namespace
    (a dump of another wheel's node) get one short line saying how to re-key them.

    Raises
    ------
    ParameterError
        Naming the unknown parameters and where they came from.
    """
    unknown = sorted(set(overrides) - set(declared))
    if not unknown:
        return
    where = sorted({sources.of(n) for n in unknown})
    qos_endpoints = list(qos_endpoints)
    moved = _moved_qos_overrides(unknown, list(own_topics) or [topic for topic, _ in qos_endpoints],
                                 sources.fully_qualified_name)
    if moved:
        raise ParameterError(moved.format(where='; '.join(where)))
    hint = override_hint(qos_endpoints) if any(n.startswith('qos_overrides.') for n in unknown) else ''
    raise ParameterError(f'{"; ".join(where)}: unknown parameter(s) {", ".join(map(repr, unknown))} for '
                         f'{sources.fully_qualified_name}; run "tyre-wave params" for the tyre parameters, '
                         f'docs/node.md for the node settings{hint}')


def _qos_topic(name: str) -> str | None:
    """Return the topic of a ``qos_overrides.<topic>.<publisher|subscription>.<policy>`` name, else None."""
    head, sep, _ = name.rpartition('.')
    topic, dot, kind = head.rpartition('.')
    return topic[len('qos_overrides.'):] if sep and dot and name.startswith('qos_overrides./') and \
        kind in ('publisher', 'subscription') else None


def _moved_qos_overrides(unknown: Sequence[str], topics: Sequence[str], fully_qualified_name: str) -> str:
    """Return the refusal of QoS overrides that name this node's topics in another namespace, or ''.

    A ``ros2 param dump`` names each topic resolved (``/contact_patch/displacement_spectrum``), so the dump
    of one wheel's node given to another wheel's holds overrides of topics this node does not have.  The
    text has a ``{where}`` field for the file(s).
    """
    namespace = fully_qualified_name.rpartition('/')[0]
    relative = [t[len(namespace) + 1:] for t in topics if t.startswith(namespace + '/')]
    foreign = {_qos_topic(n) for n in unknown}
    if None in foreign or not relative or foreign & set(topics):
        return ''
    others = {t.rpartition('/' + r)[0] or '/' for t in foreign if t for r in relative if t.endswith('/' + r)}
    if len(others) != 1 or any(not any(t.endswith('/' + r) for r in relative) for t in foreign if t):
        return ''
    other = others.pop()
    if other == (namespace or '/'):
        return ''
    example = f'{namespace}/{relative[0]}'
    return (f'{{where}}: its {len(unknown)} qos_overrides are for the topics of namespace {other}, not of this '
            f'node\'s {namespace or "/"}; delete them or re-key them (qos_overrides.{example}...); '
            '"tyre-wave param dump" writes files that move between namespaces')


def tyre_values(node: Node, changes: Sequence[Parameter] = ()) -> dict[str, Any]:
    """Return the flat tyre parameters of ``node``, with ``changes`` applied."""
    values = {s.name: node.get_parameter(s.name).value for s in PARAMETER_SPECS}
    for p in changes:
        if p.name in values:
            values[p.name] = p.value
    return values


def is_tyre_or_setting(name: str) -> bool:
    """Whether ``name`` is a tyre parameter or a node setting (not ``use_sim_time`` or another built-in)."""
    return name in SPEC_NAMES or name in NODE_SETTINGS


def check_update(node: Node, params: Sequence[Parameter]) -> SetParametersResult:
    """Accept a set of changes only if the whole resulting tyre is valid (nothing half-applied)."""
    try:
        for p in params:
            if p.type_ == Parameter.Type.NOT_SET and is_tyre_or_setting(p.name):
                raise ParameterError(f'parameter {p.name!r} cannot be deleted; set a new value instead')
            if isinstance(p.value, str) and len(p.value) > MAX_STRING_CHARS:
                raise ParameterError(f'parameter {p.name!r}: a string of {len(p.value)} characters; at most '
                                     f'{MAX_STRING_CHARS} are allowed')
            if p.name in NODE_SETTINGS:
                continue  # type, range and read-only are checked by rclpy from the descriptor
            spec = next((s for s in PARAMETER_SPECS if s.name == p.name), None)
            if spec is None:
                continue  # use_sim_time and other built-ins
            spec.check(p.value)
        TyreParameters.from_flat(tyre_values(node, params))
    except ParameterError as exc:
        return SetParametersResult(successful=False, reason=str(exc))
    return SetParametersResult(successful=True)
