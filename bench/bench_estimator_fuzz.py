"""Seeded fuzz of the spectrum estimator (not a test): bad chunks, then a valid stream that must give its PSD.

Each seed draws ``--chunks`` bad chunks: refused ones (a NaN, an infinity or
a sample beyond 1 km, an empty chunk, a rate of 0, < 0, NaN, inf or above
10 MHz, a chunk longer than ``max_chunk_samples``) on the target frame id or
on one of 200 others (more than the 64 streams the node estimates at once),
and accepted but discontinuous ones on the target (a stamp jumping back or
ahead, another rate, a rate of 1e-300 Hz, samples at +-1 km exactly).  Then a
valid stream of 1024 samples on the target.  Compared with, in the same run,
a fresh estimator fed the valid stream alone (and, for the counts, an
estimator fed the target's accepted chunks and the valid stream): the
estimates of the valid stream must be the fresh estimator's, every refusal
must be counted and every restart too.

* **library**: ``--seeds`` seeds through one
  :class:`~tyre_wave_ros.signal.streaming.StreamingEstimator` per seed;
* **node**: ``--node-seeds`` seeds through the real ``spectrum_estimator_node``
  over DDS (one process; a ROS domain of its own, LOCALHOST discovery), its
  counts from ``/diagnostics``.

Welch settings: segment 256, overlap 0.5, 4 averages, an estimate every 128
samples (a 640-sample buffer); 4096 Hz.  Prints, per part, the seeds, chunks,
refusals and restarts expected and counted, PSDs expected and received, the
largest relative difference from the fresh estimator, and the seeds that
failed.  Exit code 1 if any did.

Usage: ``.venv/bin/python bench/bench_estimator_fuzz.py [--seeds 500] [--node-seeds 10] [--chunks 300]
[--json FILE]``; quickest: ``--seeds 20 --node-seeds 1``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
sys.path.insert(0, str(REPO))

from ros_env import stop  # noqa: E402 (bench/, the script's folder)

from tyre_wave_ros.signal import ChunkError, StreamingEstimator, WelchSettings  # noqa: E402

RATE_HZ = 4096.0
SEGMENT, AVERAGES, HOP, MAX_CHUNK = 256, 4, 128, 1024
VALID_SAMPLES = 1024
CHUNK = 64
OTHER_FRAMES = 200
START_NS = 1_767_225_600 * 1_000_000_000


@dataclass(frozen=True)
class Chunk:
    """One chunk of the fuzz: stamp, rate, samples, frame id, and whether the estimator must refuse it."""

    stamp_ns: int
    rate_hz: float
    samples_m: np.ndarray
    frame: str
    refused: bool


def estimator() -> StreamingEstimator:
    """Return a fresh estimator with the fuzz's settings."""
    return StreamingEstimator(WelchSettings(segment_length=SEGMENT, overlap=0.5, averages=AVERAGES), hop=HOP,
                              max_chunk_samples=MAX_CHUNK)


def fuzz(seed: int, chunks: int, target: str, base_ns: int) -> tuple[list[Chunk], list[Chunk]]:
    """Return the seed's bad chunks and the valid stream after them (on ``target``, far from every fuzzed stamp)."""
    rng = np.random.default_rng(seed)
    out: list[Chunk] = []
    stamp = base_ns
    for _ in range(chunks):
        kind = int(rng.integers(12))
        n = int(rng.integers(1, 200))
        x = rng.standard_normal(n) * 1e-4
        frame = target if rng.random() < 0.5 else f'other_{seed}_{int(rng.integers(OTHER_FRAMES))}'
        rate = RATE_HZ
        refused = True
        if kind == 0:
            x[int(rng.integers(n))] = np.nan
        elif kind == 1:
            x[int(rng.integers(n))] = np.inf if rng.random() < 0.5 else -np.inf
        elif kind == 2:
            x[int(rng.integers(n))] = 10 ** float(rng.uniform(3.01, 300)) * (1 if rng.random() < 0.5 else -1)
        elif kind == 3:
            x = x[:0]
        elif kind == 4:
            rate = float(rng.choice([0.0, -RATE_HZ, np.nan, np.inf, -np.inf, 1.0000001e7, 1e300]))
        elif kind == 5:
            x = rng.standard_normal(MAX_CHUNK + 1 + int(rng.integers(500))) * 1e-4
        else:                                   # accepted on the target, each a discontinuity of some kind
            frame, refused = target, False
            stamp += int(rng.integers(-10**10, 10**10))
            if kind == 9:
                rate = 2 * RATE_HZ
            elif kind == 10:
                rate = 1e-300
            elif kind == 11:
                x = np.where(rng.random(n) < 0.5, 1e3, -1e3)
        out.append(Chunk(stamp, rate, x, frame, refused))
    start = base_ns + 10**14
    valid_x = np.random.default_rng(10_000 + seed).standard_normal(VALID_SAMPLES) * 1e-4
    valid = [Chunk(start + int(round(i * 1e9 / RATE_HZ)), RATE_HZ, valid_x[i:i + CHUNK], target, False)
             for i in range(0, VALID_SAMPLES, CHUNK)]
    return out, valid


@dataclass
class Expected:
    """What an estimator must make of one seed: refusals, restarts, the valid stream's estimates."""

    refused: int
    restarts: int
    estimates: list
    earlier_estimates: int


def expected(bad: list[Chunk], valid: list[Chunk]) -> Expected:
    """Return the seed's expectation: the target's accepted chunks then the valid stream, and a fresh estimator."""
    replica = estimator()
    restarts = earlier = 0
    for c in [c for c in bad if c.frame == valid[0].frame and not c.refused] + valid:
        result = replica.push(c.stamp_ns, c.rate_hz, c.samples_m)
        restarts += result.restart is not None
        earlier += len(result.estimates) if c.stamp_ns < valid[0].stamp_ns else 0
    fresh = estimator()
    estimates = [e for c in valid for e in fresh.push(c.stamp_ns, c.rate_hz, c.samples_m).estimates]
    return Expected(sum(c.refused for c in bad), restarts, estimates, earlier)


def largest_difference(got: list[np.ndarray], want: list) -> float:
    """Largest relative difference of PSDs ``got`` from the estimates ``want``."""
    worst = 0.0
    for g, w in zip(got, want, strict=True):
        scale = np.maximum(np.abs(w.psd_m2_per_hz), np.finfo(float).tiny)
        worst = max(worst, float(np.max(np.abs(np.asarray(g) - w.psd_m2_per_hz) / scale)))
    return worst


def library(seeds: int, chunks: int) -> dict:
    """Fuzz one StreamingEstimator per seed (all chunks as one stream: the library keeps no frame ids)."""
    totals = {'seeds': seeds, 'chunks': 0, 'refused_expected': 0, 'refused': 0, 'restarts_expected': 0,
              'restarts': 0, 'psds_expected': 0, 'psds': 0, 'largest_difference': 0.0, 'failed_seeds': []}
    t0 = time.process_time()
    for seed in range(seeds):
        bad, valid = fuzz(seed, chunks, 'target', START_NS)
        target = [c for c in bad if c.frame == 'target' or c.refused]
        want = expected(bad, valid)
        est = estimator()
        refused = restarts = 0
        psds = []
        for c in target + valid:
            try:
                result = est.push(c.stamp_ns, c.rate_hz, c.samples_m)
            except ChunkError:
                refused += 1
                continue
            restarts += result.restart is not None
            psds += [e.psd_m2_per_hz for e in result.estimates if e.stamp_ns >= valid[0].stamp_ns]
        want_refused = sum(c.refused for c in target)
        ok = refused == want_refused and restarts == want.restarts and len(psds) == len(want.estimates)
        diff = largest_difference(psds, want.estimates) if len(psds) == len(want.estimates) else float('inf')
        if not ok or diff > 1e-12:
            totals['failed_seeds'].append(seed)
        totals['chunks'] += len(target) + len(valid)
        totals['refused_expected'] += want_refused
        totals['refused'] += refused
        totals['restarts_expected'] += want.restarts
        totals['restarts'] += restarts
        totals['psds_expected'] += len(want.estimates)
        totals['psds'] += len(psds)
        totals['largest_difference'] = max(totals['largest_difference'], diff)
    totals['cpu_s'] = time.process_time() - t0
    return totals


def node(seeds: int, chunks: int) -> dict:
    """Fuzz the real spectrum_estimator_node, seed after seed, over DDS."""
    import domain_coordinator

    totals = {'seeds': seeds, 'chunks': 0, 'refused_expected': 0, 'refused': 0, 'restarts_expected': 0,
              'restarts': 0, 'psds_expected': 0, 'psds': 0, 'largest_difference': 0.0, 'failed_seeds': []}
    with contextlib.ExitStack() as stack:
        domain = stack.enter_context(domain_coordinator.domain_id())
        os.environ['ROS_DOMAIN_ID'] = str(domain)
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        os.environ.pop('ROS_LOCALHOST_ONLY', None)
        os.environ.setdefault('ROS_LOG_DIR', tempfile.mkdtemp(prefix='tyre_wave_bench_log_'))
        import rclpy
        from builtin_interfaces.msg import Time
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from std_msgs.msg import Header

        from tyre_wave_interfaces.msg import DisplacementPsd, DisplacementSamples
        from tyre_wave_ros.ros.qos import estimator_qos

        exe = BIN / 'spectrum_estimator_node'
        cmd = [str(exe)] if exe.exists() else [sys.executable, '-m', 'tyre_wave_ros.ros.estimator_node']
        log = Path(tempfile.mkstemp(prefix='tyre_wave_bench_fuzz_', suffix='.log')[1])
        settings = {'segment_length': SEGMENT, 'overlap': 0.5, 'averages': AVERAGES, 'hop': HOP,
                    'max_chunk_samples': MAX_CHUNK, 'diagnostics_period_s': 0.2}
        args = [a for k, v in settings.items() for a in ('-p', f'{k}:={v}')]
        proc = subprocess.Popen([*cmd, '--ros-args', *args], stdout=log.open('wb'), stderr=subprocess.STDOUT,
                                cwd=REPO)
        stack.callback(log.unlink, missing_ok=True)
        context = rclpy.Context()
        rclpy.init(context=context)
        ros = Node('tyre_wave_bench_fuzz', context=context, start_parameter_services=False)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(ros)
        qos = estimator_qos(1000)
        pub = ros.create_publisher(DisplacementSamples, '/contact_patch/displacement_samples', qos)
        psds: list = []
        ros.create_subscription(DisplacementPsd, '/contact_patch/displacement_psd', psds.append, qos)
        status: dict[str, str] = {}

        def on_diagnostics(msg) -> None:
            for s in msg.status:
                if s.name.startswith('/spectrum_estimator_node:'):
                    status.clear()
                    status.update({kv.key: kv.value for kv in s.values})

        ros.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 50)

        def spin_until(predicate, timeout_s: float) -> bool:
            deadline = time.monotonic() + timeout_s
            while not predicate() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            return predicate()

        def send(c: Chunk) -> None:
            sec, nanosec = divmod(c.stamp_ns, 1_000_000_000)
            msg = DisplacementSamples(header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=c.frame))
            msg.sample_rate_hz = float(c.rate_hz)
            msg.displacement_m = c.samples_m.tolist()
            pub.publish(msg)

        try:
            if not spin_until(lambda: pub.get_subscription_count() > 0 and status, 60.0):
                raise SystemExit(f'bench: the estimator did not start:\n{log.read_text()}')
            warm = fuzz(999_999, 0, 'warm_up', START_NS)[1]
            k = 0
            while not any(m.header.frame_id.startswith('warm_up') for m in psds):    # the PSD publisher matched
                for c in warm:
                    send(Chunk(c.stamp_ns, c.rate_hz, c.samples_m, f'warm_up_{k}', False))
                k += 1
                if not spin_until(lambda: any(m.header.frame_id.startswith('warm_up') for m in psds), 2.0) \
                        and k > 30:
                    raise SystemExit('bench: no PSD from the estimator')
            for seed in range(seeds):
                frame = f'fuzzed_{seed}'
                bad, valid = fuzz(seed, chunks, frame, START_NS + seed * 10**15)
                want = expected(bad, valid)
                spin_until(lambda: False, 0.3)
                before = dict(status)
                for c in bad + valid:
                    send(c)
                sent = len(bad) + len(valid)
                received_at_least = int(before['chunks_received']) + sent
                psds_at_least = len(want.estimates) + want.earlier_estimates

                def done(frame: str = frame, received: int = received_at_least, count: int = psds_at_least) -> bool:
                    return (int(status['chunks_received']) >= received
                            and len([m for m in psds if m.header.frame_id == frame]) >= count)

                spin_until(done, 30.0)
                spin_until(lambda: False, 0.5)
                got = [np.asarray(m.psd_m2_per_hz) for m in psds if m.header.frame_id == frame
                       and int(m.header.stamp.sec) * 10**9 + int(m.header.stamp.nanosec) >= valid[0].stamp_ns]
                refused = int(status['chunks_rejected']) - int(before['chunks_rejected'])
                restarts = (int(status['restarts_gap']) + int(status['restarts_rate_change'])
                            - int(before['restarts_gap']) - int(before['restarts_rate_change']))
                ok = (refused == want.refused and restarts == want.restarts and len(got) == len(want.estimates)
                      and int(status['chunks_received']) - int(before['chunks_received']) == sent)
                diff = largest_difference(got, want.estimates) if len(got) == len(want.estimates) else float('inf')
                if not ok or diff > 1e-12:
                    totals['failed_seeds'].append(seed)
                totals['chunks'] += sent
                totals['refused_expected'] += want.refused
                totals['refused'] += refused
                totals['restarts_expected'] += want.restarts
                totals['restarts'] += restarts
                totals['psds_expected'] += len(want.estimates)
                totals['psds'] += len(got)
                totals['largest_difference'] = max(totals['largest_difference'], diff)
                psds.clear()
            totals['node_running'] = proc.poll() is None
        finally:
            executor.shutdown()
            ros.destroy_node()
            rclpy.try_shutdown(context=context)
            stop(proc)
    return totals


def _line(part: str, t: dict) -> str:
    return (f'{part}: {t["seeds"]} seeds, {t["chunks"]} chunks; refused {t["refused"]} of {t["refused_expected"]} '
            f'expected, restarts {t["restarts"]} of {t["restarts_expected"]}, PSDs of the valid streams '
            f'{t["psds"]} of {t["psds_expected"]}; largest relative difference from a fresh estimator '
            f'{t["largest_difference"]:.2g}; failed seeds: {t["failed_seeds"] or "none"}')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seeds', type=int, default=500, help='seeds through the library (default 500)')
    parser.add_argument('--node-seeds', type=int, default=10, help='seeds through the real node (default 10; 0: '
                                                                    'none)')
    parser.add_argument('--chunks', type=int, default=300, help='bad chunks per seed (default 300)')
    parser.add_argument('--json', metavar='FILE', help='also write the results as JSON')
    args = parser.parse_args()
    print(f'spectrum estimator fuzz: {platform.node()}, {os.cpu_count()} cores, Python {platform.python_version()}; '
          f'segment {SEGMENT}, {AVERAGES} averages, hop {HOP}, max_chunk_samples {MAX_CHUNK}, {RATE_HZ:g} Hz',
          flush=True)
    results = {'library': library(args.seeds, args.chunks)}
    print(_line('library', results['library']) + f' ({results["library"]["cpu_s"]:.1f} CPU-s)', flush=True)
    if args.node_seeds:
        results['node'] = node(args.node_seeds, args.chunks)
        print(_line('node', results['node']) + ('' if results['node']['node_running'] else '; NODE EXITED'),
              flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    failed = any(r['failed_seeds'] for r in results.values()) or not results.get('node', {}).get('node_running', True)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
