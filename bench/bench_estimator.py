"""Benchmark of the spectrum estimator (not a test): its cost against a floor, and 8 wheels x 10 kHz losing nothing.

Three parts, all with the node's defaults (segment 4096, overlap 0.5, 8
averages, Hann, an estimate every 2048 samples, i.e. about 4.9 estimates/s
per 10 kHz wheel):

* **ratio**: one stream of ``--ratio-seconds`` (60) of 10 kHz samples in
  chunks of ``--chunk``, through the library's
  :class:`~tyre_wave_ros.signal.streaming.StreamingEstimator` against the
  floor, an incremental Welch written here with nothing else (no checks, no
  ring buffer, no estimate objects) that transforms each new segment once,
  keeps the last 8 power spectra and updates their sum by adding the new and
  subtracting the oldest, and scales the newest transform into the amplitude
  spectrum; alternating, ``--pairs`` pairs (``bench/ratio.py``), CPU time of
  this process.  Also the landed estimator (``helpers.streaming_reference``,
  a fresh Welch and amplitude transform per estimate) against the library.
  The largest relative difference between the floor's last PSD and the
  library's is printed, to show they do the same work;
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
Usage: ``.venv/bin/python bench/bench_estimator.py [--seconds 10] [--chunk 500] [--wheels 8] [--rate-hz 10000]
[--ratio-seconds 60] [--pairs 7] [--json FILE]``.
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
sys.path.insert(0, str(REPO / 'test'))          # the test helpers: the landed estimator

from ratio import MIN_PAIRS, Comparison, add_ratio_arguments, compare, write_json  # noqa: E402
from ros_env import reserve_domain, spin_until_stopped, stop  # noqa: E402

from helpers.streaming_reference import StreamingEstimatorReference  # noqa: E402
from tyre_wave_ros.signal import StreamingEstimator, WelchSettings, window_values  # noqa: E402


def signal_for(wheel: int, samples: int, rate_hz: float) -> np.ndarray:
    t = np.arange(samples) / rate_hz
    rng = np.random.default_rng(wheel)
    return 1e-3 * np.cos(2 * np.pi * (100 + 10 * wheel) * t) + 5e-5 * rng.standard_normal(samples)


def library_stream(estimator_type: type, x: np.ndarray, rate_hz: float, chunk: int) -> np.ndarray:
    """Feed ``x`` to a fresh estimator in chunks of ``chunk``; return the last PSD."""
    est = estimator_type(WelchSettings(), hop=2048)
    period_ns = 1e9 / rate_hz
    last = np.zeros(0)
    for i in range(0, x.size, chunk):
        for e in est.push(int(round(i * period_ns)), rate_hz, x[i:i + chunk]).estimates:
            last = e.psd_m2_per_hz
    return last


def floor_welch(x: np.ndarray, rate_hz: float, chunk: int, settings: WelchSettings, hop: int) -> np.ndarray:
    """Return the last PSD of the floor: an incremental Welch that transforms each new segment once.

    The chunks are copied into one array (no ring, no checks); each segment is
    detrended, windowed and transformed when complete; its power spectrum goes
    into a ring of ``averages`` and the sum is updated by adding it and
    subtracting the one it replaces.  At each estimate the sum is scaled into
    the PSD and the newest transform into the amplitude spectrum (computed
    like the library's, then dropped).
    """
    n, step, m = settings.segment_length, settings.step, settings.averages
    assert hop % step == 0 and n % 2 == 0, 'the floor needs an even segment and a hop that is a multiple of the step'
    w = window_values(settings.window, n)
    weight = np.full(n // 2 + 1, 2.0)
    weight[0] = weight[-1] = 1.0
    factor = weight / (rate_hz * float((w * w).sum()) * m)
    w_sum = float(w.sum())
    record = np.empty(x.size)
    ring = np.zeros((m, n // 2 + 1))
    total = np.zeros(n // 2 + 1)
    slot, filled, segment_end, next_at = 0, 0, n, settings.buffer_length
    psd = np.zeros(0)
    for i in range(0, x.size, chunk):
        part = x[i:i + chunk]
        record[filled:filled + part.size] = part
        filled += part.size
        while segment_end <= filled:
            segment = record[segment_end - n:segment_end]
            spectrum = np.fft.rfft(w * (segment - segment.mean()))
            power = spectrum.real * spectrum.real + spectrum.imag * spectrum.imag
            total += power - ring[slot]
            ring[slot] = power
            slot = (slot + 1) % m
            if segment_end == next_at:
                psd = total * factor
                amplitude = spectrum / w_sum
                amplitude[1:(n + 1) // 2] *= 2.0
                next_at += hop
            segment_end += step
    return psd


def bench_ratios(rate_hz: float, seconds: float, chunk: int, pairs: int) -> list[Comparison]:
    """Compare the library with the floor, and the landed estimator with the library, on one stream."""
    x = signal_for(0, int(rate_hz * seconds), rate_hz)
    what = f'streaming estimator, {rate_hz:g} Hz x {seconds:g} s in chunks of {chunk}'
    library = compare(what, lambda: library_stream(StreamingEstimator, x, rate_hz, chunk),
                      lambda: floor_welch(x, rate_hz, chunk, WelchSettings(), 2048), pairs=pairs,
                      timer=time.process_time, subject_name='library', floor_name='floor')
    ours = library_stream(StreamingEstimator, x, rate_hz, chunk)
    floor = floor_welch(x, rate_hz, chunk, WelchSettings(), 2048)
    print(library.line())
    print(f'  largest relative difference of the last PSD, floor against library: '
          f'{float(np.max(np.abs(floor / ours - 1))):.2g}')
    landed = compare(what, lambda: library_stream(StreamingEstimatorReference, x, rate_hz, chunk),
                     lambda: library_stream(StreamingEstimator, x, rate_hz, chunk), pairs=pairs,
                     timer=time.process_time, subject_name='landed', floor_name='library')
    print(landed.line())
    return [library, landed]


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
    # the parts: chunks that complete no estimate (the buffer not yet full), and one hop per chunk, each
    # completing an estimate (its chunk's checks and write included)
    settings = WelchSettings()
    x = signal_for(0, settings.buffer_length + 50 * 2048, rate_hz)
    est = StreamingEstimator(settings, hop=2048)
    filling = list(range(0, settings.buffer_length - chunk, chunk))
    t0 = time.process_time()
    for i in filling:
        est.push(int(round(i * period_ns)), rate_hz, x[i:i + chunk])
    t_chunk = (time.process_time() - t0) / len(filling)
    est = StreamingEstimator(settings, hop=2048)
    est.push(0, rate_hz, x[:settings.buffer_length])
    hops = range(settings.buffer_length, x.size, 2048)
    t0 = time.process_time()
    for i in hops:
        est.push(int(round(i * period_ns)), rate_hz, x[i:i + 2048])
    t_est = (time.process_time() - t0) / len(hops)
    return {'cpu_s': cpu, 'estimates': estimates, 'realtime_factor': cpu / seconds,
            'chunk_us': t_chunk * 1e6, 'estimate_ms': t_est * 1e3}


def _cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def floor_node_main(depth: int) -> int:
    """Run the floor of the node's CPU: a minimal rclpy node taking the same chunks and doing nothing with them."""
    import rclpy
    from rclpy.node import Node

    from tyre_wave_interfaces.msg import DisplacementSamples
    from tyre_wave_ros.ros.qos import estimator_qos

    rclpy.init()
    node = Node('spectrum_estimator_node', namespace='/bench', start_parameter_services=False)
    node.create_subscription(DisplacementSamples, '/bench/contact_patch/displacement_samples', lambda msg: None,
                             estimator_qos(depth))
    return spin_until_stopped(node)


def bench_node(wheels: int, rate_hz: float, seconds: float, chunk: int, speed: float = 1.0,
               depth: int = 1000, floor: bool = False) -> dict:
    """Feed the node (``floor``: the minimal node of :func:`floor_node_main`) in real time; return the counts."""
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
    command = ([sys.executable, __file__, '--role', 'floor', '--qos-depth', str(depth)] if floor else
               [str(exe), '--ros-args', '-r', '__ns:=/bench', '-p', 'diagnostics_period_s:=0.2',
                '-p', f'qos_depth:={depth}'])
    proc = subprocess.Popen(command, stdout=log.open('wb'), stderr=subprocess.STDOUT)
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
        deadline = time.monotonic() + (0.5 if floor else 20)
        while time.monotonic() < deadline and (floor or sum(received.values()) < wheels * expected):
            ex.spin_once(timeout_sec=0.05)
        lag = time.monotonic() - start - (seconds / speed if speed > 0 else sent_s)
        cpu = _cpu_seconds(proc.pid) - cpu0
        diags.clear()
        values = {}
        deadline = time.monotonic() + (0 if floor else 5)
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
        stop(proc)
        log.unlink(missing_ok=True)


def node_ratio_main(args: argparse.Namespace) -> int:
    """Alternate node and floor runs (one untimed pair first); print the ratio of CPU per recorded second."""
    if args.pairs < MIN_PAIRS:
        raise SystemExit(f'bench: --pairs {args.pairs}; a ratio needs at least {MIN_PAIRS}')
    node_cpu, floor_cpu = [], []
    with contextlib.ExitStack() as stack:
        reserve_domain(stack)
        for k in range(args.pairs + 1):
            for floor, cpu in ((False, node_cpu), (True, floor_cpu)):
                r = bench_node(args.wheels, args.rate_hz, args.seconds, args.chunk, args.speed, args.qos_depth,
                               floor=floor)
                if k:
                    cpu.append(r['node_cpu_per_recorded_s'])
                if not floor and r['psd_received'] != r['psd_expected']:
                    print(f'  node run {k}: {r["psd_received"]} of {r["psd_expected"]} PSDs received', flush=True)
    comparison = Comparison(f'estimator node CPU per recorded second, {args.wheels} wheels x {args.rate_hz:g} Hz, '
                            f'chunks of {args.chunk}', 'spectrum_estimator_node', 'minimal node',
                            tuple(node_cpu), tuple(floor_cpu))
    print(comparison.line() + ' (CPU time per recorded second)', flush=True)
    write_json([comparison], args.json)
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--chunk', type=int, default=500, help='samples per chunk (default 500 = 50 ms at 10 kHz)')
    parser.add_argument('--wheels', type=int, default=8)
    parser.add_argument('--rate-hz', type=float, default=10_000.0)
    parser.add_argument('--speed', type=float, default=1.0,
                        help='publish at SPEED x real time (default 1; 0 = as fast as the publisher can)')
    parser.add_argument('--qos-depth', type=int, default=1000, help="the node's qos_depth and the bench's (1000)")
    parser.add_argument('--library-only', action='store_true', help='leave out the node over DDS')
    parser.add_argument('--ratio-seconds', type=float, default=60.0,
                        help='recorded seconds of the one stream of the library / floor ratio (default 60)')
    parser.add_argument('--node-ratio', action='store_true',
                        help="only the node's CPU per recorded second against a minimal rclpy node taking the same "
                             'chunks, in alternating runs of --seconds each (--pairs pairs)')
    parser.add_argument('--role', choices=('floor',), help=argparse.SUPPRESS)
    add_ratio_arguments(parser)
    args = parser.parse_args()
    if args.role == 'floor':
        return floor_node_main(args.qos_depth)
    if args.node_ratio:
        return node_ratio_main(args)
    print(f'{args.wheels} wheels x {args.rate_hz:g} Hz, chunks of {args.chunk} samples, {args.seconds:g} s; '
          f'machine: {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f} (timings vary with other load)')
    write_json(bench_ratios(args.rate_hz, args.ratio_seconds, args.chunk, args.pairs), args.json)
    lib = bench_library(args.wheels, args.rate_hz, args.seconds, args.chunk)
    print(f'library: {lib["cpu_s"]:.3f} s CPU for {args.seconds:g} s of data -> real-time factor '
          f'{lib["realtime_factor"]:.3f} (< 1 keeps up); {lib["estimates"]} estimates; '
          f'{lib["chunk_us"]:.1f} us per chunk completing no estimate, {lib["estimate_ms"]:.3f} ms per '
          'chunk of one hop completing one')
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
