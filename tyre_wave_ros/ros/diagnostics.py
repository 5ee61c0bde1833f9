"""What both nodes report on ``/diagnostics``: their counters and the building and publishing of the status.

Each node counts what it did and what went wrong in a :class:`Counters`
subclass (:class:`TyreCounters`, :class:`EstimatorCounters`), changed only
under the node's lock.  Every ``diagnostics_period_s`` a node publishes one
``DiagnosticStatus`` (:func:`build_status`): ``WARN`` with a message when
something went wrong since the previous report (:meth:`Counters.new_problems`),
else ``OK``; the values are the counters, in the order each node has always
listed them, plus what the node adds.  :func:`publish_status` never lets an
exception reach the executor.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.publisher import Publisher

__all__ = ['DIAGNOSTICS_TOPIC', 'WARNING_THROTTLE_S', 'Counters', 'EstimatorCounters', 'TyreCounters',
           'build_status', 'publish_status']

DIAGNOSTICS_TOPIC = '/diagnostics'
#: Seconds between two warnings about rejected input of one kind (the count is on /diagnostics).
WARNING_THROTTLE_S = 5.0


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
        """Return the failed requests and the rejected or lost spectra and PSDs."""
        return (self.requests_failed + self.spectra_rejected + self.psds_rejected + self.spectra_lost
                + self.spectra_lost_reported_by_dds)

    def values(self) -> dict[str, Any]:
        """Return the counts as /diagnostics lists them."""
        return {
            'requests': self.requests,
            'requests_failed': self.requests_failed,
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
