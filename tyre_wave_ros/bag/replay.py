"""``tyre-wave replay``: publish a bag's displacement spectra to the running node and check its answers.

The messages of the chosen topic (and time window) are read and checked
first; a malformed one is skipped and counted (``strict``: an error).  Then a
node ``tyre_wave_replay`` in the given namespace

* waits until the node's subscription to ``contact_patch/displacement_spectrum``
  and its publication ``hub/force_spectrum`` are matched (both relative to the
  namespace), then :data:`SETTLE_S` longer, since the node matches our ends
  on its own, a moment later;
* publishes the serialized messages (rosbags CDR is rclpy's wire format)
  at their recorded times divided by ``rate``, or, with ``rate=0``, as fast as
  the node answers, with at most ``window`` messages awaiting an answer;
* takes every ``HubForceSpectrum`` answer, pairs it with its input by header
  stamp and frame id, optionally records inputs and answers into a new bag,
  and finally checks that each message sent got exactly one answer (after the
  last answer it listens :data:`DUPLICATE_GRACE_S` longer for duplicates);
* with ``clock_hz``, publishes the bag's time on ``/clock``
  (``rosgraph_msgs/Clock``, as ``ros2 bag play --clock`` does) for nodes
  under ``use_sim_time``: the record time of each message just before it, and
  ``clock_hz`` times a second between messages the record time that the
  replay has reached (the recorded timing divided by ``rate``; with ``rate=0``
  the last message's).  Each pass of ``loop`` starts the clock again at the
  bag's first message.

Topic QoS equals the node's (reliable, volatile, keep last 1000).  This is the
only module of the bag tools that imports rclpy.
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..core.errors import TyreWaveError
from ..core.outputs import check_outputs
from ..ros.conversions import SpectrumError
from .errors import BagError
from .messages import DISPLACEMENT_TYPES, decode_displacement, displacement_message, stamp_ns
from .outputs import INPUT_BAG, recording
from .progress import Progress
from .reader import Bag
from .typestore import DISPLACEMENT_SPECTRUM, FLOAT64_MULTI_ARRAY, HUB_FORCE_SPECTRUM, typestore
from .writer import atomic_bag_writer

__all__ = ['INPUT_TOPIC', 'OUTPUT_TOPIC', 'ReplayFailed', 'load_replay_messages', 'replay_bag']

INPUT_TOPIC = 'contact_patch/displacement_spectrum'
OUTPUT_TOPIC = 'hub/force_spectrum'
QOS_DEPTH = 1000
DUPLICATE_GRACE_S = 0.5
#: Seconds to wait after our endpoints matched the node's, for the node's to match ours.
SETTLE_S = 1.0
MAX_WARNINGS = 10
#: ``--rate`` bounds besides 0: 1000 times slower (a 30 s bag takes 8 h) to 1000 times faster than recorded.
RATE_MIN = 1e-3
RATE_MAX = 1e3
#: ``--clock`` rates, Hz: the default of ``ros2 bag play --clock``, and the bounds.
CLOCK_HZ = 40.0
CLOCK_HZ_MIN = 0.1
CLOCK_HZ_MAX = 1000.0
CLOCK_TOPIC = '/clock'


class ReplayFailed(TyreWaveError):
    """The node did not answer every message sent exactly once (``tyre-wave replay`` exits with 1)."""


@dataclass(frozen=True)
class _Item:
    index: int
    timestamp_ns: int
    key: tuple[int, str]
    data: bytes


def _resolve(namespace: str, relative: str) -> str:
    ns = namespace.strip('/')
    return f'/{ns}/{relative}' if ns else f'/{relative}'


def load_replay_messages(bag_path: str | Path, topic: str, start_s: float = 0.0, duration_s: float | None = None,
                         strict: bool = False, warn: Any = None) -> tuple[list[_Item], int, str]:
    """Read and check the messages to replay; return ``(items, skipped, topic name)``.

    Float64MultiArray spectra are converted to DisplacementSpectrum (stamp =
    record time).  DisplacementSpectrum messages are sent as recorded, so
    their type hash must match this project's definition.

    Raises
    ------
    BagError
        Bag unreadable, topic absent or mistyped, no message in the window,
        or (``strict``) a malformed message.
    """
    store = typestore()
    items: list[_Item] = []
    skipped = 0
    with Bag(bag_path) as bag:
        t = bag.topic(topic, DISPLACEMENT_TYPES)
        if t.msgtype == DISPLACEMENT_SPECTRUM:
            ours = store.hash_rihs01(DISPLACEMENT_SPECTRUM)
            for c in t.connections:
                if c.digest and c.digest.startswith('RIHS01_') and c.digest != ours:
                    raise BagError(f'bag {bag_path}: topic {t.name}: its DisplacementSpectrum definition differs '
                                   f'from the installed one ({c.digest} != {ours}); cannot replay it to the node')
        first = bag.start_ns + int(round(start_s * 1e9))
        # The whole bag unless a window is asked for: then the messages read are checked against the bag's count.
        start = None if start_s == 0 else first
        stop = None if duration_s is None else first + int(round(duration_s * 1e9))
        for _, index, timestamp, raw in bag.messages([t], start_ns=start, stop_ns=stop):
            try:
                s = decode_displacement(bag, t.msgtype, raw, timestamp, index)
            except SpectrumError as exc:
                text = f'bag {bag_path}: topic {t.name} message {index}: {exc}'
                if strict:
                    raise BagError(text) from None
                skipped += 1
                if warn and skipped <= MAX_WARNINGS:
                    warn(f'warning: {text}; not sent')
                continue
            if t.msgtype == FLOAT64_MULTI_ARRAY:
                raw = store.serialize_cdr(displacement_message(s.stamp_ns, s.frame_id, s.frequency_hz, s.values,
                                                               store), DISPLACEMENT_SPECTRUM)
            items.append(_Item(index, timestamp, s.key, bytes(raw)))
        if not items:
            window = '' if (start_s == 0 and duration_s is None) else f' from {start_s:g} s for {duration_s} s'
            raise BagError(f'bag {bag_path}: topic {t.name}: no valid message to replay{window} '
                           f'({skipped} skipped)')
        return items, skipped, t.name


class _BagClock:
    """The bag's time on ``/clock`` during a replay (reliable, volatile, keep last 10: every subscriber matches)."""

    def __init__(self, node: Any, clock_hz: float, rate: float) -> None:
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        self._message = Clock
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        self._publisher = node.create_publisher(Clock, CLOCK_TOPIC, qos)
        self.period_s = 1.0 / clock_hz
        self._rate = rate
        self._t0 = self._first_ns = self._next_ns = self._now_ns = 0
        self._published_at = -float('inf')
        self._started = False

    def start_pass(self, t0_s: float, first_ns: int) -> None:
        """Start a pass: ``first_ns`` (the first message's record time) is replayed at monotonic ``t0_s``."""
        self._t0, self._first_ns = t0_s, first_ns
        self._next_ns = self._now_ns = first_ns
        self._started = True

    def next_message(self, timestamp_ns: int) -> None:
        """Say which message is due next: the clock does not run past its record time before it is sent."""
        self._next_ns = timestamp_ns

    def publish(self, timestamp_ns: int) -> None:
        """Publish ``timestamp_ns`` (a message's record time) now."""
        self._now_ns = max(self._now_ns, timestamp_ns)
        sec, nanosec = divmod(self._now_ns, 1_000_000_000)
        msg = self._message()
        msg.clock.sec, msg.clock.nanosec = sec, nanosec
        self._publisher.publish(msg)
        self._published_at = time.monotonic()

    def tick(self) -> None:
        """Publish the bag time reached, if a period has passed since the last publication."""
        now = time.monotonic()
        if not self._started or now - self._published_at < self.period_s:
            return
        if self._rate > 0:
            reached = self._first_ns + int((now - self._t0) * self._rate * 1e9)
            self._now_ns = max(self._now_ns, min(reached, self._next_ns))
        self.publish(self._now_ns)


def replay_bag(bag_path: str | Path, *, topic: str = '/' + INPUT_TOPIC, rate: float = 1.0, loop: bool = False,
               start_s: float = 0.0, duration_s: float | None = None, namespace: str = '',
               record_out: str | Path | None = None, storage: str = 'sqlite3', wait_s: float = 30.0,
               answer_timeout_s: float = 10.0, window: int = 8, strict: bool = False, progress: bool = False,
               warn: Any = None, context: Any = None, clock_hz: float | None = None) -> str:
    """Replay a bag to the node; return a one-line summary.

    ``clock_hz``: publish the bag's time on ``/clock`` at this rate and before each message (None: no clock).

    Raises
    ------
    BagError
        Bad bag or options, or the node does not appear within ``wait_s``.
    tyre_wave_ros.core.outputs.OutputError
        ``record_out`` is, contains or lies inside the input bag.
    tyre_wave_ros.core.outputs.OutputWriteError
        The recording cannot be written (full disk, file-size limit ...); nothing is left at ``record_out``.
    ReplayFailed
        Some message got no answer or more than one (the recording, if any,
        is still written).
    """
    warn = warn or (lambda text: print(text, file=sys.stderr))
    if loop and record_out is not None:
        raise BagError('--loop cannot be combined with --record-out (a loop repeats the same stamps)')
    if not (rate == 0 or RATE_MIN <= rate <= RATE_MAX):
        raise BagError(f'--rate {rate:g} is out of range; expected 0 (as fast as the node answers) or '
                       f'{RATE_MIN:g} .. {RATE_MAX:g} (times the recorded speed)')
    if clock_hz is not None and not CLOCK_HZ_MIN <= clock_hz <= CLOCK_HZ_MAX:
        raise BagError(f'--clock {clock_hz:g} is out of range; expected {CLOCK_HZ_MIN:g} .. {CLOCK_HZ_MAX:g} Hz')
    if not 1 <= window <= QOS_DEPTH:
        raise BagError(f'--window {window} is out of range; expected 1 .. {QOS_DEPTH} (the depth of the topics\' '
                       'history: more answers outstanding would be lost)')
    if record_out is not None:
        check_outputs(record_out, [(INPUT_BAG, recording(bag_path))], option='--record-out')
    if record_out is not None and Path(record_out).exists():
        raise BagError(f'bag {record_out}: exists already; choose another --record-out')
    items, skipped, bag_topic = load_replay_messages(bag_path, topic, start_s, duration_s, strict, warn)

    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    from tyre_wave_interfaces.msg import DisplacementSpectrum, HubForceSpectrum

    store = typestore()
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QOS_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    in_name, out_name = _resolve(namespace, INPUT_TOPIC), _resolve(namespace, OUTPUT_TOPIC)
    own_context = context is None
    if own_context:
        context = rclpy.Context()
        rclpy.init(args=[], context=context)
    try:
        node = Node('tyre_wave_replay', context=context, start_parameter_services=False)
    except BaseException:
        if own_context:
            rclpy.try_shutdown(context=context)
        raise
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    pending: Counter = Counter()       # key -> answers still expected
    st = {'outstanding': 0, 'answers': 0, 'unexpected': 0, 'sent': 0, 'passes': 0, 'in_pass': 0,
          'last_event': time.monotonic(), 'writer': None, 'in_conn': None, 'out_conn': None}

    def on_answer(raw: bytes) -> None:
        now = time.time_ns()
        st['last_event'] = time.monotonic()
        try:
            header = store.deserialize_cdr(raw, HUB_FORCE_SPECTRUM).header
            key = (stamp_ns(header.stamp), header.frame_id)
        except Exception:  # noqa: BLE001 - a garbled answer is counted, never raised into the executor
            key = None
        if key is not None and pending[key] > 0:
            pending[key] -= 1
            st['outstanding'] -= 1
            st['answers'] += 1
        else:
            st['unexpected'] += 1
        if st['writer'] is not None:
            st['writer'].write(st['out_conn'], now, bytes(raw))

    publisher = node.create_publisher(DisplacementSpectrum, in_name, qos)
    subscription = node.create_subscription(HubForceSpectrum, out_name, on_answer, qos, raw=True)
    bar = Progress('replay', len(items), progress)
    clock = None if clock_hz is None else _BagClock(node, clock_hz, rate)
    if clock is not None:                       # the bag's first time from the start, while waiting for the node
        clock.start_pass(time.monotonic(), items[0].timestamp_ns)

    def spin_once(timeout_s: float) -> None:
        # rclpy's SIGINT handler shuts the context down; spin_once then just returns.
        if not context.ok():
            raise KeyboardInterrupt
        if clock is not None:
            clock.tick()
            timeout_s = min(timeout_s, clock.period_s)
        executor.spin_once(timeout_sec=timeout_s)

    def spin_until(deadline: float) -> None:
        while (remaining := deadline - time.monotonic()) > 0:
            spin_once(min(remaining, 0.05))

    def wait_for_node() -> None:
        deadline = time.monotonic() + wait_s
        # Matched endpoints (not just graph entries), or the first messages or answers are lost.
        while publisher.get_subscription_count() < 1 or subscription.get_publisher_count() < 1:
            if time.monotonic() > deadline:
                raise BagError(f'no node subscribed to {in_name} and publishing {out_name} after {wait_s:g} s; '
                               'is tyre_wave_node running, in that namespace and ROS_DOMAIN_ID?')
            spin_once(0.1)
        # Our ends match first; the node's ends match ours a moment later (each side discovers the other on
        # its own), and an answer published before the node's publisher knows us would be lost.
        spin_until(time.monotonic() + SETTLE_S)

    def send_pass() -> None:
        t_first = items[0].timestamp_ns
        t0 = time.monotonic()
        st['in_pass'] = 0
        if clock is not None:
            clock.start_pass(t0, t_first)
        for item in items:
            if clock is not None:
                clock.next_message(item.timestamp_ns)
            if rate > 0:
                spin_until(t0 + (item.timestamp_ns - t_first) * 1e-9 / rate)
            else:
                while st['outstanding'] >= window:
                    if time.monotonic() - st['last_event'] > answer_timeout_s:
                        hint = (f'{st["unexpected"]} answer(s) arrived whose header (stamp, frame id) matches no '
                                'message sent' if st['unexpected'] else f'is the node processing {in_name}?')
                        raise ReplayFailed(f'no answer for {answer_timeout_s:g} s with {window} messages '
                                           f'outstanding after {st["sent"]} sent; {hint}')
                    spin_once(0.05)
            if not context.ok():
                raise KeyboardInterrupt
            if st['outstanding'] == 0:
                st['last_event'] = time.monotonic()
            pending[item.key] += 1
            st['outstanding'] += 1
            if clock is not None:
                clock.publish(item.timestamp_ns)
            publisher.publish(item.data)
            st['sent'] += 1
            st['in_pass'] += 1
            if st['writer'] is not None:
                st['writer'].write(st['in_conn'], time.time_ns(), item.data)
            bar.update(st['in_pass'], f'answers {st["answers"]}')
        st['passes'] += 1

    def collect() -> None:
        st['last_event'] = time.monotonic()
        while st['outstanding'] > 0 and time.monotonic() - st['last_event'] < answer_timeout_s:
            spin_once(0.05)
        spin_until(time.monotonic() + DUPLICATE_GRACE_S)

    start_time = time.monotonic()
    try:
        wait_for_node()
        if record_out is not None:
            with atomic_bag_writer(record_out, storage) as writer:
                writer.set_custom_data('tyre_wave_ros.source_bag', str(bag_path))
                writer.set_custom_data('tyre_wave_ros.description',
                                       f'tyre-wave replay: inputs sent on {in_name}, answers on {out_name}')
                st['in_conn'] = writer.add_connection(in_name, DISPLACEMENT_SPECTRUM, typestore=store)
                st['out_conn'] = writer.add_connection(out_name, HUB_FORCE_SPECTRUM, typestore=store)
                st['writer'] = writer
                try:
                    send_pass()
                    collect()
                finally:
                    st['writer'] = None
        elif loop:
            try:
                while True:
                    send_pass()
            except (KeyboardInterrupt, ExternalShutdownException):
                pass
        else:
            send_pass()
            collect()
    except ExternalShutdownException:
        raise KeyboardInterrupt from None
    finally:
        bar.close(st['in_pass'], f'answers {st["answers"]}')
        executor.shutdown()
        node.destroy_node()
        if own_context:
            rclpy.try_shutdown(context=context)
    elapsed = time.monotonic() - start_time
    text = (f'sent {st["sent"]} messages of {bag_path} {bag_topic} ({skipped} skipped) to {in_name} in '
            f'{elapsed:.1f} s; {st["answers"]} answers on {out_name}')
    if loop:
        return text + f' ({st["passes"]} full passes; no answer check with --loop)'
    if st['outstanding'] or st['unexpected']:
        raise ReplayFailed(f'{text}: {st["outstanding"]} message(s) got no answer, {st["unexpected"]} answer(s) '
                           'were duplicates or matched no message sent'
                           + (f'; recording in {record_out}' if record_out else ''))
    text += ', exactly one per message'
    if record_out is not None:
        text += f'; recorded in {record_out}'
    return text
