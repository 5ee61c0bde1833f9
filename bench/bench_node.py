"""Benchmark of the real ``tyre_wave_node`` over DDS (not a test): service latency and spectrum throughput.

Measures, against the node executable started in a subprocess:

* the ``get_dynamic_stiffness`` round trip at 16, 1024 and 8192 frequencies,
  p50 and p99, both *warm* (the same grid again: answered from the node's cache)
  and *cold* (a new grid every call: the model computes);
* the sustained ``contact_patch/displacement_spectrum`` -> ``hub/force_spectrum``
  throughput with 1024 bins on one grid: spectra are published at a fixed
  rate for a few seconds, and a rate counts as sustained only if every
  spectrum is answered, in order (zero loss); the rate is raised until that
  fails or the node falls behind; beside the losses seen by the benchmark, the
  table gives the node's own count of lost input spectra (``spectra_lost`` on
  ``/diagnostics``: gaps in the publisher's sequence numbers).

Like the test suite, it reserves a ROS domain of its own (``domain_coordinator``)
with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` before rclpy starts, so it
neither sees nor disturbs other ROS processes on the machine.

Usage: ``.venv/bin/python bench/bench_node.py [--quick] [--json FILE]``.  A new grid is compared
with the repeated grid of the same run (a cached answer: rclpy and DDS alone); every spectrum the
benchmark misses must be counted by the node.  ``--service-only`` runs just the 1024-frequency
service series.  ``--floor-ratio [N ...]`` runs only the ratios to a minimal server of the same
``.srv`` returning a stored answer, at each N (default :data:`FLOOR_RATIO_SIZES`: how the time
scales with the request), as ``make bench`` does.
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
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))     # ratio.py, ros_env.py
from ros_env import reserve_domain, stop  # noqa: E402

BIN = Path(sys.executable).parent
CONFIG = REPO / 'config' / 'default_tyre.yaml'
#: Extra node arguments for A/B runs, e.g. BENCH_NODE_ARGS='-p surrogate.enabled:=false'.
NODE_EXTRA = os.environ.get('BENCH_NODE_ARGS', '').split()
SIZES = (16, 1024, 8192)
#: Frequencies of the --floor-ratio requests: time against the floor at each size shows how the node scales.
FLOOR_RATIO_SIZES = (1024, 8192, 65536)
BINS = 1024


def start_node(log: Path) -> subprocess.Popen:
    exe = BIN / 'tyre_wave_node'
    cmd = [str(exe)] if exe.exists() else [sys.executable, '-m', 'tyre_wave_ros.ros.tyre_node']
    return subprocess.Popen([*cmd, '--ros-args', '--params-file', str(CONFIG), *NODE_EXTRA], stdout=log.open('wb'),
                            stderr=subprocess.STDOUT, cwd=REPO)


def rss_mb(pid: int) -> float:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024.0
    return float('nan')


class Client:
    """One rclpy context, node and executor in this process."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node('tyre_wave_bench', context=self.context, start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def wait_for_surrogate(client: Client, timeout_s: float) -> float | None:
    """Wait until the node's /diagnostics say ``surrogate_state: ready``; return the seconds waited (None: never)."""
    from diagnostic_msgs.msg import DiagnosticArray

    ready = []

    def on_diagnostics(msg) -> None:
        for status in msg.status:
            if any(kv.key == 'surrogate_state' and kv.value == 'ready' for kv in status.values):
                ready.append(True)

    sub = client.node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    t0 = time.perf_counter()
    try:
        while not ready and time.perf_counter() - t0 < timeout_s:
            client.executor.spin_once(timeout_sec=0.1)
    finally:
        client.node.destroy_subscription(sub)
    return time.perf_counter() - t0 if ready else None


def bench_service(client: Client, quantity: str, warm_calls: int, cold_calls: dict[int, int],
                  sizes: tuple[int, ...] = SIZES) -> list[dict]:
    from tyre_wave_interfaces.srv import GetDynamicStiffness

    cli = client.node.create_client(GetDynamicStiffness, '/get_dynamic_stiffness')
    if not cli.wait_for_service(timeout_sec=30.0):
        raise SystemExit('bench: the node offers no /get_dynamic_stiffness within 30 s')
    rng = np.random.default_rng(1)
    rows = []

    def round_trip(freqs: np.ndarray) -> float:
        request = GetDynamicStiffness.Request(frequencies_hz=freqs.tolist(), quantity=quantity)
        t0 = time.perf_counter()
        future = cli.call_async(request)
        deadline = t0 + 60.0
        # A spin_once loop: rclpy 7.1's spin_until_future_complete gets slower with every call it has served
        # (about +1 ms per 50 calls measured here), which would be measured as node latency.
        while not future.done() and time.perf_counter() < deadline:
            client.executor.spin_once(timeout_sec=0.1)
        dt = time.perf_counter() - t0
        if not future.done() or not future.result().success:
            raise SystemExit(f'bench: request failed: {future.result().message if future.done() else "timeout"}')
        return dt

    for n in sizes:
        grid = np.geomspace(5.0, 2000.0, n)
        round_trip(grid)                                   # fill the cache for the warm runs
        # Warm and cold calls interleaved (cold ones spread evenly), so that a change of the machine's speed
        # during the series hits both and their ratio is of one run.
        warm, cold = [], []
        every = max(1, warm_calls // max(1, cold_calls[n]))
        for i in range(max(warm_calls, cold_calls[n])):
            if i < warm_calls:
                warm.append(round_trip(grid))
            if len(cold) < cold_calls[n] and i % every == 0:
                cold.append(round_trip(grid * (1.0 + 1e-6 * (1 + rng.random()))))
        for mode, samples in (('warm', warm), ('cold', cold)):
            ms = np.asarray(samples) * 1e3
            rows.append({'frequencies': n, 'mode': mode, 'calls': len(ms), 'p50_ms': float(np.percentile(ms, 50)),
                         'p99_ms': float(np.percentile(ms, 99)), 'max_ms': float(ms.max())})
    return rows


def bench_floor_ratio(client: Client, quantity: str, sizes: tuple[int, ...], pairs: int,
                      calls: int) -> list:
    """Node with a new grid every call against a minimal server returning a stored answer, alternating rounds.

    The floor is ``bench_service_clients.py``'s server (same ``.srv``, same service QoS) holding the node's
    answer at the size, in a process of its own; both are called by this client with the same QoS.  A round
    is ``calls`` calls to one side; rounds alternate node, floor, ... (one untimed pair first); the comparison
    is of the rounds' p50 (``ratio.Comparison``: min/median/max and the median per-pair ratio).
    """
    import statistics

    from ratio import MIN_PAIRS, Comparison

    from tyre_wave_interfaces.srv import GetDynamicStiffness
    from tyre_wave_ros.ros.qos import service_qos
    from tyre_wave_ros.ros.settings import SERVICE_QUEUE_DEPTH

    if pairs < MIN_PAIRS:
        raise SystemExit(f'bench: --pairs {pairs}; a ratio needs at least {MIN_PAIRS}')
    script = Path(__file__).resolve().parent / 'bench_service_clients.py'
    qos = service_qos(SERVICE_QUEUE_DEPTH)
    node_cli = client.node.create_client(GetDynamicStiffness, '/get_dynamic_stiffness', qos_profile=qos)
    floor_cli = client.node.create_client(GetDynamicStiffness, '/floor/get_dynamic_stiffness', qos_profile=qos)
    comparisons = []
    counter = 0
    for n in sizes:
        floor = subprocess.Popen([sys.executable, str(script), '--role', 'floor', '--floor-frequencies', str(n)],
                                 stdout=subprocess.PIPE, text=True)
        try:
            assert floor.stdout is not None and floor.stdout.readline().strip() == 'ready'
            for cli in (node_cli, floor_cli):
                if not cli.wait_for_service(timeout_sec=30.0):
                    raise SystemExit(f'bench: no {cli.srv_name} within 30 s')
            end = time.monotonic() + 1.0          # the servers' answer writers match this client a moment later
            while time.monotonic() < end:
                client.executor.spin_once(timeout_sec=0.05)
            base = np.geomspace(10.0, 2000.0, n)

            def round_p50(cli, new_grid: bool, base: np.ndarray = base, n: int = n) -> float:
                nonlocal counter
                times = []
                for _ in range(calls):
                    counter += 1
                    grid = base * (1.0 + 1e-9 * counter) if new_grid else base
                    request = GetDynamicStiffness.Request(frequencies_hz=grid.tolist(), quantity=quantity)
                    t0 = time.perf_counter()
                    future = cli.call_async(request)
                    while not future.done() and time.perf_counter() - t0 < 60.0:
                        client.executor.spin_once(timeout_sec=0.05)
                    if not future.done() or not future.result().success:
                        raise SystemExit(f'bench: {cli.srv_name} failed at {n} frequencies')
                    times.append(time.perf_counter() - t0)
                return statistics.median(times)

            for label, new_grid in ((f'service p50, new {n}-frequency grid', True),
                                    (f'service p50, repeated {n}-frequency grid', False)):
                node_s, floor_s = [], []
                for k in range(pairs + 1):
                    a, b = round_p50(node_cli, new_grid), round_p50(floor_cli, False)
                    if k:
                        node_s.append(a)
                        floor_s.append(b)
                comparison = Comparison(label, 'tyre_wave_node', 'minimal server', tuple(node_s), tuple(floor_s))
                print(comparison.line(), flush=True)
                comparisons.append(comparison)
        finally:
            stop(floor)
    return comparisons


def bench_throughput(client: Client, node_pid: int, rates: list[float], seconds: float) -> list[dict]:
    from builtin_interfaces.msg import Time

    from tyre_wave_interfaces.msg import DisplacementSpectrum, HubForceSpectrum
    from tyre_wave_ros.ros.conversions import fill_displacement
    from tyre_wave_ros.ros.qos import spectrum_qos

    qos = spectrum_qos(1000)
    received: list[tuple[int, float]] = []
    pub = client.node.create_publisher(DisplacementSpectrum, '/contact_patch/displacement_spectrum', qos)
    client.node.create_subscription(HubForceSpectrum, '/hub/force_spectrum',
                                    lambda m: received.append((m.header.stamp.sec, time.perf_counter())), qos)
    deadline = time.monotonic() + 30.0
    while not (pub.get_subscription_count() and client.node.count_publishers('/hub/force_spectrum')):
        if time.monotonic() > deadline:
            raise SystemExit('bench: spectrum topics not matched within 30 s')
        client.executor.spin_once(timeout_sec=0.05)
    from diagnostic_msgs.msg import DiagnosticArray

    diagnostics: dict[str, str] = {}

    def on_diagnostics(msg) -> None:
        for status in msg.status:
            if status.name.startswith('/tyre_wave_node:'):
                diagnostics.clear()
                diagnostics.update({kv.key: kv.value for kv in status.values})

    client.node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)

    def node_lost() -> int:
        """Return the node's own count of lost input spectra, from a /diagnostics message published from now on."""
        diagnostics.clear()
        end = time.monotonic() + 5.0
        while not diagnostics and time.monotonic() < end:
            client.executor.spin_once(timeout_sec=0.05)
        return int(diagnostics.get('spectra_lost', -1))

    f = np.linspace(1.0, 1024.0, BINS)
    x = 1e-4 * np.exp(-1j * f / 300.0)
    template = fill_displacement(DisplacementSpectrum(), f, x)
    template.header.frame_id = 'bench'

    # Warm up: the first spectrum on the grid computes the transfer (and makes sure both sides are matched).
    seq = 0

    def publish(k: int) -> None:
        template.header.stamp = Time(sec=k, nanosec=0)
        pub.publish(template)

    while not received:
        seq += 1
        publish(seq)
        end = time.monotonic() + 1.0
        while time.monotonic() < end and not received:
            client.executor.spin_once(timeout_sec=0.05)
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        client.executor.spin_once(timeout_sec=0.05)

    rows = []
    lost_before = node_lost()
    for rate in rates:
        received.clear()
        first = seq + 1
        count = int(rate * seconds)
        sent_at: list[float] = []

        def producer(first: int = first, count: int = count, rate: float = rate, sent_at: list = sent_at) -> None:
            t0 = time.perf_counter()
            for i in range(count):
                target = t0 + i / rate
                delay = target - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                publish(first + i)
                sent_at.append(time.perf_counter())

        thread = threading.Thread(target=producer)
        thread.start()
        while thread.is_alive():
            client.executor.spin_once(timeout_sec=0.01)
        thread.join()
        seq = first + count - 1
        drain_end = time.monotonic() + 3.0
        while time.monotonic() < drain_end and len(received) < count:
            client.executor.spin_once(timeout_sec=0.01)
        client.executor.spin_once(timeout_sec=0.05)
        stamps = [s for s, _ in received]
        in_order = stamps == list(range(first, first + len(stamps)))
        lost = count - len(stamps)
        send_rate = (count - 1) / (sent_at[-1] - sent_at[0]) if count > 1 else float('nan')
        recv_rate = ((len(received) - 1) / (received[-1][1] - received[0][1])) if len(received) > 1 else 0.0
        lag_ms = (received[-1][1] - sent_at[-1]) * 1e3 if received else float('nan')
        lost_now = node_lost()
        counted, lost_before = lost_now - lost_before, lost_now
        rows.append({'target_per_s': rate, 'sent': count, 'received': len(stamps), 'lost': lost,
                     'node_counted_lost': counted, 'in_order': in_order, 'sent_per_s': send_rate,
                     'received_per_s': recv_rate,
                     'last_answer_after_last_send_ms': lag_ms, 'node_rss_mb': rss_mb(node_pid)})
        # Sustained means: nothing lost, and the node keeps pace with the publisher (a backlog would grow).
        if lost or not in_order or recv_rate < 0.95 * send_rate or send_rate < 0.95 * rate:
            break
    return rows


def floor_ratio_main(args: argparse.Namespace) -> int:
    """Run only :func:`bench_floor_ratio` (``--floor-ratio``)."""
    from ratio import write_json

    sizes = tuple(args.floor_ratio) or FLOOR_RATIO_SIZES
    load_before = os.getloadavg()[0]
    with contextlib.ExitStack() as stack:
        domain = reserve_domain(stack)
        log = Path(tempfile.mkstemp(prefix='tyre_wave_bench_node_', suffix='.log')[1])
        proc = start_node(log)
        client = Client()
        try:
            surrogate_s = wait_for_surrogate(client, 60.0)
            comparisons = bench_floor_ratio(client, args.quantity or 'hub_force_per_displacement', sizes,
                                            args.pairs, args.calls)
        finally:
            client.close()
            stop(proc)
        log.unlink(missing_ok=True)
    print(f'\ntyre_wave_node against a minimal server: {platform.node()}, {os.cpu_count()} cores, ROS_DOMAIN_ID '
          f'{domain} (LOCALHOST); surrogate ready after {surrogate_s}; 1-minute load average before / after: '
          f'{load_before:.2f} / {os.getloadavg()[0]:.2f}')
    write_json(comparisons, args.json)
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true', help='fewer calls and shorter runs')
    parser.add_argument('--quantity', default=None, help='service quantity (default: hub_force_per_displacement '
                                                         'if registered, else the first name)')
    parser.add_argument('--seconds', type=float, default=None, help='seconds per throughput rate (default 4)')
    parser.add_argument('--json', metavar='FILE', help='also write the results as JSON')
    parser.add_argument('--service-only', action='store_true',
                        help='only the 1024-frequency service series (300 new and 300 repeated grids)')
    parser.add_argument('--floor-ratio', type=int, nargs='*', metavar='N',
                        help='only the ratios to a minimal server of the same .srv at N frequencies (default '
                             f'{" ".join(map(str, FLOOR_RATIO_SIZES))}): rounds of --calls calls alternate node '
                             '(new grid) and floor')
    parser.add_argument('--pairs', type=int, default=7, help='alternating round pairs of --floor-ratio (default 7)')
    parser.add_argument('--calls', type=int, default=20, help='calls per round of --floor-ratio (default 20)')
    args = parser.parse_args()
    if args.floor_ratio is not None:
        return floor_ratio_main(args)

    load_before = os.getloadavg()[0]
    with contextlib.ExitStack() as stack:
        domain = reserve_domain(stack)
        from tyre_wave_ros.model import quantities

        names = quantities.names()
        quantity = args.quantity or ('hub_force_per_displacement' if 'hub_force_per_displacement' in names
                                     else names[0])
        log = Path(tempfile.mkstemp(prefix='tyre_wave_bench_node_', suffix='.log')[1])
        proc = start_node(log)
        client = Client()
        try:
            warm = 50 if args.quick else 300
            cold = {16: 10, 1024: 10, 8192: 3} if args.quick else {16: 300, 1024: 300, 8192: 30}
            surrogate_s = wait_for_surrogate(client, 60.0)
            service = bench_service(client, quantity, warm, cold, (1024,) if args.service_only else SIZES)
            rates = [250.0, 500.0, 750.0, 1000.0, 1250.0, 1500.0, 2000.0, 3000.0]
            seconds = args.seconds or (2.0 if args.quick else 4.0)
            throughput = [] if args.service_only else bench_throughput(client, proc.pid, rates, seconds)
        finally:
            client.close()
            stop(proc)
        log.unlink(missing_ok=True)

    print(f'tyre_wave_node benchmark: {platform.node()}, {os.cpu_count()} cores, Python {platform.python_version()}, '
          f'ROS_DOMAIN_ID {domain} (LOCALHOST), quantity {quantity}')
    print(f'1-minute load average before / after: {load_before:.2f} / {os.getloadavg()[0]:.2f} '
          '(other processes on the machine skew the numbers)')
    print('surrogate ready after ' + (f'{surrogate_s:.1f} s (the service series start then)' if surrogate_s is not None
                                      else 'no answer within 60 s (series measured without it)'))
    print('\nservice get_dynamic_stiffness round trip (warm: same grid again, from the cache; cold: new grid; '
          'interleaved)')
    print(f'{"frequencies":>11} {"mode":>5} {"calls":>6} {"p50 ms":>9} {"p99 ms":>9} {"max ms":>9}')
    for r in service:
        print(f'{r["frequencies"]:>11} {r["mode"]:>5} {r["calls"]:>6} {r["p50_ms"]:>9.2f} {r["p99_ms"]:>9.2f} '
              f'{r["max_ms"]:>9.2f}')
    best = 0.0
    if not args.service_only:
        print(f'\nspectra, {BINS} bins, one grid, {seconds:g} s per rate (reliable, depth 1000)')
        print(f'{"target/s":>9} {"sent":>6} {"recv":>6} {"lost":>5} {"counted":>7} {"order":>6} {"sent/s":>8} '
              f'{"recv/s":>8} {"lag ms":>8} {"node RSS MB":>11}')
        for r in throughput:
            print(f'{r["target_per_s"]:>9.0f} {r["sent"]:>6} {r["received"]:>6} {r["lost"]:>5} '
                  f'{r["node_counted_lost"]:>7} {"ok" if r["in_order"] else "BAD":>6} {r["sent_per_s"]:>8.1f} '
                  f'{r["received_per_s"]:>8.1f} '
                  f'{r["last_answer_after_last_send_ms"]:>8.1f} {r["node_rss_mb"]:>11.1f}')
        sustained = [r for r in throughput if not r['lost'] and r['in_order'] and
                     r['received_per_s'] >= 0.95 * r['sent_per_s'] and r['sent_per_s'] >= 0.95 * r['target_per_s']]
        best = max((r['received_per_s'] for r in sustained), default=0.0)
        counted = all(r['lost'] == r['node_counted_lost'] for r in throughput)
        print(f'\nhighest sustained lossless rate: {best:.0f} spectra/s; every loss counted by the node: '
              f'{"yes" if counted else "NO"}')
    svc = {(r['frequencies'], r['mode']): r for r in service}
    cold, warm = svc[1024, 'cold'], svc[1024, 'warm']
    print(f'1024 frequencies: repeated grid p50 {warm["p50_ms"]:.2f} ms, p99 {warm["p99_ms"]:.2f} ms; new grid '
          f'p50 {cold["p50_ms"]:.2f} ms, p99 {cold["p99_ms"]:.2f} ms: {cold["p50_ms"] / warm["p50_ms"]:.2f} x the '
          'repeated grid (p50)')
    if args.json:
        Path(args.json).write_text(json.dumps({'quantity': quantity, 'service': service, 'throughput': throughput,
                                               'sustained_per_s': best}, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
