"""Benchmark of the spectrum estimator (not a test): does it keep up with 8 wheels x 10 kHz, losing nothing.

Two parts, both with the node's defaults (segment 4096, overlap 0.5, 8
averages, Hann, an estimate every 2048 samples, i.e. about 4.9 estimates/s
per 10 kHz wheel):

* **library**: 8 :class:`~tyre_wave_ros.signal.streaming.StreamingEstimator`
  streams fed ``--seconds`` of 10 kHz samples in chunks of ``--chunk``
  samples as fast as possible; prints the cost per chunk (ring-buffer
  write, checks), per estimate (Welch over 8 segments + the amplitude
  spectrum), and the real-time factor (CPU time / recorded time; < 1 keeps up);
* **node**: the real ``spectrum_estimator_node`` executable (one process,
  8 streams by frame id, as one wheel node per stream would see 1/8 of it) fed
  the same chunks over DDS, paced in real time, for ``--seconds``; checks from
  its /diagnostics that every sample was accepted (no refusal, no gap
  restart) and counts the PSDs received against the number expected; prints
  the node's CPU time per recorded second (from /proc).

Like the tests it reserves a ROS domain of its own with LOCALHOST discovery.
Usage: ``.venv/bin/python bench/bench_estimator.py [--seconds 10] [--chunk 500] [--wheels 8] [--rate-hz 10000]``.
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

from tyre_wave_ros.signal import StreamingEstimator, WelchSettings  # noqa: E402


def reserve_domain(stack: contextlib.ExitStack) -> int:
    """Reserve a machine-wide unique ROS domain and LOCALHOST discovery (before rclpy is initialised)."""
    import domain_coordinator

    domain = stack.enter_context(domain_coordinator.domain_id())
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    os.environ.setdefault('ROS_LOG_DIR', tempfile.mkdtemp(prefix='tyre_wave_bench_log_'))
    return domain


def signal_for(wheel: int, samples: int, rate_hz: float) -> np.ndarray:
    t = np.arange(samples) / rate_hz
    rng = np.random.default_rng(wheel)
    return 1e-3 * np.cos(2 * np.pi * (100 + 10 * wheel) * t) + 5e-5 * rng.standard_normal(samples)


def bench_library(wheels: int, rate_hz: float, seconds: float, chunk: int) -> dict:
    samples = int(rate_hz * seconds)
    data = [signal_for(w, samples, rate_hz) for w in range(wheels)]
    period_ns = 1e9 / rate_hz
    ests = [StreamingEstimator(WelchSettings(), hop=2048) for _ in range(wheels)]
    estimates = 0
    start = time.process_time()
    for i in range(0, samples, chunk):
        stamp = int(round(i * period_ns))
        for w in range(wheels):
            estimates += len(ests[w].push(stamp, rate_hz, data[w][i:i + chunk]).estimates)
    cpu = time.process_time() - start
    # the parts: pushes that complete no estimate, and one estimate alone
    est = ests[0]
    t0 = time.process_time()
    n = 2000
    for _ in range(n):
        est._write(data[0][:chunk])
    t_chunk = (time.process_time() - t0) / n
    t0 = time.process_time()
    for _ in range(50):
        est._estimate()
    t_est = (time.process_time() - t0) / 50
    return {'cpu_s': cpu, 'estimates': estimates, 'realtime_factor': cpu / seconds,
            'chunk_us': t_chunk * 1e6, 'estimate_ms': t_est * 1e3}


def _cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def bench_node(wheels: int, rate_hz: float, seconds: float, chunk: int, speed: float = 1.0,
               depth: int = 1000) -> dict:
    import rclpy
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import Header

    from tyre_wave_interfaces.msg import DisplacementPsd, DisplacementSamples
    from tyre_wave_ros.ros.qos import estimator_qos

    log = Path(tempfile.mkstemp(prefix='bench_estimator_', suffix='.log')[1])
    exe = BIN / 'spectrum_estimator_node'
    proc = subprocess.Popen([str(exe), '--ros-args', '-r', '__ns:=/bench', '-p', 'diagnostics_period_s:=0.2',
                             '-p', f'qos_depth:={depth}'],
                            stdout=log.open('wb'), stderr=subprocess.STDOUT)
    rclpy.init()
    node = Node('bench_estimator_client', start_parameter_services=False)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    qos = estimator_qos(depth)
    pub = node.create_publisher(DisplacementSamples, '/bench/contact_patch/displacement_samples', qos)
    received: dict[str, int] = {}
    node.create_subscription(DisplacementPsd, '/bench/contact_patch/displacement_psd',
                             lambda m: received.__setitem__(m.header.frame_id, received.get(m.header.frame_id, 0) + 1),
                             qos)
    diags: list = []
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diags.extend(m.status), 50)
    try:
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                raise SystemExit(f'estimator did not start:\n{log.read_text()}')
            ex.spin_once(timeout_sec=0.05)
        ex.spin_once(timeout_sec=0.5)
        samples = int(rate_hz * seconds)
        data = [signal_for(w, samples, rate_hz) for w in range(wheels)]
        period_ns = 1e9 / rate_hz
        cpu0 = _cpu_seconds(proc.pid)
        start = time.monotonic()
        late = 0.0
        for i in range(0, samples, chunk):
            due = start + i / (rate_hz * speed) if speed > 0 else 0.0
            while time.monotonic() < due:
                ex.spin_once(timeout_sec=max(0.0, due - time.monotonic()))    # keep receiving while waiting
            if speed > 0:
                late = max(late, time.monotonic() - due)
            elif i % (chunk * 20) == 0:
                ex.spin_once(timeout_sec=0.0)
            stamp = int(round(i * period_ns))
            sec, nanosec = divmod(stamp, 1_000_000_000)
            for w in range(wheels):
                msg = DisplacementSamples(header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=f'wheel{w}'),
                                          sample_rate_hz=rate_hz)
                msg.displacement_m = data[w][i:i + chunk]
                pub.publish(msg)
        sent_s = time.monotonic() - start
        expected = 1 + (samples - 18432) // 2048
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and sum(received.values()) < wheels * expected:
            ex.spin_once(timeout_sec=0.05)
        lag = time.monotonic() - start - (seconds / speed if speed > 0 else sent_s)
        cpu = _cpu_seconds(proc.pid) - cpu0
        diags.clear()
        values = {}
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and not values:
            ex.spin_once(timeout_sec=0.05)
            for s in diags:
                if s.name.startswith('/bench/spectrum_estimator_node'):
                    values = {kv.key: kv.value for kv in s.values}
        return {'sent_samples': samples * wheels, 'accepted': int(values.get('samples_accepted', -1)),
                'rejected_chunks': int(values.get('chunks_rejected', -1)),
                'gap_restarts': int(values.get('restarts_gap', -1)),
                'psd_expected': wheels * expected, 'psd_received': sum(received.values()),
                'node_cpu_per_recorded_s': cpu / seconds, 'publisher_wall_s': sent_s, 'publisher_max_late_s': late,
                'last_psd_after_end_s': lag}
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        proc.send_signal(2)
        proc.wait(10)
        log.unlink(missing_ok=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--chunk', type=int, default=500, help='samples per chunk (default 500 = 50 ms at 10 kHz)')
    parser.add_argument('--wheels', type=int, default=8)
    parser.add_argument('--rate-hz', type=float, default=10_000.0)
    parser.add_argument('--speed', type=float, default=1.0,
                        help='publish at SPEED x real time (default 1; 0 = as fast as the publisher can)')
    parser.add_argument('--qos-depth', type=int, default=1000, help="the node's qos_depth and the bench's (1000)")
    parser.add_argument('--library-only', action='store_true')
    args = parser.parse_args()
    print(f'{args.wheels} wheels x {args.rate_hz:g} Hz, chunks of {args.chunk} samples, {args.seconds:g} s; '
          f'machine: {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f} (timings vary with other load)')
    lib = bench_library(args.wheels, args.rate_hz, args.seconds, args.chunk)
    print(f'library: {lib["cpu_s"]:.3f} s CPU for {args.seconds:g} s of data -> real-time factor '
          f'{lib["realtime_factor"]:.3f} (< 1 keeps up); {lib["estimates"]} estimates; '
          f'{lib["chunk_us"]:.1f} us per chunk written, {lib["estimate_ms"]:.2f} ms per estimate')
    if args.library_only:
        return 0
    with contextlib.ExitStack() as stack:
        reserve_domain(stack)
        r = bench_node(args.wheels, args.rate_hz, args.seconds, args.chunk, args.speed, args.qos_depth)
    lossless = (r['accepted'] == r['sent_samples'] and r['rejected_chunks'] == 0 and r['gap_restarts'] == 0
                and r['psd_received'] == r['psd_expected'])
    print(f'node over DDS at {args.speed:g} x real time, qos_depth {args.qos_depth}: {r["accepted"]} of '
          f'{r["sent_samples"]} samples accepted, {r["rejected_chunks"]} chunks '
          f'refused, {r["gap_restarts"]} gap restarts, {r["psd_received"]} of {r["psd_expected"]} PSDs received '
          f'-> {"LOSSLESS" if lossless else "LOSSES"}; node CPU {r["node_cpu_per_recorded_s"]:.3f} s per recorded s; '
          f'publisher needed {r["publisher_wall_s"]:.2f} s (latest {r["publisher_max_late_s"] * 1e3:.0f} ms behind), '
          f'last PSD {r["last_psd_after_end_s"]:.2f} s after the last chunk was due')
    return 0


if __name__ == '__main__':
    sys.exit(main())
