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
* ``/diagnostics`` (absolute): counts of chunks, samples, refusals,
  restarts and estimates, every ``diagnostics_period_s``.

Parameters have descriptors with ranges; a change is validated as a whole
(``WelchSettings``) and applied atomically, restarting every buffer, or
rejected with a reason and nothing changed.  The signal processing is
:mod:`tyre_wave_ros.signal` (no ROS there); this module is the adapter.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import rclpy
import scipy.signal  # noqa: F401 - at start-up, not at the first estimate (it takes a second or two)
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header

from tyre_wave_interfaces.msg import DisplacementPsd, DisplacementSamples, DisplacementSpectrum

from ..model.parameters import ParameterError
from ..process.allocator import keep_freed_memory
from ..process.shutdown_signals import ShutdownSignals
from ..signal.errors import SignalError
from ..signal.spectral import DETRENDS, MAX_BUFFER_SAMPLES, WINDOWS, WelchSettings
from ..signal.streaming import ChunkError, Estimate, StreamingEstimator
from .conversions import fill_displacement
from .params_file import params_files, read_params_file
from .psd_conversions import fill_displacement_psd, samples_from_msg

__all__ = ['ESTIMATOR_NODE_NAME', 'ESTIMATOR_SETTINGS', 'SpectrumEstimatorNode', 'main']

ESTIMATOR_NODE_NAME = 'spectrum_estimator_node'
SAMPLES_TOPIC = 'contact_patch/displacement_samples'
PSD_TOPIC = 'contact_patch/displacement_psd'
SPECTRUM_TOPIC = 'contact_patch/displacement_spectrum'
DIAGNOSTICS_TOPIC = '/diagnostics'
WARNING_THROTTLE_S = 5.0
#: Streams (frame ids) kept at once; chunks of further frame ids are refused.
MAX_STREAMS = 64


@dataclass(frozen=True)
class EstimatorSetting:
    """One parameter of the estimator: default, description, inclusive range or choices, read-only flag."""

    default: int | float | str
    description: str
    minimum: int | float | None = None
    maximum: int | float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = False

    def descriptor(self, name: str) -> ParameterDescriptor:
        """Return the ROS descriptor of this setting (range or choices, read-only flag)."""
        d = ParameterDescriptor(name=name, description=self.description, read_only=self.read_only)
        if isinstance(self.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(self.minimum),
                                                         to_value=float(self.maximum), step=0.0)]
        elif isinstance(self.default, int):
            d.integer_range = [IntegerRange(from_value=int(self.minimum), to_value=int(self.maximum), step=1)]
        if self.choices:
            d.additional_constraints = 'one of: ' + ', '.join(self.choices)
        return d

    def allowed(self) -> str:
        """Return the allowed values as text."""
        if self.choices:
            return 'one of ' + ', '.join(self.choices)
        kind = 'a number' if isinstance(self.default, float) else 'a whole number'
        return f'{kind} in [{self.minimum}, {self.maximum}]'


#: The estimator's parameters.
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
    'qos_depth': EstimatorSetting(
        1000, 'History depth (KEEP_LAST, RELIABLE, VOLATILE) of the sample, PSD and spectrum topics. Read-only.',
        1, 100_000, read_only=True),
    'diagnostics_period_s': EstimatorSetting(
        1.0, 'Seconds between two DiagnosticArray messages on /diagnostics [s]. Read-only.', 0.05, 3600.0,
        read_only=True),
}

_WELCH_FIELDS = ('segment_length', 'overlap', 'averages', 'window', 'detrend')


def estimator_qos(depth: int) -> QoSProfile:
    """Return the QoS of the estimator's topics: reliable, volatile, keep the last ``depth`` messages."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def build_estimator(values: dict[str, Any]) -> StreamingEstimator:
    """Return a new estimator for parameter ``values``; raise SignalError naming a bad one."""
    settings = WelchSettings(**{k: values[k] for k in _WELCH_FIELDS})
    return StreamingEstimator(settings, hop=int(values['hop']),
                              gap_tolerance_samples=float(values['gap_tolerance_samples']),
                              max_chunk_samples=int(values['max_chunk_samples']))


@dataclass
class _Counters:
    chunks_received: int = 0
    chunks_rejected: int = 0
    samples_accepted: int = 0
    restarts_gap: int = 0
    restarts_rate_change: int = 0
    restarts_parameters: int = 0
    estimates_published: int = 0
    estimates_suppressed: int = 0
    parameter_updates: int = 0
    parameter_updates_rejected: int = 0
    last_warning: str = ''
    reported: int = 0
    streams: dict[str, str] = field(default_factory=dict)

    @property
    def troubles(self) -> int:
        return self.chunks_rejected + self.restarts_gap + self.restarts_rate_change + self.estimates_suppressed


def _to_time(stamp_ns: int) -> Time:
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


class SpectrumEstimatorNode(Node):
    """Ring buffer + Welch per stream behind a sample topic, publishing PSDs and amplitude spectra."""

    def __init__(self, params_paths: Sequence[str] = (), **kwargs: Any) -> None:
        """Declare and check the parameters; create the topics and diagnostics.

        ``params_paths``: the ``--params-file`` paths of the command line, checked by :func:`check_bare_blocks`.

        Raises
        ------
        ParameterError
            An unknown parameter, a value out of range or of the wrong type, or
            an inconsistent set (e.g. a buffer above the limit), or a params file
            whose block cannot reach this node; the message names it.
        """
        super().__init__(ESTIMATOR_NODE_NAME, **kwargs)
        check_bare_blocks(params_paths, self.get_namespace(), self.get_fully_qualified_name())
        self._lock = threading.Lock()
        self._counters = _Counters()
        unknown = sorted(set(self._parameter_overrides) - set(ESTIMATOR_SETTINGS) - {'use_sim_time'})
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
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        depth = int(self.get_parameter('qos_depth').value)
        self._psd_pub = self.create_publisher(DisplacementPsd, PSD_TOPIC, estimator_qos(depth))
        self._spectrum_pub = self.create_publisher(DisplacementSpectrum, SPECTRUM_TOPIC, estimator_qos(depth))
        self._sub = self.create_subscription(DisplacementSamples, SAMPLES_TOPIC, self._on_samples,
                                             estimator_qos(depth))
        self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._timer = self.create_timer(float(self.get_parameter('diagnostics_period_s').value),
                                        self._publish_diagnostics)
        self.get_logger().info(f'{self._summary(self._prototype)}; {self._qualified(SAMPLES_TOPIC)} -> '
                               f'{self._qualified(PSD_TOPIC)}, {self._qualified(SPECTRUM_TOPIC)} '
                               f'(reliable, depth {depth}); diagnostics on {DIAGNOSTICS_TOPIC}')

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
        override = self._parameter_overrides.get(name)
        if override is not None and isinstance(setting.default, float) and override.type_ == Parameter.Type.INTEGER:
            self._parameter_overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(override.value))
        try:
            self.declare_parameter(name, setting.default, setting.descriptor(name))
        except (rclpy.exceptions.InvalidParameterTypeException,
                rclpy.exceptions.InvalidParameterValueException) as exc:
            value = override.value if override is not None else setting.default
            raise ParameterError(f'parameter {name!r}: value {value!r} is not allowed; expected {setting.allowed()} '
                                 f'({type(exc).__name__})') from None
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
                self._counters.parameter_updates_rejected += 1
                self._counters.last_warning = f'parameter update rejected: {reason}'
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
            self._counters.parameter_updates += 1
        self.get_logger().info(f'parameters {", ".join(p.name for p in params)} changed; buffers restarted; '
                               f'{self._summary(prototype)}')

    # -- samples --
    def _estimator(self, frame_id: str) -> StreamingEstimator:
        est = self._estimators.get(frame_id)
        if est is None:
            if len(self._estimators) >= MAX_STREAMS:
                raise ChunkError(f'header.frame_id {frame_id!r} would be stream {MAX_STREAMS + 1}; at most '
                                 f'{MAX_STREAMS} frame ids are estimated at once')
            p = self._prototype
            est = self._estimators[frame_id] = StreamingEstimator(p.settings, p.hop, p.gap_tolerance_samples,
                                                                  p.max_chunk_samples)
        return est

    def _on_samples(self, msg: DisplacementSamples) -> None:
        """Feed one chunk to its stream's estimator and publish what it completes; never raises."""
        try:
            frame = str(msg.header.frame_id)
            stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
            with self._lock:
                self._counters.chunks_received += 1
                rate, samples = samples_from_msg(msg)
                result = self._estimator(frame).push(stamp, rate, samples)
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
                self._counters.last_warning = f'frame {frame!r}: estimate not finite; not published'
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
            self._counters.last_warning = f'{where}: {text}'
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
            new = c.troubles - c.reported
            c.reported = c.troubles
            values = {
                'namespace': self.get_namespace(),
                'settings': self._summary(self._prototype),
                'chunks_received': c.chunks_received,
                'chunks_rejected': c.chunks_rejected,
                'samples_accepted': c.samples_accepted,
                'restarts_gap': c.restarts_gap,
                'restarts_rate_change': c.restarts_rate_change,
                'restarts_parameters': c.restarts_parameters,
                'estimates_published': c.estimates_published,
                'estimates_suppressed': c.estimates_suppressed,
                'parameter_updates': c.parameter_updates,
                'parameter_updates_rejected': c.parameter_updates_rejected,
                'streams': ', '.join(f'{k or "(no frame id)"}: {v}' for k, v in sorted(c.streams.items())),
                'last_warning': c.last_warning,
            }
            last = c.last_warning
        status = DiagnosticStatus(name=f'{self.get_fully_qualified_name()}: spectrum estimator', hardware_id='')
        if new:
            status.level = DiagnosticStatus.WARN
            status.message = f'{new} refused chunk(s), restart(s) or suppressed estimate(s) since the last report; ' \
                             f'last: {last}'
        else:
            status.level = DiagnosticStatus.OK
            status.message = 'estimating'
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        return status

    def _publish_diagnostics(self) -> None:
        try:
            array = DiagnosticArray(status=[self.diagnostic_status()])
            array.header.stamp = self.get_clock().now().to_msg()
            self._diagnostics.publish(array)
        except Exception as exc:  # noqa: BLE001 - the executor must never see an exception
            self.get_logger().error(f'diagnostics failed: {exc!r}', throttle_duration_sec=WARNING_THROTTLE_S)


def check_bare_blocks(paths: Sequence[str], namespace: str, fully_qualified_name: str) -> None:
    """Refuse a params file whose block is keyed with the bare node name while the node runs in a namespace.

    rcl applies ``spectrum_estimator_node:`` only to ``/spectrum_estimator_node``: in a wheel's namespace the
    file was silently ignored and the estimator ran on its defaults.

    Raises
    ------
    ParameterError
        Naming the file, the key and the keys that would reach this node.
    """
    if namespace in ('', '/'):
        return
    for path in paths:
        for key in read_params_file(path).blocks:
            if key in (ESTIMATOR_NODE_NAME, f'/{ESTIMATOR_NODE_NAME}'):
                raise ParameterError(
                    f'{path}: the block {key!r} applies only to /{ESTIMATOR_NODE_NAME}, not to this node '
                    f'{fully_qualified_name}, so none of its parameters would be used; key it '
                    f'"/**/{ESTIMATOR_NODE_NAME}:" (any namespace) or "{fully_qualified_name}:"')


def main(args: Sequence[str] | None = None) -> int:
    """Run the estimator until SIGINT or SIGTERM; exit 0 on a clean shutdown, 2 on a bad parameter."""
    signals = ShutdownSignals().install()      # as tyre_wave_node's (see shutdown_signals)
    keep_freed_memory()                        # as tyre_wave_node (allocator.py)
    node = None
    try:
        argv = list(sys.argv if args is None else args)
        rclpy.init(args=argv)
        signals.initialised()
        node = SpectrumEstimatorNode(params_paths=params_files(argv))
        rclpy.spin(node)
    except ParameterError as exc:
        print(f'{ESTIMATOR_NODE_NAME}: error: {exc}', file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if not signals.signalled.is_set():
            raise
        # Cut short by the signal (the node created on a context the signal has shut down): a shutdown.
    finally:
        signals.ignore()        # a second Ctrl-C must interrupt neither the clean-up nor the interpreter's exit
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
