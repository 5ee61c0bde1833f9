"""Benchmark of the time domain (not a test): 8 wheels x 10 kHz through tyre_wave_node, and the filter's cost.

Two parts, with the default tyre (its causal twin) at ``--rate-hz`` (10 kHz):

* **node**: the real ``tyre_wave_node`` executable fed 8 streams (frame ids
  ``wheel0..7``) of ``--chunk`` (500) samples per message over DDS, paced in
  real time for ``--seconds``, after one warm-up chunk per wheel has been
  answered (the filter is built on the node's worker when the first chunk
  arrives).  Counts the chunks sent against the HubForceSamples received per
  wheel (lossless: every chunk answered once), reads the node's /diagnostics
  (no refusal, drop or restart), and prints the node's CPU time per recorded
  second (from /proc; < 1 per core keeps up) and how long after the last chunk
  the last answer came;
* **ratio**: one stream of ``--ratio-seconds`` of 10 kHz samples in chunks of
  ``--chunk`` through :class:`~tyre_wave_ros.model.time_domain.HubForceFilter`
  against the streaming estimator
  (:class:`~tyre_wave_ros.signal.streaming.StreamingEstimator`, the node's
  defaults: segment 4096, 8 averages, an estimate every 2048 samples) fed the
  same chunks, alternating, ``--pairs`` pairs (``bench/ratio.py``), CPU time of
  this process: filter / estimator per recorded second.

Like the tests it reserves a ROS domain of its own with LOCALHOST discovery.
Usage: ``.venv/bin/python bench/bench_time_domain.py [--seconds 20] [--chunk 500] [--wheels 8] [--rate-hz 10000]
[--ratio-seconds 20] [--pairs 7] [--json FILE] [--ratio-only | --node-only]``.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
sys.path.insert(0, str(REPO))

from ratio import Comparison, add_ratio_arguments, compare, write_json  # noqa: E402
from ros_env import reserve_domain, stop  # noqa: E402

from tyre_wave_ros.model.parameters import default_tyre  # noqa: E402
from tyre_wave_ros.model.time_domain import HubForceFilter  # noqa: E402
from tyre_wave_ros.signal import StreamingEstimator, WelchSettings  # noqa: E402


def signal_for(wheel: int, samples: int, rate_hz: float) -> np.ndarray:
    t = np.arange(samples) / rate_hz
    rng = np.random.default_rng(wheel)
    return 1e-3 * np.cos(2 * np.pi * (100 + 10 * wheel) * t) + 5e-5 * rng.standard_normal(samples)


def bench_ratio(rate_hz: float, seconds: float, chunk: int, pairs: int) -> Comparison:
    x = signal_for(0, int(rate_hz * seconds), rate_hz)
    prototype = HubForceFilter(default_tyre(), rate_hz)
    period_ns = 1e9 / rate_hz

    def run_filter() -> None:
        prototype.reset()
        for i in range(0, x.size, chunk):
            prototype.process(x[i:i + chunk])

    def run_estimator() -> None:
        est = StreamingEstimator(WelchSettings(), hop=2048)
        for i in range(0, x.size, chunk):
            est.push(int(round(i * period_ns)), rate_hz, x[i:i + chunk])

    return compare(f'{seconds:g} s of {rate_hz:g} Hz samples in chunks of {chunk}, CPU time', run_filter,
                   run_estimator, pairs=pairs, timer=time.process_time, subject_name='HubForceFilter',
                   floor_name='StreamingEstimator')


def _cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def bench_node(wheels: int, rate_hz: float, seconds: float, chunk: int) -> dict:
    import rclpy
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import Header

    from tyre_wave_interfaces.msg import DisplacementSamples, HubForceSamples
    from tyre_wave_ros.ros.qos import spectrum_qos

    log = Path(tempfile.mkstemp(prefix='bench_time_domain_', suffix='.log')[1])
    proc = subprocess.Popen([str(BIN / 'tyre_wave_node'), '--ros-args', '-r', '__ns:=/bench', '-p',
                             'diagnostics_period_s:=0.2', '-p', 'surrogate.enabled:=false'],
                            stdout=log.open('wb'), stderr=subprocess.STDOUT)
    rclpy.init()
    node = Node('bench_time_domain_client', start_parameter_services=False)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    qos = spectrum_qos(1000)
    pub = node.create_publisher(DisplacementSamples, '/bench/contact_patch/displacement_samples', qos)
    received: dict[str, int] = {}
    arrivals: list[float] = []

    def on_samples(m: HubForceSamples) -> None:
        received[m.header.frame_id] = received.get(m.header.frame_id, 0) + 1
        arrivals.append(time.monotonic())

    sub = node.create_subscription(HubForceSamples, '/bench/hub/force_samples', on_samples, qos)
    diags: list = []
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diags.extend(m.status), 50)
    samples = int(rate_hz * seconds)
    data = [signal_for(w, chunk + samples, rate_hz) for w in range(wheels)]
    period_ns = 1e9 / rate_hz

    def send(i: int) -> None:
        sec, nanosec = divmod(int(round(i * period_ns)), 1_000_000_000)
        for w in range(wheels):
            msg = DisplacementSamples(header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=f'wheel{w}'),
                                      sample_rate_hz=rate_hz)
            msg.displacement_m = data[w][i:i + chunk]
            pub.publish(msg)

    def wait(predicate, timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline or proc.poll() is not None:
                raise SystemExit(f'{what} not met within {timeout_s} s:\n{log.read_text()}')
            ex.spin_once(timeout_sec=0.05)

    try:
        wait(lambda: pub.get_subscription_count() > 0 and sub.get_publisher_count() > 0, 60, 'matching')
        t0 = time.monotonic()
        send(0)                                                       # warm-up: the node builds the filter
        wait(lambda: sum(received.values()) >= wheels, 300, 'warm-up answers')
        build_s = time.monotonic() - t0
        received.clear()
        arrivals.clear()
        cpu0 = _cpu_seconds(proc.pid)
        start = time.monotonic()
        late = 0.0
        sent = 0
        for i in range(chunk, chunk + samples, chunk):
            due = start + (i - chunk) / rate_hz
            while time.monotonic() < due:
                ex.spin_once(timeout_sec=max(0.0, due - time.monotonic()))    # keep receiving while waiting
            late = max(late, time.monotonic() - due)
            send(i)
            sent += wheels
        sent_at = time.monotonic()
        wait(lambda: sum(received.values()) >= sent, 60, f'{sent} answers (got {sum(received.values())})')
        last_after_s = arrivals[-1] - sent_at
        ex.spin_once(timeout_sec=0.5)                                 # any duplicate would arrive now
        cpu = _cpu_seconds(proc.pid) - cpu0
        diags.clear()
        values: dict[str, str] = {}
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and not values:
            ex.spin_once(timeout_sec=0.05)
            for s in diags:
                if s.name.startswith('/bench/tyre_wave_node'):
                    values = {kv.key: kv.value for kv in s.values}
        return {'sent': sent, 'received': sum(received.values()), 'per_wheel': dict(sorted(received.items())),
                'rejected': values.get('samples_chunks_rejected'),
                'dropped': values.get('samples_chunks_dropped_queue_full'),
                'restarts_gap': values.get('samples_restarts_gap'), 'build_s': build_s,
                'node_cpu_per_recorded_s': cpu / seconds, 'publisher_max_late_s': late,
                'last_answer_after_last_chunk_s': last_after_s, 'filters': values.get('time_domain_filters')}
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        stop(proc)
        log.unlink(missing_ok=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=20.0, help='recorded seconds sent to the node (20)')
    parser.add_argument('--chunk', type=int, default=500, help='samples per message (500)')
    parser.add_argument('--wheels', type=int, default=8, help='streams (8)')
    parser.add_argument('--rate-hz', type=float, default=10_000.0, help='sample rate (10000)')
    parser.add_argument('--ratio-seconds', type=float, default=20.0, help='recorded seconds per ratio run (20)')
    parser.add_argument('--ratio-only', action='store_true', help='leave out the node over DDS')
    parser.add_argument('--node-only', action='store_true', help='leave out the ratio')
    add_ratio_arguments(parser)
    args = parser.parse_args()
    comparisons = []
    if not args.node_only:
        c = bench_ratio(args.rate_hz, args.ratio_seconds, args.chunk, args.pairs)
        comparisons.append(c)
        print(c.line())
        lo, mid, hi = c.subject_span_s
        print(f'filter CPU per recorded second: {mid / args.ratio_seconds:.4f} s (min {lo / args.ratio_seconds:.4f}, '
              f'max {hi / args.ratio_seconds:.4f}) for one wheel')
    if not args.ratio_only:
        with contextlib.ExitStack() as stack:
            reserve_domain(stack)
            r = bench_node(args.wheels, args.rate_hz, args.seconds, args.chunk)
        lossless = r['received'] == r['sent'] and r['rejected'] == '0' and r['dropped'] == '0' \
            and r['restarts_gap'] == '0'
        print(f'node over DDS, {args.wheels} wheels x {args.rate_hz:g} Hz in chunks of {args.chunk}, '
              f'{args.seconds:g} s in real time: {r["received"]} HubForceSamples for {r["sent"]} chunks '
              f'({r["per_wheel"]}); rejected {r["rejected"]}, dropped {r["dropped"]}, gap restarts '
              f'{r["restarts_gap"]} -> {"LOSSLESS" if lossless else "LOSSES"}; node CPU '
              f'{r["node_cpu_per_recorded_s"]:.3f} s per recorded s (real-time factor); last answer '
              f'{r["last_answer_after_last_chunk_s"] * 1e3:.0f} ms after the last chunk; publisher at most '
              f'{r["publisher_max_late_s"] * 1e3:.0f} ms late; first answers after {r["build_s"]:.1f} s (filter '
              f'build: {r["filters"]})')
    write_json(comparisons, args.json)
    return 0


if __name__ == '__main__':
    sys.exit(main())
