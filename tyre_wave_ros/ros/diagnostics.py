"""What both nodes report on ``/diagnostics``: their counters and the building and publishing of the status.

Each node counts what it did and what went wrong in a :class:`Counters`
subclass (:class:`TyreCounters`, :class:`EstimatorCounters`), changed only
under the node's lock.  Every ``diagnostics_period_s`` a node publishes one
``DiagnosticStatus`` (:func:`build_status`): ``WARN`` with a message when
something went wrong since the previous report (:meth:`Counters.new_problems`),
else ``OK``; the values are the counters, in the order each node has always
listed them, plus what the node adds.  :func:`publish_status` never lets an
exception reach the executor.  :func:`create_diagnostics_timer` runs on the
steady clock, so a node under ``use_sim_time`` reports before any ``/clock``
arrives and while the simulated time stands still.

:class:`RequestWatch` counts the service requests that never reached the
node's callback (its queue was full): from ROS 2 service introspection it
learns which client sent each request it took, and :class:`RequestGaps`
counts the gaps in each client's sequence numbers.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.callback_groups import CallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.serialization import deserialize_message
from rclpy.service import Service
from rclpy.service_introspection import ServiceIntrospectionState
from rclpy.timer import Timer
from service_msgs.msg import ServiceEventInfo

from .qos import NO_SUBSCRIPTION_EVENTS, spectrum_qos

__all__ = ['DIAGNOSTICS_TOPIC', 'MAX_TRACKED_CLIENTS', 'WARNING_THROTTLE_S', 'Counters', 'EstimatorCounters',
           'RequestGaps', 'RequestWatch', 'TyreCounters', 'build_status', 'create_diagnostics_timer',
           'event_metadata', 'publish_status']

DIAGNOSTICS_TOPIC = '/diagnostics'
#: Seconds between two warnings about rejected input of one kind (the count is on /diagnostics).
WARNING_THROTTLE_S = 5.0
#: Service clients whose last request number is remembered (least recently heard out first).
MAX_TRACKED_CLIENTS = 10_000
#: History depth of the service-event reader: the node drains it on every request and diagnostics period.
EVENT_QUEUE_DEPTH = 1000


@dataclass
class Counters:
    """What both nodes count: parameter updates, the last problem and what the previous report covered."""

    parameter_updates: int = 0
    parameter_updates_rejected: int = 0
    #: The last problem in words (``last_error`` of the tyre node, ``last_warning`` of the estimator).
    last_problem: str = ''
    #: :attr:`problems` at the previous report: newer ones make the status WARN.
    reported_problems: int = 0

    @property
    def problems(self) -> int:
        """Return how many problems were counted in all (rejected, lost, restarted, suppressed input)."""
        return 0

    def new_problems(self) -> int:
        """Return the problems counted since the previous call and mark them reported."""
        new = self.problems - self.reported_problems
        self.reported_problems = self.problems
        return new

    def reject_update(self, reason: str) -> None:
        """Count a refused parameter update."""
        self.parameter_updates_rejected += 1
        self.last_problem = f'parameter update rejected: {reason}'


@dataclass
class TyreCounters(Counters):
    """What ``tyre_wave_node`` reports."""

    requests: int = 0
    requests_failed: int = 0
    # Requests that never reached the service callback: gaps in the clients' request sequence numbers.
    requests_lost: int = 0
    spectra_processed: int = 0
    spectra_rejected: int = 0
    psds_processed: int = 0
    psds_rejected: int = 0
    # Input spectra lost before the node took them: gaps in the publishers' sequence numbers, and the
    # middleware's own message-lost events (Fast DDS 2.14 does not report a reader's KEEP_LAST overflow).
    spectra_lost: int = 0
    spectra_lost_reported_by_dds: int = 0

    @property
    def problems(self) -> int:
        """Return the failed or lost requests and the rejected or lost spectra and PSDs."""
        return (self.requests_failed + self.requests_lost + self.spectra_rejected + self.psds_rejected
                + self.spectra_lost + self.spectra_lost_reported_by_dds)

    def values(self) -> dict[str, Any]:
        """Return the counts as /diagnostics lists them."""
        return {
            'requests': self.requests,
            'requests_failed': self.requests_failed,
            'requests_lost': self.requests_lost,
            'spectra_processed': self.spectra_processed,
            'spectra_rejected': self.spectra_rejected,
            'psds_processed': self.psds_processed,
            'psds_rejected': self.psds_rejected,
            'spectra_lost': self.spectra_lost,
            'spectra_lost_reported_by_dds': self.spectra_lost_reported_by_dds,
            'parameter_updates': self.parameter_updates,
            'parameter_updates_rejected': self.parameter_updates_rejected,
            'last_error': self.last_problem,
        }


@dataclass
class EstimatorCounters(Counters):
    """What ``spectrum_estimator_node`` reports; ``streams`` maps each frame id to its rate."""

    chunks_received: int = 0
    chunks_rejected: int = 0
    samples_accepted: int = 0
    restarts_gap: int = 0
    restarts_rate_change: int = 0
    restarts_parameters: int = 0
    estimates_published: int = 0
    estimates_suppressed: int = 0
    #: Streams forgotten after ``stream_idle_s`` without a chunk (their frame ids may start again).
    streams_expired: int = 0
    streams: dict[str, str] = field(default_factory=dict)

    @property
    def problems(self) -> int:
        """Return the refused chunks, the restarts by a gap or a rate change and the suppressed estimates."""
        return self.chunks_rejected + self.restarts_gap + self.restarts_rate_change + self.estimates_suppressed

    def values(self) -> dict[str, Any]:
        """Return the counts as /diagnostics lists them."""
        return {
            'chunks_received': self.chunks_received,
            'chunks_rejected': self.chunks_rejected,
            'samples_accepted': self.samples_accepted,
            'restarts_gap': self.restarts_gap,
            'restarts_rate_change': self.restarts_rate_change,
            'restarts_parameters': self.restarts_parameters,
            'estimates_published': self.estimates_published,
            'estimates_suppressed': self.estimates_suppressed,
            'streams_expired': self.streams_expired,
            'parameter_updates': self.parameter_updates,
            'parameter_updates_rejected': self.parameter_updates_rejected,
            'streams': ', '.join(f'{k or "(no frame id)"}: {v}' for k, v in sorted(self.streams.items())),
            'last_warning': self.last_problem,
        }


def build_status(name: str, hardware_id: str, values: dict[str, Any], warning: str, ok_message: str
                 ) -> DiagnosticStatus:
    """Return a DiagnosticStatus: WARN with ``warning`` if there is one, else OK with ``ok_message``."""
    status = DiagnosticStatus(name=name, hardware_id=hardware_id)
    if warning:
        status.level = DiagnosticStatus.WARN
        status.message = warning
    else:
        status.level = DiagnosticStatus.OK
        status.message = ok_message
    status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
    return status


def publish_status(node: Node, publisher: Publisher, status: Callable[[], DiagnosticStatus]) -> None:
    """Publish ``status()`` as a DiagnosticArray stamped now; log a failure (throttled), never raise."""
    try:
        array = DiagnosticArray(status=[status()])
        array.header.stamp = node.get_clock().now().to_msg()
        publisher.publish(array)
    except Exception as exc:  # noqa: BLE001 - the executor must never see an exception
        node.get_logger().error(f'diagnostics failed: {exc!r}', throttle_duration_sec=WARNING_THROTTLE_S)


def create_diagnostics_timer(node: Node, period_s: float, callback: Callable[[], None]) -> Timer:
    """Return a timer calling ``callback`` every ``period_s`` of the steady clock, whatever ``use_sim_time`` says.

    A timer on the node's clock stands still under ``use_sim_time`` until a ``/clock`` arrives, and then
    follows the simulated time (1000 times faster in a fast replay); diagnostics are about the process, so
    they follow the wall.  The messages' stamps stay on the node's clock, as every stamp of a simulation.
    """
    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


class RequestGaps:
    """Count the requests each service client sent that never reached the node: gaps in its sequence numbers.

    A client numbers its requests 1, 2, 3, ... (the sequence numbers of its
    request writer, named by the writer's GID).  A number more than one past
    the client's previous one, or above 1 for a client not heard before, means
    the requests between were lost on the way (a full request queue drops the
    oldest waiting request).  A request lost after a client's last request
    taken is counted when the client calls again.  At most ``max_clients``
    clients are remembered, least recently heard out first; a forgotten
    client is taken as new when it calls again.
    """

    def __init__(self, max_clients: int = MAX_TRACKED_CLIENTS) -> None:
        self.max_clients = max_clients
        self._last: OrderedDict[bytes, int] = OrderedDict()    # client GID -> last sequence number taken
        self.lost = 0

    def add(self, client_gid: bytes, sequence_number: int) -> int:
        """Account for one request taken; return how many requests of that client were found missing before it."""
        last = self._last.get(client_gid, 0)
        missing = max(0, int(sequence_number) - last - 1)
        if sequence_number > last:
            self._last[client_gid] = int(sequence_number)
        self._last.move_to_end(client_gid)
        while len(self._last) > self.max_clients:
            self._last.popitem(last=False)
        self.lost += missing
        return missing


class _NeverExecuted(CallbackGroup):
    """A callback group whose entities the executor never waits on: the node reads them itself."""

    def can_execute(self, entity: Any) -> bool:
        """Return False: no executor runs these entities."""
        return False

    def beginning_execution(self, entity: Any) -> bool:
        """Return False (never called, since :meth:`can_execute` is False)."""
        return False

    def ending_execution(self, entity: Any) -> None:
        """Do nothing."""


class RequestWatch:
    """Count the requests of ``service`` that never reached its callback, from ROS 2 service introspection.

    rclpy hands a service callback neither the client nor the request's
    sequence number, so the service publishes its events (metadata only:
    client GID and sequence number, no contents) on
    ``<service>/_service_event``, a hidden topic that ``ros2 service echo``
    also reads; the node takes its own events from a reader that no executor
    waits on (:meth:`drain`, on every request and every diagnostics period),
    so they cost no wake-up of the executor.

    Parameters
    ----------
    node
        The node of the service.
    service
        The service whose requests are counted.
    on_lost
        Called with the number of requests found lost (> 0), from :meth:`drain`.
    """

    def __init__(self, node: Node, service: Service, on_lost: Callable[[int], None]) -> None:
        qos = spectrum_qos(EVENT_QUEUE_DEPTH)
        service.configure_introspection(node.get_clock(), qos, ServiceIntrospectionState.METADATA)
        self.gaps = RequestGaps()
        self._on_lost = on_lost
        self._lock = threading.Lock()
        self._events = node.create_subscription(service.srv_type.Event, f'{service.service_name}/_service_event',
                                                lambda _msg: None, qos, callback_group=_NeverExecuted(),
                                                event_callbacks=NO_SUBSCRIPTION_EVENTS)

    def close(self, node: Node) -> None:
        """Destroy the reader of the service's events (``node``: the node given at creation)."""
        node.destroy_subscription(self._events)

    def drain(self) -> None:
        """Take every pending service event and count the gaps of the requests received.

        The events are taken serialised and read by :func:`event_metadata` (a typed take builds a Python
        message of each, several times the cost, on the service's own path); an event in another encoding
        is deserialised.
        """
        lost = 0
        with self._lock:
            while True:
                with self._events.handle:
                    taken = self._events.handle.take_message(self._events.msg_type, True)
                if taken is None:
                    break
                event = event_metadata(taken[0])
                if event is None:
                    info = deserialize_message(taken[0], self._events.msg_type).info
                    event = (int(info.event_type), bytes(info.client_gid), int(info.sequence_number))
                if event[0] == ServiceEventInfo.REQUEST_RECEIVED:
                    lost += self.gaps.add(event[1], event[2])
        if lost:
            self._on_lost(lost)


#: Encapsulation of little-endian classic CDR, the first two bytes of a serialised message (XCDR1, as rmw writes).
_CDR_LE = b'\x00\x01'
#: End of the ``ServiceEventInfo`` a service event starts with, in bytes after the 4-byte encapsulation header:
#: ``uint8 event_type`` at 0, ``builtin_interfaces/Time stamp`` at 4, ``char[16] client_gid`` at 12 and, aligned
#: to 8, ``int64 sequence_number`` at 32.
_EVENT_INFO_END = 40


def event_metadata(serialized: bytes) -> tuple[int, bytes, int] | None:
    """Return ``(event_type, client_gid, sequence_number)`` of a serialised service event (``<srv>_Event``).

    Read at the fixed offsets of the ``info`` field (``service_msgs/msg/ServiceEventInfo``) in little-endian
    classic CDR; None for any other encoding or a message too short, which the caller then deserialises.
    """
    if len(serialized) < 4 + _EVENT_INFO_END or serialized[:2] != _CDR_LE:
        return None
    data = memoryview(serialized)[4:]
    return data[0], bytes(data[12:28]), int.from_bytes(data[32:40], 'little', signed=True)
