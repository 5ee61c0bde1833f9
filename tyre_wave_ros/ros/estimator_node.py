"""``spectrum_estimator_node``: time samples of the contact-patch displacement in, Welch PSD and spectrum out.

Relative to the node's namespace unless marked absolute:

* subscribes ``contact_patch/displacement_samples``
  (``tyre_wave_interfaces/msg/DisplacementSamples``): chunks of samples, the
  header stamp being the time of the first sample of the chunk;
* keeps the newest ``segment_length + (averages - 1) * step`` samples of each
  stream (one stream per ``header.frame_id``) in a ring buffer, and every
  ``hop`` samples, once the buffer is full, publishes

  - ``contact_patch/displacement_psd`` (``DisplacementPsd``): the one-sided
    Welch PSD (m^2/Hz) of the buffer, ``averages`` segments of
    ``segment_length`` samples, ``overlap``, ``window``, ``detrend``;
  - ``contact_patch/displacement_spectrum`` (``DisplacementSpectrum``): the
    complex amplitude spectrum (m) of the newest segment, scaled so that a
    sine of amplitude A on a bin reads A there (``2 X_k / sum(w)``; the
    window's coherent gain is divided out), phase referred to the segment's
    first sample, time convention ``exp(+i omega t)``;

  both with the stamp of the first sample of the newest segment and the
  input's frame id, so a ``tyre_wave_node`` in the same namespace turns them
  into ``hub/force_psd`` and ``hub/force_spectrum``;
* a gap in the stamps (more than ``gap_tolerance_samples`` sample periods off)
  or a change of ``sample_rate_hz`` restarts that stream's buffer, with a
  warning and a count on ``/diagnostics``: no estimate mixes two rates or
  two pieces of a record;
* a bad chunk (NaN or absurd samples, zero or negative rate, empty, longer
  than ``max_chunk_samples``) is refused, warned about (throttled) and
  counted; the node keeps running and publishes nothing made from it;
* at most :data:`MAX_STREAMS` streams at once: a refused chunk opens none,
  and a stream without an accepted chunk for ``stream_idle_s`` (wall time)
  is forgotten, so silent frame ids make room for new ones;
* ``/diagnostics`` (absolute): counts of chunks, samples, refusals,
  restarts, expired streams and estimates, every ``diagnostics_period_s`` of
  wall time (also under ``use_sim_time`` without a ``/clock``).

Parameters have descriptors with ranges; a change is validated as a whole
(``WelchSettings``) and applied atomically, restarting every buffer, or
rejected with a reason and nothing changed.  The signal processing is
:mod:`tyre_wave_ros.signal` (no ROS there); this module is the adapter.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import rclpy  # noqa: F401 - the module both nodes run on; tests patch estimator_node.rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from std_msgs.msg import Header

from tyre_wave_interfaces.msg import DisplacementPsd, DisplacementSamples, DisplacementSpectrum

from ..model.parameters import ParameterError
from ..signal.errors import SignalError
from ..signal.spectral import WelchSettings
from ..signal.streaming import ChunkError, Estimate, StreamingEstimator
from .conversions import fill_displacement
from .diagnostics import (
    DIAGNOSTICS_TOPIC,
    WARNING_THROTTLE_S,
    EstimatorCounters,
    build_status,
    create_diagnostics_timer,
    publish_status,
)
from .params_file import CommandLine, check_bare_blocks, check_reaches_node, usage
from .psd_conversions import fill_displacement_psd, samples_from_msg
from .qos import NO_PUBLISHER_EVENTS, estimator_qos, publisher_events, subscription_events
from .runtime import quoted
from .settings import ESTIMATOR_SETTINGS, RCLPY_PARAMETERS, EstimatorSetting, declare_setting
from .startup import CommandLineNode, node_main

__all__ = ['ESTIMATOR_NODE_NAME', 'ESTIMATOR_SETTINGS', 'SpectrumEstimatorNode', 'build_estimator', 'estimator_qos',
           'main']

ESTIMATOR_NODE_NAME = 'spectrum_estimator_node'
SAMPLES_TOPIC = 'contact_patch/displacement_samples'
PSD_TOPIC = 'contact_patch/displacement_psd'
SPECTRUM_TOPIC = 'contact_patch/displacement_spectrum'
#: Streams (frame ids) kept at once; chunks of further frame ids are refused until one has been idle for
#: ``stream_idle_s``.
MAX_STREAMS = 64
#: Chunks taken per wake-up of the executor (one callback): the rest of a burst, without starving the timers and
#: parameter services.
MAX_CHUNKS_PER_WAKE_UP = 64
_WELCH_FIELDS = ('segment_length', 'overlap', 'averages', 'window', 'detrend')
#: What ``spectrum_estimator_node --help`` prints.
USAGE = usage(ESTIMATOR_NODE_NAME,
              'Welch PSD and amplitude spectrum of contact-patch displacement samples as a ROS 2 node: '
              'contact_patch/displacement_samples -> contact_patch/displacement_psd, '
              'contact_patch/displacement_spectrum, /diagnostics.',
              'estimator settings (ROS 2 params YAML, e.g. config/estimator/spectrum_estimator.yaml)',
              'segment_length:=2048', 'Settings and their ranges: docs/signal.md and "ros2 param describe".')


def build_estimator(values: dict[str, Any]) -> StreamingEstimator:
    """Return a new estimator for parameter ``values``; raise SignalError naming a bad one."""
    settings = WelchSettings(**{k: values[k] for k in _WELCH_FIELDS})
    return StreamingEstimator(settings, hop=int(values['hop']),
                              gap_tolerance_samples=float(values['gap_tolerance_samples']),
                              max_chunk_samples=int(values['max_chunk_samples']))


def _to_time(stamp_ns: int) -> Time:
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


class SpectrumEstimatorNode(CommandLineNode):
    """Ring buffer + Welch per stream behind a sample topic, publishing PSDs and amplitude spectra."""

    def __init__(self, command_line: CommandLine | None = None, **kwargs: Any) -> None:
        """Declare and check the parameters; create the topics and diagnostics.

        ``command_line``: the checked command line that ``rclpy.init`` was given
        (:func:`~tyre_wave_ros.ros.params_file.prepare_command_line`); its params
        files must reach this node (:func:`~tyre_wave_ros.ros.params_file.check_bare_blocks`,
        :func:`~tyre_wave_ros.ros.params_file.check_reaches_node`).

        Raises
        ------
        ParameterError
            An unknown parameter, a value out of range or of the wrong type, or
            an inconsistent set (e.g. a buffer above the limit), or a params file
            whose block cannot reach this node; the message names it.
        """
        super().__init__(ESTIMATOR_NODE_NAME, command_line, **kwargs)
        files = command_line.files if command_line is not None else []
        check_bare_blocks(files, ESTIMATOR_NODE_NAME, self.get_namespace(), self.get_fully_qualified_name())
        check_reaches_node(files, self.get_fully_qualified_name(), ESTIMATOR_NODE_NAME, bare_blocks=False)
        self._lock = threading.Lock()
        self._counters = EstimatorCounters()
        unknown = sorted(set(self._parameter_overrides) - set(ESTIMATOR_SETTINGS) - set(RCLPY_PARAMETERS))
        if unknown:
            raise ParameterError(f'unknown parameter(s) {", ".join(map(repr, unknown))} for {ESTIMATOR_NODE_NAME}; '
                                 f'known: {", ".join(ESTIMATOR_SETTINGS)}')
        for name, setting in ESTIMATOR_SETTINGS.items():
            self._declare(name, setting)
        try:
            self._prototype = build_estimator(self._values())
        except SignalError as exc:
            raise ParameterError(f'parameters of {ESTIMATOR_NODE_NAME}: {exc}') from None
        self._estimators: dict[str, StreamingEstimator] = {}
        self._idle_s = float(self.get_parameter('stream_idle_s').value)
        self._last_accepted_s: dict[str, float] = {}     # frame id -> monotonic time of its last accepted chunk
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        depth = int(self.get_parameter('qos_depth').value)
        # rclpy's incompatible-QoS warnings only, none on /diagnostics (as tyre_wave_node): every event handler is
        # a waitable the executor checks on every chunk
        self._psd_pub = self.create_publisher(DisplacementPsd, PSD_TOPIC, estimator_qos(depth),
                                              event_callbacks=publisher_events(self, PSD_TOPIC))
        self._spectrum_pub = self.create_publisher(DisplacementSpectrum, SPECTRUM_TOPIC, estimator_qos(depth),
                                                   event_callbacks=publisher_events(self, SPECTRUM_TOPIC))
        self._sub = self.create_subscription(DisplacementSamples, SAMPLES_TOPIC, self._on_samples_queued,
                                             estimator_qos(depth),
                                             event_callbacks=subscription_events(self, SAMPLES_TOPIC))
        self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10,
                                                  event_callbacks=NO_PUBLISHER_EVENTS)
        period_s = float(self.get_parameter('diagnostics_period_s').value)
        self._timer = create_diagnostics_timer(self, period_s, self._publish_diagnostics)
        self.get_logger().info(f'{self._summary(self._prototype)}; {self._qualified(SAMPLES_TOPIC)} -> '
                               f'{self._qualified(PSD_TOPIC)}, {self._qualified(SPECTRUM_TOPIC)} '
                               f'(reliable, depth {depth}); up to {MAX_STREAMS} frame ids, each forgotten after '
                               f'{self._idle_s:g} s without a chunk; diagnostics on {DIAGNOSTICS_TOPIC} every '
                               f'{period_s:g} s of wall time')

    def _qualified(self, relative: str) -> str:
        return f'{self.get_namespace().rstrip("/")}/{relative}'

    @staticmethod
    def _summary(est: StreamingEstimator) -> str:
        s = est.settings
        return (f'Welch: segment {s.segment_length} samples, overlap {s.overlap:g} (step {s.step}), '
                f'{s.averages} averages, window {s.window}, detrend {s.detrend}; an estimate every {est.hop} '
                f'samples once {s.buffer_length} are buffered')

    # -- parameters --
    def _declare(self, name: str, setting: EstimatorSetting) -> None:
        def refusal(value: Any, reason: str) -> str:
            return f'parameter {name!r}: value {value!r} is not allowed; expected {setting.allowed()} ({reason})'
        declare_setting(self, self._parameter_overrides, name, setting.default, setting.descriptor(name), refusal)
        if setting.choices and self.get_parameter(name).value not in setting.choices:
            raise ParameterError(f'parameter {name!r}: value {self.get_parameter(name).value!r} is not allowed; '
                                 f'expected {setting.allowed()}')

    def _values(self, changes: Sequence[Parameter] = ()) -> dict[str, Any]:
        values = {name: self.get_parameter(name).value for name in ESTIMATOR_SETTINGS}
        for p in changes:
            if p.name in values:
                values[p.name] = p.value
        return values

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Accept a set of changes only if the resulting estimator is valid (nothing half-applied)."""
        reason = ''
        for p in params:
            setting = ESTIMATOR_SETTINGS.get(p.name)
            if setting is None:
                continue
            if p.type_ == Parameter.Type.NOT_SET:
                reason = f'parameter {p.name!r} cannot be deleted; set a new value instead'
            elif setting.choices and p.value not in setting.choices:
                reason = f'parameter {p.name!r}: value {p.value!r} is not allowed; expected {setting.allowed()}'
            if reason:
                break
        if not reason:
            try:
                build_estimator(self._values(params))
            except (SignalError, TypeError, ValueError) as exc:
                reason = str(exc)
        if reason:
            with self._lock:
                self._counters.reject_update(reason)
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        """Swap in the new settings; every stream restarts (its samples were buffered for the old ones)."""
        try:
            prototype = build_estimator(self._values())
        except SignalError as exc:  # cannot happen after _validate_parameters; never raise into the executor
            self.get_logger().error(f'parameters {", ".join(p.name for p in params)}: {exc}; settings unchanged')
            return
        with self._lock:
            self._prototype = prototype
            if self._estimators:
                self._counters.restarts_parameters += len(self._estimators)
            self._estimators = {}
            self._last_accepted_s = {}
            self._counters.parameter_updates += 1
        self.get_logger().info(f'parameters {", ".join(p.name for p in params)} changed; buffers restarted; '
                               f'{self._summary(prototype)}')

    # -- samples --
    def _estimator(self, frame_id: str, rate_hz: float, samples_m: np.ndarray, now_s: float) -> StreamingEstimator:
        """Return the stream of ``frame_id``, opening one for a chunk that would be accepted (caller holds the lock).

        A refused chunk opens no stream, so bad chunks of ever new frame ids take no place among the
        :data:`MAX_STREAMS`; when they are all taken, the streams idle for ``stream_idle_s`` make room.

        Raises
        ------
        ChunkError
            The chunk is refused, or :data:`MAX_STREAMS` streams are active.
        """
        est = self._estimators.get(frame_id)
        if est is None:
            p = self._prototype
            p.check_chunk(rate_hz, samples_m)
            if len(self._estimators) >= MAX_STREAMS:
                self._expire_streams(now_s)
            if len(self._estimators) >= MAX_STREAMS:
                raise ChunkError(f'header.frame_id {quoted(frame_id)} would be stream {MAX_STREAMS + 1}; at most '
                                 f'{MAX_STREAMS} frame ids are estimated at once, and none has been idle for '
                                 f'stream_idle_s = {self._idle_s:g} s yet')
            est = self._estimators[frame_id] = StreamingEstimator(p.settings, p.hop, p.gap_tolerance_samples,
                                                                  p.max_chunk_samples)
        return est

    def _expire_streams(self, now_s: float) -> list[str]:
        """Forget the streams without an accepted chunk for ``stream_idle_s``; return their frame ids (lock held)."""
        expired = [frame for frame, last in self._last_accepted_s.items() if now_s - last > self._idle_s]
        for frame in expired:
            self._estimators.pop(frame, None)
            del self._last_accepted_s[frame]
            self._counters.streams.pop(frame, None)
        self._counters.streams_expired += len(expired)
        return expired

    def _on_samples_queued(self, msg: DisplacementSamples) -> None:
        """Take ``msg`` and then the chunks already queued behind it (at most :data:`MAX_CHUNKS_PER_WAKE_UP`).

        The wheels' chunks arrive in bursts; each wake-up of the executor rebuilds its wait set over every entity
        of the node, so one wake-up per burst rather than per chunk.  Same order, same checks, same outputs.
        """
        self._on_samples(msg)
        sub = self._sub
        for _ in range(MAX_CHUNKS_PER_WAKE_UP - 1):
            try:
                with sub.handle:
                    taken = sub.handle.take_message(DisplacementSamples, False)
            except Exception:  # noqa: BLE001 - destroyed or shut down: the executor sees it on its next wake-up
                return
            if taken is None:
                return
            self._on_samples(taken[0])

    def _on_samples(self, msg: DisplacementSamples) -> None:
        """Feed one chunk to its stream's estimator and publish what it completes; never raises."""
        try:
            frame = str(msg.header.frame_id)
            stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
            with self._lock:
                self._counters.chunks_received += 1
                rate, samples = samples_from_msg(msg)
                now_s = time.monotonic()
                result = self._estimator(frame, rate, samples, now_s).push(stamp, rate, samples)
                self._last_accepted_s[frame] = now_s
                self._counters.samples_accepted += samples.size
                if result.restart_kind == 'gap':
                    self._counters.restarts_gap += 1
                elif result.restart_kind == 'rate':
                    self._counters.restarts_rate_change += 1
                self._counters.streams[frame] = f'{rate:g} Hz'
        except ChunkError as exc:
            self._warn(msg, f'chunk refused: {exc}', rejected=True)
            return
        except Exception as exc:  # noqa: BLE001 - the executor must never see an exception
            self.get_logger().error(f'{SAMPLES_TOPIC}: internal error: {exc!r}')
            self._warn(msg, f'chunk refused (internal error): {exc}', rejected=True)
            return
        if result.restart:
            self._warn(msg, result.restart, rejected=False)
        for estimate in result.estimates:
            self._publish(frame, estimate)

    def _publish(self, frame: str, e: Estimate) -> None:
        if not (np.isfinite(e.psd_m2_per_hz).all() and np.isfinite(e.amplitude_m.view(float)).all()):
            with self._lock:
                self._counters.estimates_suppressed += 1
                self._counters.last_problem = f'frame {frame!r}: estimate not finite; not published'
            return
        header = Header(stamp=_to_time(e.stamp_ns), frame_id=frame)
        s = self._prototype.settings
        self._psd_pub.publish(fill_displacement_psd(DisplacementPsd(), header, e.frequency_hz, e.psd_m2_per_hz,
                                                    e.averages, s.window))
        self._spectrum_pub.publish(fill_displacement(DisplacementSpectrum(), e.frequency_hz, e.amplitude_m, header))
        with self._lock:
            self._counters.estimates_published += 1

    def _warn(self, msg: Any, text: str, rejected: bool) -> None:
        try:
            where = f'stamp {msg.header.stamp.sec}.{msg.header.stamp.nanosec:09d} frame {msg.header.frame_id!r}'
        except AttributeError:  # pragma: no cover
            where = 'stamp ? frame ?'
        with self._lock:
            if rejected:
                self._counters.chunks_rejected += 1
            self._counters.last_problem = f'{where}: {text}'
        line = f'{self._qualified(SAMPLES_TOPIC)}: {where}: {text} (further warnings throttled; counts on /diagnostics)'
        # two call sites, so that refused chunks and restarts are throttled separately
        if rejected:
            self.get_logger().warning(line, throttle_duration_sec=WARNING_THROTTLE_S)
        else:
            self.get_logger().warning(line, throttle_duration_sec=WARNING_THROTTLE_S)

    # -- diagnostics --
    def diagnostic_status(self) -> DiagnosticStatus:
        """Return the estimator's current DiagnosticStatus (counts, settings, last warning)."""
        with self._lock:
            c = self._counters
            new = c.new_problems()
            values = {'namespace': self.get_namespace(), 'settings': self._summary(self._prototype), **c.values()}
            last = c.last_problem
        warning = (f'{new} refused chunk(s), restart(s) or suppressed estimate(s) since the last report; last: {last}'
                   if new else '')
        return build_status(f'{self.get_fully_qualified_name()}: spectrum estimator', '', values, warning,
                            'estimating')

    def _publish_diagnostics(self) -> None:
        with self._lock:
            expired = self._expire_streams(time.monotonic())
        if expired:
            self.get_logger().info(f'{len(expired)} stream(s) forgotten after {self._idle_s:g} s without a chunk: '
                                   f'{", ".join(quoted(f) for f in expired[:5])}{", ..." if len(expired) > 5 else ""}',
                                   throttle_duration_sec=WARNING_THROTTLE_S)
        publish_status(self, self._diagnostics, self.diagnostic_status)


def main(args: Sequence[str] | None = None) -> int:
    """Run the estimator until SIGINT or SIGTERM; exit 0 on a clean shutdown, 2 on a bad start (one line on stderr).

    It starts and fails as ``tyre_wave_node`` does (:func:`~tyre_wave_ros.ros.startup.node_main`).
    """
    return node_main(ESTIMATOR_NODE_NAME, sys.argv if args is None else args, USAGE, SpectrumEstimatorNode)


if __name__ == '__main__':
    sys.exit(main())
