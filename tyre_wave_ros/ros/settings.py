"""The parameters of both nodes besides the tyre: one setting class, the two tables, their ROS descriptors.

A :class:`Setting` is one ROS parameter that is not a tyre parameter: default,
description, inclusive range or choices, read-only flag.  It gives its
``ParameterDescriptor`` (so ``ros2 param describe`` shows the range and rclpy
enforces it) and the words a refusal uses for what is allowed.
:data:`NODE_SETTINGS` are those of ``tyre_wave_node``, :data:`ESTIMATOR_SETTINGS`
those of ``spectrum_estimator_node``; :func:`parameter_descriptor` is the
descriptor of a tyre parameter of :data:`~tyre_wave_ros.model.parameters.PARAMETER_SPECS`.
:func:`declare_setting` declares one parameter as both nodes do (an integer
given for a double is taken as that double) and turns rclpy's refusal into a
:class:`~tyre_wave_ros.model.parameters.ParameterError`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import rclpy.exceptions
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..model.parameters import ParameterError, ParameterSpec
from ..signal.spectral import DETRENDS, MAX_BUFFER_SAMPLES, WINDOWS

__all__ = ['ESTIMATOR_SETTINGS', 'MAX_FREQUENCIES_LIMIT', 'NODE_SETTINGS', 'RCLPY_PARAMETERS', 'SERVICE_QUEUE_DEPTH',
           'SERVICE_QUEUE_DEPTH_LIMIT', 'EstimatorSetting', 'NodeSetting', 'Setting', 'declare_setting',
           'parameter_descriptor']

#: Largest ``max_frequencies``: a cold request of the slowest quantity at this many frequencies is served
#: within seconds and a few megabytes of working memory (docs/node.md, "Limits").
MAX_FREQUENCIES_LIMIT = 65536
#: Default and largest ``service_queue_depth``: rclpy's default service QoS keeps 10 requests, fewer than 20
#: clients calling at once; a queued request holds at most ``max_frequencies`` x 8 bytes.
SERVICE_QUEUE_DEPTH = 100
SERVICE_QUEUE_DEPTH_LIMIT = 10_000
#: Parameters that rclpy declares on every node (accepted in params files and dumps).
RCLPY_PARAMETERS = ('use_sim_time', 'start_type_description_service')


@dataclass(frozen=True)
class Setting:
    """One node parameter that is not a tyre parameter: default, description, inclusive range or choices."""

    default: bool | int | float | str
    description: str
    minimum: int | float | None = None
    maximum: int | float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = False

    #: How a refusal names an integer setting (each node keeps the words its messages have always used).
    integer_text: ClassVar[str] = 'an integer'

    def descriptor(self, name: str) -> ParameterDescriptor:
        """Return the ROS descriptor of this setting (range or choices, read-only flag)."""
        d = ParameterDescriptor(name=name, description=self.description, read_only=self.read_only)
        lo, hi = self.minimum, self.maximum
        if isinstance(self.default, bool) or lo is None or hi is None:
            pass
        elif isinstance(self.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
        elif isinstance(self.default, int):
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        if self.choices:
            d.additional_constraints = 'one of: ' + ', '.join(self.choices)
        return d

    def allowed(self) -> str:
        """Return the allowed values as text, e.g. ``an integer in [1, 8]`` or ``one of hann, hamming``."""
        if self.choices:
            return 'one of ' + ', '.join(self.choices)
        if isinstance(self.default, bool):
            return 'true or false'
        kind = self.integer_text if isinstance(self.default, int) else 'a number'
        return f'{kind} in [{self.minimum}, {self.maximum}]'


class NodeSetting(Setting):
    """A setting of ``tyre_wave_node``; a refusal says "an integer", as for the tyre parameters."""


class PathNodeSetting(NodeSetting):
    """A file-name setting of ``tyre_wave_node`` ('' for none); the node checks the file."""

    def allowed(self) -> str:
        """Return the allowed values as text."""
        return "a file path (a string; '' for none)"


class OpenRangeNodeSetting(NodeSetting):
    """A number setting of ``tyre_wave_node`` in an open range: the descriptor has none (ROS ranges are inclusive).

    The node checks the value (:mod:`~tyre_wave_ros.ros.uncertainty`).
    """

    def descriptor(self, name: str) -> ParameterDescriptor:
        """Return the ROS descriptor without a range."""
        return ParameterDescriptor(name=name, description=self.description, read_only=self.read_only)

    def allowed(self) -> str:
        """Return the allowed values as text, e.g. ``a number in the open range (0, 1)``."""
        return f'a number in the open range ({self.minimum:g}, {self.maximum:g})'


class EstimatorSetting(Setting):
    """A setting of ``spectrum_estimator_node``; a refusal says "a whole number"."""

    integer_text: ClassVar[str] = 'a whole number'


#: Node settings of ``tyre_wave_node`` that are not tyre parameters.
NODE_SETTINGS: dict[str, NodeSetting] = {
    'max_frequencies': NodeSetting(
        65536, 'Largest number of frequencies accepted in one service request or one displacement spectrum '
               f'(at most {MAX_FREQUENCIES_LIMIT}, which the node serves within seconds; see docs/node.md).',
        1, MAX_FREQUENCIES_LIMIT),
    'cache_size': NodeSetting(
        16, 'Number of frequency grids whose transfer functions are kept (each for the hub force and for the '
            'service); least recently used first out. A change empties the caches.', 1, 4096),
    'qos_depth': NodeSetting(
        1000, 'Default history depth (KEEP_LAST, RELIABLE, VOLATILE) of contact_patch/displacement_spectrum and '
              'hub/force_spectrum; qos_overrides.<topic>.<publisher|subscription>.depth overrides it per endpoint. '
              'Read-only: set it in the params file or with -p.', 1, 100_000, read_only=True),
    'service_queue_depth': NodeSetting(
        SERVICE_QUEUE_DEPTH, 'Requests of get_dynamic_stiffness held while the node is busy, from all clients '
                             'together (KEEP_LAST, RELIABLE, VOLATILE; also the depth of its answers). A request '
                             'beyond it is dropped and counted as requests_lost on /diagnostics; the default holds '
                             '20 clients with 5 calls each in flight. Read-only.', 1, SERVICE_QUEUE_DEPTH_LIMIT,
        read_only=True),
    'diagnostics_period_s': NodeSetting(
        1.0, 'Seconds between two DiagnosticArray messages on /diagnostics [s]. Read-only.', 0.05, 3600.0,
        read_only=True),
    'allow_duplicate_name': NodeSetting(
        False, 'Start even if another node with this fully qualified name is running (both then answer every '
               'request and spectrum). Read-only.', read_only=True),
    'executor_threads': NodeSetting(
        1, 'Executor threads. 1 (default): one SingleThreadedExecutor, the fastest for spectra; a long exact '
           'service request then holds spectra until it is answered. 2-8: a MultiThreadedExecutor with the '
           'service, the spectra and the parameter services in separate callback groups, so a long request '
           'blocks neither, at a large cost of spectrum throughput (docs/node.md). Read-only.', 1, 8,
        read_only=True),
    'duplicate_check_s': NodeSetting(
        1.0, 'Seconds after start during which the node, already serving, looks at the ROS graph for another node '
             'with this fully qualified name every 0.1 s [s]; 0 looks once. Read-only.', 0.0, 60.0, read_only=True),
    'uncertainty.file': PathNodeSetting(
        '', 'Fitted params file of "tyre-wave fit --out" whose uncertainty block adds lower/upper bands to the '
            "service answers and to hub/force_psd, about the tyre in force; '' (default): no bands. Each new grid "
            'then costs about 1 + 4 x (its parameters) model evaluations (docs/uncertainty.md).'),
    'uncertainty.confidence': OpenRangeNodeSetting(
        0.95, 'Two-sided confidence of the uncertainty bands, in the open range (0, 1) [-].', 0.0, 1.0),
}

#: The parameters of ``spectrum_estimator_node``.
ESTIMATOR_SETTINGS: dict[str, EstimatorSetting] = {
    'segment_length': EstimatorSetting(
        4096, 'Samples per Welch segment, N; the bin spacing is sample_rate_hz / N [samples].', 8, MAX_BUFFER_SAMPLES),
    'overlap': EstimatorSetting(0.5, 'Fraction of a segment shared with the next one [-].', 0.0, 0.95),
    'averages': EstimatorSetting(8, 'Segments averaged in each PSD estimate [-].', 1, 65536),
    'hop': EstimatorSetting(2048, 'Samples between two estimates [samples].', 1, 1 << 24),
    'window': EstimatorSetting('hann', 'Window applied to each segment (scipy.signal.get_window, periodic).',
                               choices=WINDOWS),
    'detrend': EstimatorSetting('constant', 'Detrending of each segment: remove the mean, a line, or nothing.',
                                choices=DETRENDS),
    'gap_tolerance_samples': EstimatorSetting(
        0.5, 'Largest mismatch between a chunk stamp and the expected one still taken as continuous '
             '[sample periods]; more restarts the buffer.', 0.01, 1e6),
    'max_chunk_samples': EstimatorSetting(1 << 20, 'Longest chunk accepted [samples].', 1, 1 << 26),
    'stream_idle_s': EstimatorSetting(
        10.0, 'Seconds of wall time without an accepted chunk after which a stream (a frame id) is forgotten, '
              'its buffer freed and its place among the 64 streams estimated at once given to a new frame id; '
              'a later chunk of it starts a new buffer [s]. Read-only.', 0.1, 86400.0, read_only=True),
    'qos_depth': EstimatorSetting(
        1000, 'History depth (KEEP_LAST, RELIABLE, VOLATILE) of the sample, PSD and spectrum topics. Read-only.',
        1, 100_000, read_only=True),
    'diagnostics_period_s': EstimatorSetting(
        1.0, 'Seconds between two DiagnosticArray messages on /diagnostics [s]. Read-only.', 0.05, 3600.0,
        read_only=True),
}


def parameter_descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """Return the ROS descriptor of a tyre parameter: description with unit and allowed values, range, choices."""
    unit = '' if spec.unit in ('', '-') else f' [{spec.unit}]'
    d = ParameterDescriptor(name=spec.name, description=f'{spec.description}{unit} Allowed: {spec.range_text()}.')
    if spec.kind is float and spec.minimum is not None and spec.maximum is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.minimum), to_value=float(spec.maximum),
                                                     step=0.0)]
    elif spec.kind is int and spec.minimum is not None and spec.maximum is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.minimum), to_value=int(spec.maximum), step=1)]
    if spec.choices:
        d.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    return d


def declare_setting(node: Node, overrides: dict[str, Parameter], name: str, default: Any,
                    descriptor: ParameterDescriptor, refusal: Callable[[Any, str], str]) -> None:
    """Declare parameter ``name`` on ``node``; raise a ParameterError if rclpy refuses its value.

    ``overrides`` are the node's parameter overrides (from params files and
    ``-p``): an integer given for a double (``200000`` in a params file) is
    replaced by that double, as ROS users expect.  ``refusal(value, reason)``
    returns the message, ``reason`` being the name of rclpy's exception.
    """
    override = overrides.get(name)
    if override is not None and isinstance(default, float) and override.type_ == Parameter.Type.INTEGER:
        overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(override.value))
    try:
        node.declare_parameter(name, default, descriptor)
    except (rclpy.exceptions.InvalidParameterTypeException,
            rclpy.exceptions.InvalidParameterValueException) as exc:
        value = override.value if override is not None else default
        raise ParameterError(refusal(value, type(exc).__name__)) from None
