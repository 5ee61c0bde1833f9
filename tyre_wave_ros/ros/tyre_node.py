"""``tyre_wave_node``: the ROS 2 adapter over the tyre model library.

Offers, relative to the node's namespace unless marked absolute:

* service ``get_dynamic_stiffness`` (``tyre_wave_interfaces/srv/GetDynamicStiffness``):
  any quantity of :mod:`tyre_wave_ros.model.quantities` at the requested
  frequencies, in request order; a bad request is answered ``success=false``
  with a message naming the problem; ``service_queue_depth`` requests wait
  while the node is busy, and those still dropped are counted
  (:class:`~tyre_wave_ros.ros.diagnostics.RequestWatch`);
* subscription ``contact_patch/displacement_spectrum``
  (``tyre_wave_interfaces/msg/DisplacementSpectrum``) and publication
  ``hub/force_spectrum`` (``tyre_wave_interfaces/msg/HubForceSpectrum``): one
  hub force spectrum per valid displacement spectrum, with the input's header
  and frequencies, each component = transfer (N/m) x displacement (m) from
  :mod:`tyre_wave_ros.model.hubforce`; an invalid spectrum, or one whose force
  would not be finite, gives no output, a throttled warning and a count on
  diagnostics, and so do spectra lost before the node took them (gaps in the
  publishers' sequence numbers);
* subscription ``contact_patch/displacement_psd`` and publication
  ``hub/force_psd``: the same for power spectral densities;
* subscription ``contact_patch/displacement_samples`` (``DisplacementSamples``)
  and publication ``hub/force_samples`` (``HubForceSamples``): one output per
  input chunk, same header, the streaming filter's state kept per stream
  (:mod:`~tyre_wave_ros.ros.time_domain`, filtered on its worker thread);
* ``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``, absolute): the tyre in
  force, counts of requests (answered, refused, lost), spectra processed and
  rejected, the last error; every ``diagnostics_period_s`` of wall time;
* one ROS parameter per tyre parameter of the schema
  (:data:`tyre_wave_ros.model.parameters.PARAMETER_SPECS`), each with a
  descriptor giving its unit and range, plus the node settings of
  :data:`~tyre_wave_ros.ros.settings.NODE_SETTINGS`; an update is validated as
  a whole tyre and applied atomically, or rejected with a reason and nothing
  changed (:mod:`~tyre_wave_ros.ros.tyre_parameters`).

Transfer functions are cached per (tyre, frequency grid), so repeated spectra
on one grid cost a multiplication; a parameter change drops the caches.  A
grid the model cannot serve is cached as a refusal
(:mod:`~tyre_wave_ros.ros.evaluation`).  The service, the spectra and the
parameter services run in separate callback groups, so with
``executor_threads`` above 1 one long request holds up neither spectra nor
parameter updates; each request and spectrum uses the tyre in force when it
arrived.  Client strings are echoed at most
:data:`~tyre_wave_ros.ros.runtime.ECHO_LIMIT` characters long.

It adds no physics: every number comes from the model library.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher

from tyre_wave_interfaces.msg import (
    DisplacementPsd,
    DisplacementSamples,
    DisplacementSpectrum,
    HubForcePsd,
    HubForceSamples,
    HubForceSpectrum,
)
from tyre_wave_interfaces.srv import GetDynamicStiffness

from ..model import quantities
from ..model.cache import LruCache
from ..model.evaluation import HubForceCache
from ..model.hubforce import hub_force_spectrum
from ..model.parameters import NODE_NAME, ParameterError, TyreParameters
from ..signal.errors import SignalError
from ..signal.force_psd import hub_force_psd
from .conversions import SpectrumError, check_frequencies, displacement_from_msg, fill_complex, fill_hub_force, to_field
from .diagnostics import (
    DIAGNOSTICS_TOPIC,
    WARNING_THROTTLE_S,
    RequestWatch,
    TyreCounters,
    build_status,
    create_diagnostics_timer,
    publish_status,
)
from .duplicate_name import DuplicateNames, instance_text
from .evaluation import EVALUATION_CHUNK, HUB_FORCE_PARTS, cached, evaluate_checked, transfer_checked
from .executors import executor_for
from .params_file import CommandLine, check_reaches_node, usage, value_text
from .psd_conversions import displacement_psd_from_msg, fill_hub_force_psd
from .qos import (
    NO_PUBLISHER_EVENTS,
    QOS_OVERRIDE_POLICIES,
    check_qos_overrides,
    publisher_events,
    qos_options,
    qos_text,
    service_qos,
    spectrum_qos,
    subscription_events,
)
from .runtime import ECHO_LIMIT, TEXT_LIMIT, Refused, SequenceGaps, clip, first_non_finite, quoted
from .sample_conversions import fill_hub_force_samples
from .settings import MAX_FREQUENCIES_LIMIT, NODE_SETTINGS
from .startup import CommandLineNode, node_main
from .surrogate_service import SurrogateService
from .time_domain import SAMPLES_INPUT_TOPIC, SAMPLES_OUTPUT_TOPIC, TimeDomainService
from .tyre_parameters import (
    ParameterSources,
    check_unknown_overrides,
    check_update,
    declare_parameters,
    is_tyre_or_setting,
    tyre_values,
)
from .uncertainty import NodeBands

__all__ = ['DIAGNOSTICS_TOPIC', 'INPUT_TOPIC', 'MAX_FREQUENCIES_LIMIT', 'NODE_SETTINGS', 'OUTPUT_TOPIC',
           'PSD_INPUT_TOPIC', 'PSD_OUTPUT_TOPIC', 'QOS_OVERRIDE_POLICIES', 'SERVICE_NAME', 'TyreWaveNode', 'main',
           'spectrum_qos']

SERVICE_NAME = 'get_dynamic_stiffness'
INPUT_TOPIC = 'contact_patch/displacement_spectrum'
OUTPUT_TOPIC = 'hub/force_spectrum'
PSD_INPUT_TOPIC = 'contact_patch/displacement_psd'
PSD_OUTPUT_TOPIC = 'hub/force_psd'


class TyreWaveNode(CommandLineNode):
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
        super().__init__(NODE_NAME, command_line, bare_blocks=True, **kwargs)
        started = time.monotonic()
        instance = instance_text()      # who started first, if two nodes with one name meet
        self._prepare(command_line)
        self._tyre = declare_parameters(self, self._parameter_overrides, self._sources)
        self._load_settings()
        self._names = DuplicateNames(self, instance, self._status_name())
        self._serve()
        self._names.watch(started, self._publish_diagnostics)   # serves meanwhile: off the start-up path

    def _prepare(self, command_line: CommandLine | None) -> None:
        """Check that the params files reach this node; create the lock, counters and callback groups."""
        files = command_line.files if command_line is not None else []
        check_reaches_node(files, self.get_fully_qualified_name())
        self._sources = ParameterSources(files, self.get_fully_qualified_name(), self.parameter_origins)
        self._lock = threading.Lock()
        self._counters = TyreCounters()
        self._gaps = SequenceGaps()
        # One group each: a long service request never holds up spectra (and the reverse); spectra stay in order.
        self._service_group = MutuallyExclusiveCallbackGroup()
        self._spectrum_group = MutuallyExclusiveCallbackGroup()

    def _load_settings(self) -> None:
        """Take the frequency limit and empty caches from the declared parameters; check the QoS overrides."""
        self._max_frequencies = int(self.get_parameter('max_frequencies').value)
        self._new_caches()
        self._bands = NodeBands(self._lock, self.get_logger())      # uncertainty.*: bands off unless a file is set
        self._bands.load(self, self._sources.of, self._tyre)
        check_qos_overrides(self._parameter_overrides, self._spectrum_endpoints(), self._sources.of)

    def _serve(self) -> None:
        """Start the surrogate worker, create the endpoints, parameter callbacks and diagnostics; log the start.

        Raises
        ------
        ParameterError
            The params files or the command line name a parameter the node does not have.
        """
        self._surrogates = SurrogateService(self.get_logger())   # built on a worker thread; exact until ready
        self._surrogates.rebuild(self._tyre)
        self._time_domain = TimeDomainService(self._publish_force_samples, self.get_logger())   # its own worker
        self._time_domain.set_tyre(self._tyre)
        self._create_endpoints(int(self.get_parameter('qos_depth').value))
        check_unknown_overrides(self._parameter_overrides, self._parameters, self._sources,
                                ((self._subscription.topic_name, 'subscription'),
                                 (self._publisher.topic_name, 'publisher')), self._spectrum_endpoints())
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10,
                                                  event_callbacks=NO_PUBLISHER_EVENTS)
        self._diagnostics_timer = create_diagnostics_timer(
            self, float(self.get_parameter('diagnostics_period_s').value), self._publish_diagnostics)
        self.get_logger().info(
            f'loaded tyre {self._tyre.summary()}; service {self._service.service_name} '
            f'(GetDynamicStiffness, {len(quantities.names())} quantities, {qos_text(self._service.qos_profile)}); '
            f'{self._subscription.topic_name} ({qos_text(self._subscription.qos_profile)}) '
            f'-> {self._publisher.topic_name} ({qos_text(self._publisher.qos_profile)}); '
            f'{self._psd_subscription.topic_name} -> {self._psd_publisher.topic_name}; '
            f'{self._samples_subscription.topic_name} -> {self._samples_publisher.topic_name}; '
            f'diagnostics on {DIAGNOSTICS_TOPIC} every {self.get_parameter("diagnostics_period_s").value:g} s '
            'of wall time')
        if self._names.count > 1:
            self.get_logger().warning(self._names.text())

    def _spectrum_endpoints(self) -> dict[str, str]:
        """Return the resolved spectrum topics, each with its endpoint kind, as QoS overrides name them."""
        return {self.resolve_topic_name(INPUT_TOPIC): 'subscription',
                self.resolve_topic_name(OUTPUT_TOPIC): 'publisher',
                self.resolve_topic_name(PSD_INPUT_TOPIC): 'subscription',
                self.resolve_topic_name(PSD_OUTPUT_TOPIC): 'publisher',
                self.resolve_topic_name(SAMPLES_INPUT_TOPIC): 'subscription',
                self.resolve_topic_name(SAMPLES_OUTPUT_TOPIC): 'publisher'}

    def _create_endpoints(self, depth: int) -> None:
        """Create the service and the four spectrum endpoints (``depth``: the spectra's default history depth).

        The service keeps ``service_queue_depth`` requests and answers; the requests it still drops are
        counted (:class:`~tyre_wave_ros.ros.diagnostics.RequestWatch`).

        Event handlers: only the incompatible-QoS warnings of the spectrum endpoints and the input's
        message-lost count; rclpy's defaults (incompatible QoS and type on every endpoint) would each be a
        waitable the executor checks on every wake-up, i.e. on every request and spectrum.
        """
        self._service = self.create_service(GetDynamicStiffness, SERVICE_NAME, self._on_get_dynamic_stiffness,
                                            qos_profile=service_qos(int(self.get_parameter('service_queue_depth')
                                                                        .value)),
                                            callback_group=self._service_group)
        self._requests = RequestWatch(self, self._service, self._on_requests_lost)
        self._publisher = self._output_publisher(HubForceSpectrum, OUTPUT_TOPIC, spectrum_qos(depth),
                                                 event_callbacks=publisher_events(self, OUTPUT_TOPIC),
                                                 qos_overriding_options=qos_options())
        self._subscription = self.create_subscription(
            DisplacementSpectrum, INPUT_TOPIC, self._on_spectrum, spectrum_qos(depth),
            callback_group=self._spectrum_group,
            event_callbacks=subscription_events(self, INPUT_TOPIC, message_lost=self._on_message_lost),
            qos_overriding_options=qos_options())
        self._psd_publisher = self._output_publisher(HubForcePsd, PSD_OUTPUT_TOPIC, spectrum_qos(depth),
                                                     event_callbacks=publisher_events(self, PSD_OUTPUT_TOPIC),
                                                     qos_overriding_options=qos_options())
        self._psd_subscription = self.create_subscription(DisplacementPsd, PSD_INPUT_TOPIC, self._on_psd,
                                                          spectrum_qos(depth), callback_group=self._spectrum_group,
                                                          event_callbacks=subscription_events(self, PSD_INPUT_TOPIC),
                                                          qos_overriding_options=qos_options())
        self._samples_publisher = self._output_publisher(HubForceSamples, SAMPLES_OUTPUT_TOPIC, spectrum_qos(depth),
                                                         event_callbacks=publisher_events(self, SAMPLES_OUTPUT_TOPIC),
                                                         qos_overriding_options=qos_options())
        self._samples_subscription = self.create_subscription(
            DisplacementSamples, SAMPLES_INPUT_TOPIC, self._on_samples, spectrum_qos(depth),
            callback_group=self._spectrum_group, event_callbacks=subscription_events(self, SAMPLES_INPUT_TOPIC),
            qos_overriding_options=qos_options())

    def _output_publisher(self, msg_type: type, topic: str, qos: Any, **kwargs: Any) -> Publisher:
        """Create the publisher of one output topic (the managed node makes them lifecycle publishers)."""
        return self.create_publisher(msg_type, topic, qos, **kwargs)

    def destroy_node(self) -> None:
        """Stop the surrogate worker (a running build stops within one round of samples), then destroy the node."""
        surrogates = getattr(self, '_surrogates', None)     # absent if __init__ failed early
        if surrogates is not None:
            surrogates.close()
        time_domain = getattr(self, '_time_domain', None)
        if time_domain is not None:
            time_domain.close()
        super().destroy_node()

    def qualified_name(self, relative: str) -> str:
        """Return ``relative`` resolved in this node's namespace, e.g. ``/front_left/get_dynamic_stiffness``."""
        return f'{self.get_namespace().rstrip("/")}/{relative}'

    def nodes_with_my_name(self) -> int:
        """Return how many nodes (this one included) have this node's fully qualified name (see DuplicateNames)."""
        return self._names.nodes_with_the_name()

    @property
    def tyre(self) -> TyreParameters:
        """The tyre in force (an immutable snapshot)."""
        with self._lock:
            return self._tyre

    # -- parameters --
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
            self._counters.reject_update(value_text(reason, 300))

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Accept a set of changes only if the whole resulting tyre is valid (nothing half-applied)."""
        result = check_update(self, params)
        return self._bands.check(self, params) if result.successful else result

    def _new_caches(self) -> None:
        """Replace both caches by empty ones of size ``cache_size`` (caller holds the lock or is __init__)."""
        size = int(self.get_parameter('cache_size').value)
        self._hub_cache = HubForceCache(maxsize=size, chunk_size=EVALUATION_CHUNK)
        self._service_cache = LruCache(size)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        """Swap in the new tyre, limits and empty caches together (the on-set callback has validated them)."""
        params = self._bands.apply(self, params, self._tyre)   # uncertainty.*: swapped in there, tyre unchanged
        if not any(is_tyre_or_setting(p.name) for p in params):
            return  # use_sim_time and other built-ins: the tyre is unchanged
        try:
            tyre = TyreParameters.from_flat(tyre_values(self))
        except ParameterError as exc:  # cannot happen after _validate_parameters; never raise into the executor
            self.get_logger().error(f'parameters {", ".join(p.name for p in params)}: {exc}; tyre unchanged')
            return
        with self._lock:
            self._tyre = tyre
            self._max_frequencies = int(self.get_parameter('max_frequencies').value)
            self._new_caches()
            self._counters.parameter_updates += 1
        self._surrogates.rebuild(tyre)
        self._time_domain.set_tyre(tyre)      # chunks from now on; each stream's new filter starts from rest
        self.get_logger().info(f'parameters {", ".join(p.name for p in params)} changed; tyre now {tyre.summary()}')

    # -- service --
    def _on_get_dynamic_stiffness(self, request: GetDynamicStiffness.Request,
                                  response: GetDynamicStiffness.Response) -> GetDynamicStiffness.Response:
        """Answer one request; never raises (errors and non-finite results come back as success=false)."""
        self._count_lost_requests()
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
        answer = cached(self._lock, cache, (name, tyre, f.tobytes()),
                        lambda: evaluate_checked(name, tyre, f, self._surrogates),
                        self.get_logger(), f'{SERVICE_NAME} {name!r}')
        if isinstance(answer, Refused):
            return self._refuse_request(response, f'{name}: {answer.reason}')
        values, unit = answer
        response.success = True
        response.message = ''
        response.frequencies_hz = to_field(f)
        fill_complex(response.value, values)
        response.unit = unit
        self._bands.fill_response(response, name, tyre, f, values, self._surrogates)   # nothing when off
        return response

    def _count_lost_requests(self) -> None:
        """Count the requests that never reached the callback (gaps in the clients' numbers); never raises."""
        try:
            self._requests.drain()
        except Exception as exc:  # noqa: BLE001 - the executor must never see an exception
            self.get_logger().error(f'{SERVICE_NAME}: counting lost requests failed: {exc!r}',
                                    throttle_duration_sec=WARNING_THROTTLE_S)

    def _on_requests_lost(self, lost: int) -> None:
        depth = self._service.qos_profile.depth
        with self._lock:
            self._counters.requests_lost += lost
            self._counters.last_problem = (f'{lost} request(s) lost before the node took them (more waiting at '
                                           f'once than service_queue_depth = {depth})')
        self.get_logger().warning(f'{self._service.service_name}: {lost} request(s) lost before the node took them: '
                                  f'more clients waiting at once than service_queue_depth = {depth} (further '
                                  'warnings throttled; counts on /diagnostics)',
                                  throttle_duration_sec=WARNING_THROTTLE_S)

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
            self._counters.last_problem = f'{info.total_count_change} input spectra lost (reported by DDS)'

    def _on_spectrum(self, msg: DisplacementSpectrum, message_info: dict[str, Any]) -> None:
        """Publish the hub force of one displacement spectrum, or count and warn; never raises."""
        try:
            lost = self._gaps.add(message_info.get('publication_sequence_number'))
            with self._lock:
                tyre, max_count, cache = self._tyre, self._max_frequencies, self._hub_cache
                if lost:
                    self._counters.spectra_lost += lost
                    self._counters.last_problem = (f'{lost} input spectra lost before the node took them '
                                                   '(publisher faster than the node; see qos_depth)')
            if lost:
                self.get_logger().warning(f'{self.qualified_name(INPUT_TOPIC)}: {lost} spectra lost before the node '
                                          'took them (further warnings throttled; counts on /diagnostics)',
                                          throttle_duration_sec=WARNING_THROTTLE_S)
            f, x = displacement_from_msg(msg, max_count)
            f = HubForceCache.grid(f)
            transfer = cached(self._lock, cache, HubForceCache.key(tyre, f),
                              lambda: transfer_checked(cache, tyre, f, self._surrogates),
                              self.get_logger(), INPUT_TOPIC)
            if isinstance(transfer, Refused):
                raise SpectrumError(transfer.reason)
            with np.errstate(all='ignore'):
                forces = hub_force_spectrum(transfer, x)
            bad = first_non_finite(getattr(forces, a) for a in HUB_FORCE_PARTS)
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
            transfer = cached(self._lock, cache, HubForceCache.key(tyre, f),
                              lambda: transfer_checked(cache, tyre, f, self._surrogates),
                              self.get_logger(), PSD_INPUT_TOPIC)
            if isinstance(transfer, Refused):
                raise SpectrumError(transfer.reason)
            out = fill_hub_force_psd(HubForcePsd(), msg.header, f, hub_force_psd(transfer, s))
            self._bands.fill_psd(out, tyre, f, self._surrogates)     # the uncertainty band; nothing when off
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

    def _on_samples(self, msg: DisplacementSamples) -> None:
        """Queue one chunk of displacement samples for the time-domain worker (checked first); never raises."""
        try:
            self._time_domain.submit(msg)
        except Exception as exc:  # noqa: BLE001 - the executor must never see an exception
            self.get_logger().error(clip(f'{SAMPLES_INPUT_TOPIC}: internal error: {exc!r}', TEXT_LIMIT),
                                    throttle_duration_sec=WARNING_THROTTLE_S)

    def _publish_force_samples(self, header: Any, sample_rate_hz: float, samples: Any) -> None:
        """Publish the hub-force samples of one chunk (on the time-domain worker's thread)."""
        self._samples_publisher.publish(fill_hub_force_samples(HubForceSamples(), header, sample_rate_hz,
                                                               samples.as_dict()))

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

    def _count_failure(self, kind: str, message: str) -> None:
        with self._lock:
            if kind == 'spectrum':
                self._counters.spectra_rejected += 1
            elif kind == 'psd':
                self._counters.psds_rejected += 1
            else:
                self._counters.requests_failed += 1
            self._counters.last_problem = clip(f'{kind} rejected: {message}', TEXT_LIMIT)

    # -- diagnostics --
    def _status_name(self) -> str:
        return f'{self.get_fully_qualified_name()}: tyre model'

    def diagnostic_status(self) -> DiagnosticStatus:
        """Return the node's current DiagnosticStatus (tyre, counts, cache use, last error)."""
        self._count_lost_requests()
        with self._lock:
            c = self._counters
            tyre, hub_cache, service_cache = self._tyre, self._hub_cache, self._service_cache
            new_failures = c.new_problems()
            values = {
                'tyre': clip(tyre.summary(), TEXT_LIMIT),
                'namespace': self.get_namespace(),
                **c.values(),
                'hub_force_cache_entries': len(hub_cache),
                'hub_force_cache_hits': hub_cache.hits,
                'hub_force_cache_misses': hub_cache.misses,
                'service_cache_entries': len(service_cache),
                'service_cache_hits': service_cache.hits,
                'service_cache_misses': service_cache.misses,
            }
            last_error = c.last_problem
        duplicates = self._names.refresh()
        values['nodes_with_this_name'] = duplicates
        values['instance'] = self._names.instance
        values.update(self._surrogates.diagnostics())
        values.update(self._bands.diagnostics())
        values.update(self._time_domain.diagnostics())
        new_samples, last_samples = self._time_domain.new_problems()
        if duplicates > 1:
            warning = self._names.text()
        elif new_failures:
            warning = f'{new_failures} bad or lost request(s)/spectra since the last report; last: {last_error}'
        elif new_samples:
            warning = (f'{new_samples} refused or dropped sample chunk(s) or stream restart(s) since the last report; '
                       f'last: {last_samples}')
        else:
            warning = ''
        return build_status(self._status_name(), self.get_fully_qualified_name(), values, warning,
                            f'serving {clip(tyre.name)}')

    def _publish_diagnostics(self) -> None:
        publish_status(self, self._diagnostics, self.diagnostic_status)


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until SIGINT or SIGTERM; exit 0 on a clean shutdown, 2 on a bad start (one line on stderr)."""
    return node_main(NODE_NAME, sys.argv if args is None else args, usage(), TyreWaveNode,
                     executor=lambda node: executor_for(int(node.get_parameter('executor_threads').value)),
                     cut_short=lambda signals: signals.signalled.is_set() or not rclpy.ok(), rekey_bare_blocks=True)


if __name__ == '__main__':
    sys.exit(main())
