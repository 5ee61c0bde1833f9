"""``tyre_wave_node``: the ROS 2 adapter over the tyre model library.

Offers, relative to the node's namespace unless marked absolute:

* service ``get_dynamic_stiffness`` (``tyre_wave_interfaces/srv/GetDynamicStiffness``):
  any quantity of :mod:`tyre_wave_ros.model.quantities` at the requested
  frequencies, in request order; a bad request is answered ``success=false``
  with a message naming the problem;
* subscription ``contact_patch/displacement_spectrum``
  (``tyre_wave_interfaces/msg/DisplacementSpectrum``) and publication
  ``hub/force_spectrum`` (``tyre_wave_interfaces/msg/HubForceSpectrum``): one
  hub force spectrum per valid displacement spectrum, with the input's header
  and frequencies, each component = transfer (N/m) x displacement (m) from
  :mod:`tyre_wave_ros.model.hubforce`; an invalid spectrum, or one whose force
  would not be finite, gives no output, a throttled warning and a count on
  diagnostics, and so do spectra lost before the node took them (gaps in the
  publishers' sequence numbers);
* ``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``, absolute): the tyre in
  force, counts of requests, spectra processed and rejected, the last error;
* one ROS parameter per tyre parameter of the schema
  (:data:`tyre_wave_ros.model.parameters.PARAMETER_SPECS`), each with a
  descriptor giving its unit and range, plus the node settings of
  :data:`NODE_SETTINGS`; an update is validated as a whole tyre and applied
  atomically, or rejected with a reason and nothing changed.

Transfer functions are cached per (tyre, frequency grid), so repeated spectra
on one grid cost a multiplication; a parameter change drops the caches.  A
grid the model cannot serve is cached as a refusal.  The service, the spectra
and the parameter services run in separate callback groups on a
multi-threaded executor, so one long request holds up neither spectra nor
parameter updates; each request and spectrum uses the tyre in force when it
arrived.  Client strings are echoed at most 200 characters long.

It adds no physics: every number comes from the model library.
"""

from __future__ import annotations

import contextlib
import os
import re
import socket
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSPolicyKind,
    QoSProfile,
    ReliabilityPolicy,
    qos_policy_name_from_kind,
)
from rclpy.qos_overriding_options import QoSOverridingOptions

from tyre_wave_interfaces.msg import DisplacementPsd, DisplacementSpectrum, HubForcePsd, HubForceSpectrum
from tyre_wave_interfaces.srv import GetDynamicStiffness

from ..model import quantities
from ..model.cache import LruCache
from ..model.hubforce import HubForceCache, hub_force_spectrum
from ..model.parameters import NODE_NAME, PARAMETER_SPECS, ParameterError, ParameterSpec, TyreParameters
from ..process.allocator import keep_freed_memory
from ..process.shutdown_signals import ShutdownSignals
from ..signal.errors import SignalError
from ..signal.force_psd import hub_force_psd
from .conversions import SpectrumError, check_frequencies, displacement_from_msg, fill_complex, fill_hub_force, to_field
from .params_file import (
    MAX_STRING_CHARS,
    CommandLine,
    ParamsFile,
    check_reaches_node,
    non_ros_arguments,
    parameter_source,
    prepare_command_line,
    usage,
    value_text,
)
from .psd_conversions import displacement_psd_from_msg, fill_hub_force_psd
from .runtime import ECHO_LIMIT, TEXT_LIMIT, Refused, SequenceGaps, clip, first_non_finite, quoted
from .surrogate_service import SurrogateService

__all__ = ['NODE_SETTINGS', 'QOS_OVERRIDE_POLICIES', 'TyreWaveNode', 'main', 'spectrum_qos']

SERVICE_NAME = 'get_dynamic_stiffness'
INPUT_TOPIC = 'contact_patch/displacement_spectrum'
OUTPUT_TOPIC = 'hub/force_spectrum'
PSD_INPUT_TOPIC = 'contact_patch/displacement_psd'
PSD_OUTPUT_TOPIC = 'hub/force_psd'
DIAGNOSTICS_TOPIC = '/diagnostics'
#: Seconds between two warnings about rejected spectra (the count is on /diagnostics).
WARNING_THROTTLE_S = 5.0
#: Largest ``max_frequencies``: a cold request of the slowest quantity at this many frequencies takes about
#: 3.5 s and 15 MB of working memory on the 2-core reference machine (docs/node.md, "Limits").
MAX_FREQUENCIES_LIMIT = 65536
#: Frequencies evaluated at a time in the service and for a hub-force transfer (bounds the working memory).
EVALUATION_CHUNK = 4096


@dataclass(frozen=True)
class NodeSetting:
    """A node parameter that is not a tyre parameter; bounds are inclusive."""

    default: bool | int | float
    description: str
    minimum: int | float = 0
    maximum: int | float = 0
    read_only: bool = False

    def descriptor(self, name: str) -> ParameterDescriptor:
        """Return the ROS descriptor (range, read-only flag) of this setting."""
        d = ParameterDescriptor(name=name, description=self.description, read_only=self.read_only)
        if isinstance(self.default, bool):
            pass
        elif isinstance(self.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(self.minimum),
                                                         to_value=float(self.maximum), step=0.0)]
        else:
            d.integer_range = [IntegerRange(from_value=int(self.minimum), to_value=int(self.maximum), step=1)]
        return d


#: Node settings that are not tyre parameters.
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
    'diagnostics_period_s': NodeSetting(
        1.0, 'Seconds between two DiagnosticArray messages on /diagnostics [s]. Read-only.', 0.05, 3600.0,
        read_only=True),
    'allow_duplicate_name': NodeSetting(
        False, 'Start even if another node with this fully qualified name is running (both then answer every '
               'request and spectrum). Read-only.', read_only=True),
    'executor_threads': NodeSetting(
        1, 'Executor threads. 1 (default): one SingleThreadedExecutor, the fastest for spectra (>= 1000/s '
           'lossless here); a long exact service request then holds spectra until it is answered. 2-8: a '
           'MultiThreadedExecutor with the service, the spectra and the parameter services in separate callback '
           'groups, so a long request blocks neither, at a measured cost of spectrum throughput (about 170/s here, '
           'docs/node.md). Read-only.', 1, 8, read_only=True),
    'duplicate_check_s': NodeSetting(
        1.0, 'Seconds to look for another node with this fully qualified name before serving [s]; 0 checks only '
             'what discovery has seen so far. Read-only.', 0.0, 60.0, read_only=True),
}

#: Policies of the spectrum topics that ``qos_overrides.<topic>.<publisher|subscription>.<policy>`` may set.
QOS_OVERRIDE_POLICIES = (QoSPolicyKind.RELIABILITY, QoSPolicyKind.HISTORY, QoSPolicyKind.DEPTH,
                         QoSPolicyKind.DURABILITY)
_QOS_CHOICES = {'reliability': ('reliable', 'best_effort', 'system_default'),
                'history': ('keep_last', 'keep_all', 'system_default'),
                'durability': ('volatile', 'transient_local', 'system_default')}
#: Parameters that rclpy declares on every node (accepted in params files and dumps).
RCLPY_PARAMETERS = ('use_sim_time', 'start_type_description_service')


def spectrum_qos(depth: int) -> QoSProfile:
    """Return the QoS of the spectrum topics: reliable, volatile, keep the last ``depth`` messages."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def _check_qos_profile(qos: QoSProfile) -> SetParametersResult:
    """Validate a spectrum endpoint's QoS after rclpy applied the overrides (QoSOverridingOptions callback)."""
    if qos.history == HistoryPolicy.KEEP_LAST and not 1 <= qos.depth <= 100_000:
        return SetParametersResult(successful=False, reason=f'depth {qos.depth} is not in [1, 100000]')
    return SetParametersResult(successful=True)


def _started(instance: str) -> tuple[int, str, int] | None:
    """Return the sort key (start time ns, host, pid) of a node instance text ``ns:host:pid``, None if malformed."""
    try:
        started, host, pid = instance.split(':')
        return int(started), host, int(pid)
    except ValueError:
        return None


def _qos_text(qos: QoSProfile) -> str:
    """Return e.g. ``reliable, volatile, keep_last 1000`` for the start-up line."""
    history = qos.history.name.lower() + (f' {qos.depth}' if qos.history == HistoryPolicy.KEEP_LAST else '')
    return f'{qos.reliability.name.lower()}, {qos.durability.name.lower()}, {history}'


_SPEC_NAMES = frozenset(s.name for s in PARAMETER_SPECS)


def _descriptor(spec: ParameterSpec) -> ParameterDescriptor:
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


@dataclass
class _Counters:
    """What /diagnostics reports; changed only under the node's lock."""

    requests: int = 0
    requests_failed: int = 0
    spectra_processed: int = 0
    spectra_rejected: int = 0
    psds_processed: int = 0
    psds_rejected: int = 0
    # Input spectra lost before the node took them: gaps in the publishers' sequence numbers, and the
    # middleware's own message-lost events (Fast DDS 2.14 does not report a reader's KEEP_LAST overflow).
    spectra_lost: int = 0
    spectra_lost_reported_by_dds: int = 0
    parameter_updates: int = 0
    parameter_updates_rejected: int = 0
    last_error: str = ''
    # Counts at the previous diagnostics message, to report new failures as WARN.
    reported_failures: int = 0

    @property
    def failures(self) -> int:
        return (self.requests_failed + self.spectra_rejected + self.psds_rejected + self.spectra_lost
                + self.spectra_lost_reported_by_dds)


class TyreWaveNode(Node):
    """The tyre model behind a service and a spectrum topic pair, with validated, atomically applied parameters."""

    def __init__(self, command_line: CommandLine | None = None, **kwargs: Any) -> None:
        """Declare every parameter, build the tyre from them, and create the service, topics and diagnostics.

        Parameters
        ----------
        command_line
            The checked command line (:func:`~tyre_wave_ros.ros.params_file.prepare_command_line`)
            that ``rclpy.init`` was given; its params files are checked against
            this node's name, and errors name the user's files.
        **kwargs
            Passed to :class:`rclpy.node.Node`.

        Raises
        ------
        ParameterError
            A parameter from the params file is unknown, of the wrong type or
            invalid, the whole set is inconsistent, a params file has no
            block that reaches this node, a QoS override is invalid, or
            another node with this name is running; the message names it.
        """
        super().__init__(NODE_NAME, **kwargs)
        started = time.monotonic()
        # Who started first, if two nodes with one name meet (on /diagnostics): earlier start, then host, then pid.
        self._instance = f'{time.time_ns()}:{socket.gethostname()}:{os.getpid()}'
        self._files: list[ParamsFile] = command_line.files if command_line is not None else []
        check_reaches_node(self._files, self.get_fully_qualified_name())
        self._lock = threading.Lock()
        self._counters = _Counters()
        self._gaps = SequenceGaps()
        # One group each: a long service request never holds up spectra (and the reverse); spectra stay in order.
        self._service_group = MutuallyExclusiveCallbackGroup()
        self._spectrum_group = MutuallyExclusiveCallbackGroup()
        for spec in PARAMETER_SPECS:
            self._declare(spec.name, spec.default, _descriptor(spec))
        for name, setting in NODE_SETTINGS.items():
            self._declare(name, setting.default, setting.descriptor(name))
        self._check_strings()
        try:
            self._tyre = TyreParameters.from_flat(self._tyre_values())
        except ParameterError as exc:
            raise ParameterError(f'{self._sources_text()}: {exc}') from None
        self._max_frequencies = int(self.get_parameter('max_frequencies').value)
        self._new_caches()
        self._check_qos_overrides()
        self._twins: dict[str, float] = {}   # instance -> monotonic time last seen on /diagnostics
        self._twin_watch = self.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics, 10,
                                                    event_callbacks=_NO_EVENTS_IN)
        self._duplicates = self._wait_for_duplicates(started)
        self._surrogates = SurrogateService(self.get_logger())   # built on a worker thread; exact until ready
        self._surrogates.rebuild(self._tyre)

        depth = int(self.get_parameter('qos_depth').value)
        self._service = self.create_service(GetDynamicStiffness, SERVICE_NAME, self._on_get_dynamic_stiffness,
                                            callback_group=self._service_group)
        # Event handlers: only the incompatible-QoS warnings of the four spectrum endpoints and the input's
        # message-lost count. rclpy's defaults (incompatible QoS and type on every endpoint: 15 waitables) cost
        # the single-threaded executor about 5 us each on every wake-up, i.e. every request and spectrum.
        self._publisher = self.create_publisher(HubForceSpectrum, OUTPUT_TOPIC, spectrum_qos(depth),
                                                event_callbacks=self._publisher_events(OUTPUT_TOPIC),
                                                qos_overriding_options=self._qos_options())
        self._subscription = self.create_subscription(
            DisplacementSpectrum, INPUT_TOPIC, self._on_spectrum, spectrum_qos(depth),
            callback_group=self._spectrum_group,
            event_callbacks=self._subscription_events(INPUT_TOPIC, message_lost=self._on_message_lost),
            qos_overriding_options=self._qos_options())
        self._psd_publisher = self.create_publisher(HubForcePsd, PSD_OUTPUT_TOPIC, spectrum_qos(depth),
                                                    event_callbacks=self._publisher_events(PSD_OUTPUT_TOPIC),
                                                    qos_overriding_options=self._qos_options())
        self._psd_subscription = self.create_subscription(DisplacementPsd, PSD_INPUT_TOPIC, self._on_psd,
                                                          spectrum_qos(depth), callback_group=self._spectrum_group,
                                                          event_callbacks=self._subscription_events(PSD_INPUT_TOPIC),
                                                          qos_overriding_options=self._qos_options())
        self._check_unknown_overrides()
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10,
                                                  event_callbacks=_NO_EVENTS_OUT)
        self._diagnostics_timer = self.create_timer(float(self.get_parameter('diagnostics_period_s').value),
                                                    self._publish_diagnostics)
        self.get_logger().info(
            f'loaded tyre {self._tyre.summary()}; service {self._service.service_name} '
            f'(GetDynamicStiffness, {len(quantities.names())} quantities); '
            f'{self._subscription.topic_name} ({_qos_text(self._subscription.qos_profile)}) '
            f'-> {self._publisher.topic_name} ({_qos_text(self._publisher.qos_profile)}); '
            f'{self._psd_subscription.topic_name} -> {self._psd_publisher.topic_name}; '
            f'diagnostics on {DIAGNOSTICS_TOPIC}')
        if self._duplicates > 1:
            self.get_logger().warning(self._duplicate_text())

    def destroy_node(self) -> None:
        """Stop the surrogate worker (a running build stops within one round of samples), then destroy the node."""
        surrogates = getattr(self, '_surrogates', None)     # absent if __init__ failed early
        if surrogates is not None:
            surrogates.close()
        super().destroy_node()

    def qualified_name(self, relative: str) -> str:
        """Return ``relative`` resolved in this node's namespace, e.g. ``/front_left/get_dynamic_stiffness``."""
        return f'{self.get_namespace().rstrip("/")}/{relative}'

    # -- start-up checks --
    def _source(self, name: str) -> str:
        return parameter_source(self._files, self.get_fully_qualified_name(), name)

    def _sources_text(self) -> str:
        paths = [f.path for f in self._files]
        return f'params file {", ".join(paths)}' if paths else 'parameters'

    def _check_strings(self) -> None:
        for name, override in self._parameter_overrides.items():
            if isinstance(override.value, str) and len(override.value) > MAX_STRING_CHARS:
                raise ParameterError(f'{self._source(name)}: parameter {name!r} is a string of '
                                     f'{len(override.value)} characters; at most {MAX_STRING_CHARS} are allowed')

    def _check_unknown_overrides(self) -> None:
        """Refuse parameters from the command line that neither this node nor rclpy declared (typos)."""
        unknown = sorted(set(self._parameter_overrides) - set(self._parameters))
        if not unknown:
            return
        sources = sorted({self._source(n) for n in unknown})
        qos = [n for n in unknown if n.startswith('qos_overrides.')]
        hint = ('; QoS overrides exist for ' + ', '.join(sorted(
            f'qos_overrides.{e.topic_name}.{kind}.<{"|".join(p.name.lower() for p in QOS_OVERRIDE_POLICIES)}>'
            for e, kind in ((self._subscription, 'subscription'), (self._publisher, 'publisher'))))) if qos else ''
        raise ParameterError(f'{"; ".join(sources)}: unknown parameter(s) {", ".join(map(repr, unknown))} for '
                             f'{self.get_fully_qualified_name()}; run "tyre-wave params" for the tyre parameters, '
                             f'docs/node.md for the node settings{hint}')

    def _qos_options(self) -> QoSOverridingOptions:
        return QoSOverridingOptions(QOS_OVERRIDE_POLICIES, callback=_check_qos_profile)

    def _check_qos_overrides(self) -> None:
        """Check the values of the spectrum topics' QoS overrides before rclpy applies them."""
        topics = {self.resolve_topic_name(INPUT_TOPIC): 'subscription', self.resolve_topic_name(OUTPUT_TOPIC):
                  'publisher', self.resolve_topic_name(PSD_INPUT_TOPIC): 'subscription',
                  self.resolve_topic_name(PSD_OUTPUT_TOPIC): 'publisher'}
        for name, override in self._parameter_overrides.items():
            parts = name.rsplit('.', 2)
            if not name.startswith('qos_overrides.') or len(parts) != 3:
                continue
            topic, entity, policy = parts[0][len('qos_overrides.'):], parts[1], parts[2]
            if topics.get(topic) != entity:
                continue        # not one of ours: refused as unknown after the endpoints exist
            value = override.value
            if policy == 'depth':
                ok = isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= 100_000
                allowed = 'an integer in [1, 100000]'
            elif policy in _QOS_CHOICES:
                ok = isinstance(value, str) and value.lower() in _QOS_CHOICES[policy]
                allowed = 'one of ' + ', '.join(_QOS_CHOICES[policy])
            else:
                continue        # refused as unknown
            if not ok:
                raise ParameterError(f'{self._source(name)}: parameter {name!r}: value {value_text(value)} is not '
                                     f'allowed; expected {allowed}')

    def _subscription_events(self, topic: str, message_lost: Any = None) -> SubscriptionEventCallbacks:
        """Event callbacks of an input topic: rclpy's incompatible-QoS warning (and ``message_lost``) only."""
        def incompatible(event: Any) -> None:
            self.get_logger().warning(
                f"New publisher discovered on topic '{self.resolve_topic_name(topic)}', offering incompatible QoS. No "
                f'messages will be received from it. Last incompatible policy: '
                f'{qos_policy_name_from_kind(event.last_policy_kind)}')
        return SubscriptionEventCallbacks(incompatible_qos=incompatible, message_lost=message_lost,
                                          use_default_callbacks=False)

    def _publisher_events(self, topic: str) -> PublisherEventCallbacks:
        """Event callbacks of an output topic: rclpy's incompatible-QoS warning only."""
        def incompatible(event: Any) -> None:
            self.get_logger().warning(
                f"New subscription discovered on topic '{self.resolve_topic_name(topic)}', requesting incompatible "
                f'QoS. No messages will be sent to it. Last incompatible policy: '
                f'{qos_policy_name_from_kind(event.last_policy_kind)}')
        return PublisherEventCallbacks(incompatible_qos=incompatible, use_default_callbacks=False)

    def _wait_for_duplicates(self, started: float) -> int:
        """Return how many nodes with this fully qualified name exist, after up to ``duplicate_check_s`` of discovery.

        Raises
        ------
        ParameterError
            Another node has this name and ``allow_duplicate_name`` is false.
        """
        wait_s = float(self.get_parameter('duplicate_check_s').value)
        allow = bool(self.get_parameter('allow_duplicate_name').value)
        count = self.nodes_with_my_name()
        while count < 2 and time.monotonic() - started < wait_s:
            time.sleep(0.05)
            count = self.nodes_with_my_name()
        if count > 1 and not allow:
            # The graph can still list a node that has just stopped: only a node heard on /diagnostics counts.
            # _on_diagnostics raises if it started before this one.
            executor = SingleThreadedExecutor(context=self.context)
            executor.add_node(self)
            try:
                deadline = time.monotonic() + wait_s + 2.0
                while not self._twins and time.monotonic() < deadline:
                    executor.spin_once(timeout_sec=0.05)
            finally:
                executor.remove_node(self)
                executor.shutdown()
            count = self.nodes_with_my_name() if self._twins else 1
        return count

    def nodes_with_my_name(self) -> int:
        """Return how many nodes (this one included) have this node's fully qualified name.

        The larger of what the ROS graph lists and what /diagnostics showed
        in the last three diagnostics periods (discovery may lag behind).
        """
        me = (self.get_name(), self.get_namespace())
        listed = sum(1 for entry in self.get_node_names_and_namespaces() if tuple(entry) == me)
        recent = time.monotonic() - 3 * float(self.get_parameter('diagnostics_period_s').value) - 1.0
        return max(listed, 1 + sum(1 for seen in getattr(self, '_twins', {}).values() if seen > recent))

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        """Notice another node with this name by its diagnostics; the later one stops unless duplicates are allowed.

        Raises
        ------
        ParameterError
            (out of the executor, so that main exits with code 2) this node
            started after the other and ``allow_duplicate_name`` is false.
        """
        mine = f'{self.get_fully_qualified_name()}: tyre model'
        for status in msg.status:
            if status.name != mine:
                continue
            other = next((kv.value for kv in status.values if kv.key == 'instance'), '')
            if other == self._instance or _started(other) is None:
                continue
            self._twins[other] = time.monotonic()
            if not self.get_parameter('allow_duplicate_name').value and _started(other) < _started(self._instance):
                pid, host = other.split(':')[2], other.split(':')[1]
                raise ParameterError(f'another node named {self.get_fully_qualified_name()} (pid {pid} on {host}) '
                                     'is already running, so both would answer every request and spectrum; start '
                                     'this one in its own namespace (-r __ns:=/front_left), stop the other, or give '
                                     '-p allow_duplicate_name:=true')

    def _duplicate_text(self) -> str:
        return (f'{self._duplicates} nodes named {self.get_fully_qualified_name()} are running; each answers every '
                'request and spectrum (start them in different namespaces)')

    # -- parameters --
    def _declare(self, name: str, default: Any, descriptor: ParameterDescriptor) -> None:
        override = self._parameter_overrides.get(name)
        if override is not None and isinstance(default, float) and override.type_ == Parameter.Type.INTEGER:
            # A params file may write 200000 for a double; accept it as ROS users expect.
            self._parameter_overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(override.value))
        try:
            self.declare_parameter(name, default, descriptor)
        except (rclpy.exceptions.InvalidParameterTypeException,
                rclpy.exceptions.InvalidParameterValueException) as exc:
            spec = next((s for s in PARAMETER_SPECS if s.name == name), None)
            if spec is not None:
                allowed = spec.range_text()
            elif name in NODE_SETTINGS:
                s = NODE_SETTINGS[name]
                kind = 'an integer' if isinstance(s.default, int) else 'a number'
                allowed = 'true or false' if isinstance(s.default, bool) else f'{kind} in [{s.minimum}, {s.maximum}]'
            else:
                allowed = 'see "tyre-wave params"'
            value = override.value if override is not None else default
            raise ParameterError(f'{self._source(name)}: parameter {name!r}: value {value_text(value)} is not '
                                 f'allowed; expected {allowed} ({type(exc).__name__})') from None

    def _tyre_values(self, changes: Sequence[Parameter] = ()) -> dict[str, Any]:
        values = {s.name: self.get_parameter(s.name).value for s in PARAMETER_SPECS}
        for p in changes:
            if p.name in values:
                values[p.name] = p.value
        return values

    def set_parameters_atomically(self, parameter_list: list[Parameter]) -> SetParametersResult:
        """Set parameters as rclpy does, counting every refusal on /diagnostics.

        rclpy's SetParameters and SetParametersAtomically services both end
        here, so refusals by type, range or read-only flag (decided by rclpy
        before the on-set callback) are counted as well as the node's own.
        """
        try:
            result = super().set_parameters_atomically(parameter_list)
        except ParameterNotDeclaredException as exc:
            self._count_rejected_update(f'{exc}')
            raise
        if not result.successful:
            self._count_rejected_update(result.reason)
        return result

    def _count_rejected_update(self, reason: str) -> None:
        with self._lock:
            self._counters.parameter_updates_rejected += 1
            self._counters.last_error = f'parameter update rejected: {value_text(reason, 300)}'

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Accept a set of changes only if the whole resulting tyre is valid (nothing half-applied)."""
        try:
            for p in params:
                if p.type_ == Parameter.Type.NOT_SET and (p.name in NODE_SETTINGS or p.name in _SPEC_NAMES):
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
            TyreParameters.from_flat(self._tyre_values(params))
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _new_caches(self) -> None:
        """Replace both caches by empty ones of size ``cache_size`` (caller holds the lock or is __init__)."""
        size = int(self.get_parameter('cache_size').value)
        self._hub_cache = HubForceCache(maxsize=size, chunk_size=EVALUATION_CHUNK)
        self._service_cache = LruCache(size)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        """Swap in the new tyre, limits and empty caches together (the on-set callback has validated them)."""
        if not any(p.name in _SPEC_NAMES or p.name in NODE_SETTINGS for p in params):
            return  # use_sim_time and other built-ins: the tyre is unchanged
        try:
            tyre = TyreParameters.from_flat(self._tyre_values())
        except ParameterError as exc:  # cannot happen after _validate_parameters; never raise into the executor
            self.get_logger().error(f'parameters {", ".join(p.name for p in params)}: {exc}; tyre unchanged')
            return
        with self._lock:
            self._tyre = tyre
            self._max_frequencies = int(self.get_parameter('max_frequencies').value)
            self._new_caches()
            self._counters.parameter_updates += 1
        self._surrogates.rebuild(tyre)
        self.get_logger().info(f'parameters {", ".join(p.name for p in params)} changed; tyre now {tyre.summary()}')

    @property
    def tyre(self) -> TyreParameters:
        """The tyre in force (an immutable snapshot)."""
        with self._lock:
            return self._tyre

    def _count_failure(self, kind: str, message: str) -> None:
        with self._lock:
            if kind == 'spectrum':
                self._counters.spectra_rejected += 1
            elif kind == 'psd':
                self._counters.psds_rejected += 1
            else:
                self._counters.requests_failed += 1
            self._counters.last_error = clip(f'{kind} rejected: {message}', TEXT_LIMIT)

    def _cached(self, cache: Any, key: Any, compute: Any, what: str) -> Any:
        """Return the cached value or :class:`Refused` of ``key``, else ``compute()`` it outside the lock.

        An exception of ``compute`` is stored as an internal :class:`Refused` (logged as an error, throttled),
        so a failing grid is computed once; the caller refuses non-finite results the same way.
        """
        with self._lock:
            hit = cache.lookup(key)
        if hit is not None:
            return hit
        try:
            with np.errstate(all='ignore'):
                value = compute()
        except (quantities.QuantityError, SpectrumError, ValueError) as exc:
            value = Refused(clip(str(exc), TEXT_LIMIT))
        except Exception as exc:  # noqa: BLE001 - the executor must never see an exception
            self.get_logger().error(clip(f'{what}: internal error: {exc!r} (further errors throttled; '
                                         'counts on /diagnostics)', TEXT_LIMIT),
                                    throttle_duration_sec=WARNING_THROTTLE_S)
            value = Refused(clip(f'internal error: {exc}', TEXT_LIMIT), internal=True)
        with self._lock:
            cache.store(key, value)
        return value

    # -- service --
    def _on_get_dynamic_stiffness(self, request: GetDynamicStiffness.Request,
                                  response: GetDynamicStiffness.Response) -> GetDynamicStiffness.Response:
        """Answer one request; never raises (errors and non-finite results come back as success=false)."""
        with self._lock:   # one snapshot: a parameter update during the evaluation does not mix tyres
            tyre, max_count, cache = self._tyre, self._max_frequencies, self._service_cache
            self._counters.requests += 1
        name = request.quantity
        try:
            if len(name) > ECHO_LIMIT:
                raise quantities.QuantityError(f'unknown quantity {quoted(name)}; known quantities: '
                                               f'{", ".join(quantities.names())}')
            quantities.get(name)
            f = check_frequencies(request.frequencies_hz, max_count)
        except (quantities.QuantityError, SpectrumError) as exc:
            return self._refuse_request(response, clip(str(exc), TEXT_LIMIT))
        except Exception as exc:  # noqa: BLE001 - the executor must never see an exception
            return self._refuse_request(response, clip(f'internal error reading the request: {exc}', TEXT_LIMIT))
        answer = self._cached(cache, (name, tyre, f.tobytes()),
                              lambda: _evaluate_checked(name, tyre, f, self._surrogates),
                              f'{SERVICE_NAME} {name!r}')
        if isinstance(answer, Refused):
            return self._refuse_request(response, f'{name}: {answer.reason}')
        values, unit = answer
        response.success = True
        response.message = ''
        response.frequencies_hz = to_field(f)
        fill_complex(response.value, values)
        response.unit = unit
        return response

    def _refuse_request(self, response: GetDynamicStiffness.Response, reason: str) -> GetDynamicStiffness.Response:
        self._count_failure('request', reason)
        response.success = False
        response.message = reason
        return response

    # -- spectra --
    def _on_message_lost(self, info: Any) -> None:
        """Count the input spectra the middleware reports lost (a DDS message-lost event)."""
        with self._lock:
            self._counters.spectra_lost_reported_by_dds += int(info.total_count_change)
            self._counters.last_error = f'{info.total_count_change} input spectra lost (reported by DDS)'

    def _on_spectrum(self, msg: DisplacementSpectrum, message_info: dict[str, Any]) -> None:
        """Publish the hub force of one displacement spectrum, or count and warn; never raises."""
        try:
            lost = self._gaps.add(message_info.get('publication_sequence_number'))
            with self._lock:
                tyre, max_count, cache = self._tyre, self._max_frequencies, self._hub_cache
                if lost:
                    self._counters.spectra_lost += lost
                    self._counters.last_error = (f'{lost} input spectra lost before the node took them '
                                                 '(publisher faster than the node; see qos_depth)')
            if lost:
                self.get_logger().warning(f'{self.qualified_name(INPUT_TOPIC)}: {lost} spectra lost before the node '
                                          'took them (further warnings throttled; counts on /diagnostics)',
                                          throttle_duration_sec=WARNING_THROTTLE_S)
            f, x = displacement_from_msg(msg, max_count)
            f = HubForceCache.grid(f)
            transfer = self._cached(cache, HubForceCache.key(tyre, f),
                                    lambda: _transfer_checked(cache, tyre, f, self._surrogates),
                                    INPUT_TOPIC)
            if isinstance(transfer, Refused):
                raise SpectrumError(transfer.reason)
            with np.errstate(all='ignore'):
                forces = hub_force_spectrum(transfer, x)
            bad = first_non_finite(getattr(forces, a) for a in ('total', 'contact_patch', 'free_belt',
                                                                'free_acoustic', 'forced_acoustic', 'circumferential'))
            if bad is not None:
                raise SpectrumError(f'the hub force at frequencies_hz[{bad}] = {float(f[bad])!r} Hz overflows the '
                                    f'float64 range (displacement_m[{bad}] = {complex(x[bad])!r} m is too large)')
            out = fill_hub_force(HubForceSpectrum(), msg.header, f, forces)
        except SpectrumError as exc:
            self._reject_spectrum(msg, str(exc))
            return
        except Exception as exc:  # noqa: BLE001 - the executor must never see an exception
            self.get_logger().error(clip(f'{INPUT_TOPIC}: internal error: {exc!r}', TEXT_LIMIT),
                                    throttle_duration_sec=WARNING_THROTTLE_S)
            self._reject_spectrum(msg, f'internal error: {exc}')
            return
        self._publisher.publish(out)
        with self._lock:
            self._counters.spectra_processed += 1

    def _on_psd(self, msg: DisplacementPsd) -> None:
        """Publish the hub-force PSD of one displacement PSD, or count and warn; never raises."""
        try:
            with self._lock:
                tyre, max_count, cache = self._tyre, self._max_frequencies, self._hub_cache
            f, s = displacement_psd_from_msg(msg, max_count)
            f = HubForceCache.grid(f)
            # Computed outside the lock (the service runs in another thread); a failing grid is cached as refused.
            transfer = self._cached(cache, HubForceCache.key(tyre, f),
                                    lambda: _transfer_checked(cache, tyre, f, self._surrogates),
                                    PSD_INPUT_TOPIC)
            if isinstance(transfer, Refused):
                raise SpectrumError(transfer.reason)
            out = fill_hub_force_psd(HubForcePsd(), msg.header, f, hub_force_psd(transfer, s))
        except (SpectrumError, SignalError) as exc:
            self._reject_spectrum(msg, str(exc), 'psd')
            return
        except Exception as exc:  # noqa: BLE001 - the executor must never see an exception
            self.get_logger().error(clip(f'{PSD_INPUT_TOPIC}: internal error: {exc!r}', TEXT_LIMIT),
                                    throttle_duration_sec=WARNING_THROTTLE_S)
            self._reject_spectrum(msg, f'internal error: {exc}', 'psd')
            return
        self._psd_publisher.publish(out)
        with self._lock:
            self._counters.psds_processed += 1

    def _reject_spectrum(self, msg: Any, reason: str, kind: str = 'spectrum') -> None:
        try:
            stamp = f'{msg.header.stamp.sec}.{msg.header.stamp.nanosec:09d}'
            frame = msg.header.frame_id
        except AttributeError:  # pragma: no cover - rclpy always delivers a full message
            stamp, frame = '?', '?'
        text = clip(f'stamp {stamp} frame {quoted(frame)}: {reason}', TEXT_LIMIT)
        self._count_failure(kind, text)
        topic = INPUT_TOPIC if kind == 'spectrum' else PSD_INPUT_TOPIC
        self.get_logger().warning(f'{self.qualified_name(topic)}: no hub force for {kind} {text} '
                                  '(further warnings throttled; counts on /diagnostics)',
                                  throttle_duration_sec=WARNING_THROTTLE_S)

    # -- diagnostics --
    def diagnostic_status(self) -> DiagnosticStatus:
        """Return the node's current DiagnosticStatus (tyre, counts, cache use, last error)."""
        with self._lock:
            c = self._counters
            tyre, hub_cache, service_cache = self._tyre, self._hub_cache, self._service_cache
            new_failures = c.failures - c.reported_failures
            c.reported_failures = c.failures
            values = {
                'tyre': clip(tyre.summary(), TEXT_LIMIT),
                'namespace': self.get_namespace(),
                'requests': c.requests,
                'requests_failed': c.requests_failed,
                'spectra_processed': c.spectra_processed,
                'spectra_rejected': c.spectra_rejected,
                'psds_processed': c.psds_processed,
                'psds_rejected': c.psds_rejected,
                'spectra_lost': c.spectra_lost,
                'spectra_lost_reported_by_dds': c.spectra_lost_reported_by_dds,
                'parameter_updates': c.parameter_updates,
                'parameter_updates_rejected': c.parameter_updates_rejected,
                'last_error': c.last_error,
                'hub_force_cache_entries': len(hub_cache),
                'hub_force_cache_hits': hub_cache.hits,
                'hub_force_cache_misses': hub_cache.misses,
                'service_cache_entries': len(service_cache),
                'service_cache_hits': service_cache.hits,
                'service_cache_misses': service_cache.misses,
            }
            last_error = c.last_error
        duplicates = self.nodes_with_my_name()
        values['nodes_with_this_name'] = duplicates
        values['instance'] = self._instance
        values.update(self._surrogates.diagnostics())
        if duplicates > 1 and duplicates != self._duplicates:
            self.get_logger().warning(f'{duplicates} nodes named {self.get_fully_qualified_name()} are running; each '
                                      'answers every request and spectrum (start them in different namespaces)')
        self._duplicates = duplicates
        status = DiagnosticStatus(name=f'{self.get_fully_qualified_name()}: tyre model',
                                  hardware_id=self.get_fully_qualified_name())
        if duplicates > 1:
            status.level = DiagnosticStatus.WARN
            status.message = self._duplicate_text()
        elif new_failures:
            status.level = DiagnosticStatus.WARN
            status.message = (f'{new_failures} bad or lost request(s)/spectra since the last report; '
                              f'last: {last_error}')
        else:
            status.level = DiagnosticStatus.OK
            status.message = f'serving {clip(tyre.name)}'
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        return status

    def _publish_diagnostics(self) -> None:
        try:
            array = DiagnosticArray(status=[self.diagnostic_status()])
            array.header.stamp = self.get_clock().now().to_msg()
            self._diagnostics.publish(array)
        except Exception as exc:  # noqa: BLE001 - the executor must never see an exception
            self.get_logger().error(f'diagnostics failed: {exc!r}', throttle_duration_sec=WARNING_THROTTLE_S)


def _foreground(surrogates: SurrogateService | None) -> contextlib.AbstractContextManager:
    """Mark exact work of the node: a running surrogate build pauses meanwhile (:meth:`SurrogateService.foreground`)."""
    return surrogates.foreground() if surrogates is not None else contextlib.nullcontext()


def _evaluate_checked(name: str, tyre: TyreParameters, f: np.ndarray,
                      surrogates: SurrogateService | None = None) -> tuple[np.ndarray, str] | Refused:
    """Evaluate quantity ``name`` in chunks of :data:`EVALUATION_CHUNK`; a non-finite value is a refusal.

    The certified surrogate of ``surrogates`` answers instead where it is ready and covers ``f``.
    """
    hit = surrogates.try_evaluate(name, tyre, f) if surrogates is not None else None
    if hit is not None:
        return hit
    parts, unit = [], ''
    with _foreground(surrogates):
        for i in range(0, f.size, EVALUATION_CHUNK):
            values, unit = quantities.evaluate(name, tyre, f[i:i + EVALUATION_CHUNK])
            parts.append(np.asarray(values, dtype=complex))
    values = np.concatenate(parts)
    bad = first_non_finite([values])
    if bad is not None:
        return Refused(f'the model gives a non-finite value (inf or NaN) at frequencies_hz[{bad}] = '
                       f'{float(f[bad])!r} Hz; no answer for this grid')
    return values, unit


def _transfer_checked(cache: HubForceCache, tyre: TyreParameters, f: np.ndarray,
                      surrogates: SurrogateService | None = None) -> Any:
    """Return the hub-force transfer of ``tyre`` on ``f``, or a :class:`Refused` if any part is not finite.

    From the certified surrogate of ``surrogates`` where it is ready and covers ``f``.
    """
    transfer = surrogates.hub_transfer(tyre, f) if surrogates is not None else None
    if transfer is None:
        with _foreground(surrogates):
            transfer = cache.compute(tyre, f)
    bad = first_non_finite(getattr(transfer, a) for a in ('total', 'contact_patch', 'free_belt', 'free_acoustic',
                                                          'forced_acoustic', 'circumferential'))
    if bad is not None:
        return Refused(f'the model gives a non-finite hub force (inf or NaN) at frequencies_hz[{bad}] = '
                       f'{float(f[bad])!r} Hz; no hub force for this grid')
    return transfer


@contextlib.contextmanager
def _stderr_kept_on_success() -> Iterator[None]:
    """Hold back what C code writes to stderr in the block; pass it on only if the block did not raise."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        ok = False
        try:
            yield
            ok = True
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            if ok:
                held.seek(0)
                sys.stderr.write(held.read().decode(errors='replace'))


def _start(argv: list[str], tmp: str, signals: ShutdownSignals) -> TyreWaveNode:
    """Check the command line, initialise rclpy and construct the node; every refusal is a ParameterError.

    ``signals`` is told once rclpy's signal handlers are installed (from then on a signal shuts the
    context down instead of raising KeyboardInterrupt).
    """
    command_line = prepare_command_line(argv, tmp)
    try:
        with _stderr_kept_on_success():      # rcl logs its own "Failed to parse global arguments" line
            rclpy.init(args=command_line.argv)
        signals.initialised()
        return TyreWaveNode(command_line)
    except (_rclpy.RCLError, rclpy.exceptions.NameValidationException) as exc:
        if signals.signalled.is_set():
            # A signal shut the context down while the node was built: its next endpoint failed with "rcl
            # node's context is invalid". A shutdown, not a refused command line.
            raise ExternalShutdownException() from None
        text = re.sub(r', at /\S+:\d+', '', str(exc)).replace('failed to initialize rcl: ', '').strip()
        raise ParameterError(f'ROS refused the command line: {command_line.user_path(text)}') from None


#: No event handlers on /diagnostics (see TyreWaveNode.__init__).
_NO_EVENTS_IN = SubscriptionEventCallbacks(use_default_callbacks=False)
_NO_EVENTS_OUT = PublisherEventCallbacks(use_default_callbacks=False)


class _SingleThreadedExecutor(SingleThreadedExecutor):
    #: rclpy's ``Executor.__del__`` reads ``self._sigint_gc``; a constructor cut short (a signal has shut the
    #: context down) never sets it, and the AttributeError was printed as "Exception ignored ... Traceback".
    _sigint_gc = None


class _MultiThreadedExecutor(MultiThreadedExecutor):
    _sigint_gc = None     # as in _SingleThreadedExecutor


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until SIGINT or SIGTERM; exit 0 on a clean shutdown, 2 on a bad start (one line on stderr)."""
    argv = list(sys.argv if args is None else args)
    if {'-h', '--help'} & set(non_ros_arguments(argv)):
        print(usage(), end='')
        return 0
    keep_freed_memory()          # large numpy temporaries reused, not faulted in again each call (allocator.py)
    # After rclpy.init a signal only shuts rclpy down: a KeyboardInterrupt raised then interrupted whatever
    # bytecode ran next, e.g. a Future.__del__, printed as "Exception ignored ... Traceback" (shutdown_signals).
    signals = ShutdownSignals().install()
    node = executor = None
    try:
        with tempfile.TemporaryDirectory(prefix='tyre_wave_node_params_') as tmp:
            try:
                node = _start(argv, tmp, signals)
                threads = int(node.get_parameter('executor_threads').value)
                executor = (_MultiThreadedExecutor(num_threads=threads) if threads > 1
                            else _SingleThreadedExecutor())
                rclpy.spin(node, executor=executor)
            except ParameterError as exc:
                print(f'{NODE_NAME}: error: {exc}', file=sys.stderr)
                return 2
            except (KeyboardInterrupt, ExternalShutdownException):
                pass
            except Exception:
                if rclpy.ok() and not signals.signalled.is_set():
                    raise
                # Cut short by the signal (a publish or take on a finished context, a conversion interrupted by
                # KeyboardInterrupt inside rclpy's C++): a shutdown, not an error.
            finally:
                signals.ignore()                              # a second Ctrl-C must not interrupt the clean-up
                if executor is not None:
                    executor.shutdown(timeout_sec=5.0)        # let running callbacks finish before the node goes
                if node is not None:
                    node.destroy_node()
                rclpy.try_shutdown()
    except KeyboardInterrupt:
        pass                                                  # interrupted before or after rclpy
    return 0


if __name__ == '__main__':
    sys.exit(main())
