"""Soak benchmark of the real ``tyre_wave_node`` (not a test): RSS, latency p50/p99 per minute and losses.

A long stream of spectra with service calls and parameter flips.

Against the node executable in a subprocess (a ROS domain of its own, LOCALHOST
discovery, like ``bench_node.py``):

* ``--count`` displacement spectra (default 100 000, 1024 bins on one grid) are
  published at ``--rate`` per second (default 400) from a thread; each answer's
  latency is the time from its publication to its arrival here;
* ten times a second a ``get_dynamic_stiffness`` call, alternating a repeated
  grid (warm) and a new 64-frequency grid (cold), with its round-trip time;
* every ``--flip-s`` seconds (default 5) a ``SetParameters`` call flips
  ``pressure_pa`` between 2.0e5 and 2.1e5 Pa, which empties the node's caches
  (the next spectrum recomputes its transfer function);
* ``--clients`` (default 20) concurrent service clients, each a process of
  its own (this script), calling ``get_dynamic_stiffness`` in turn with a
  random pause of up to ``2 / --client-rate`` seconds after each answer, on
  a repeated 64-frequency grid; they report their round trips every few
  seconds;
* once a minute (``--report-s``), and at the end: spectra sent, answered and lost as seen
  here, the node's own loss count (``spectra_lost`` on /diagnostics), the
  node's resident memory, and latency p50/p99 of spectra and service calls
  (this process's calls and the clients');
* at the end, the service's accounting: every request sent (here and by the
  clients) either taken by the node (``requests``) or counted lost
  (``requests_lost``).

Bounded in count (``--count``) and time (``--max-s``: the spectra stop there);
loopback only (a ROS domain of its own, LOCALHOST discovery).

Usage: ``.venv/bin/python bench/bench_soak.py [--count N] [--rate R] [--clients N] [--max-s S] [--json FILE]``.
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

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_node import CONFIG, Client, rss_mb, start_node  # noqa: E402
from ros_env import reserve_domain, stop  # noqa: E402

BINS = 1024
#: Seconds between two reports of a client process.
CLIENT_REPORT_S = 5.0
CLIENT_GRID_HZ = np.geomspace(5.0, 2000.0, 64).tolist()


def client_main(rate_per_s: float, seed: int) -> int:
    """Run a soak client: after a ``go`` line on stdin, call the node in turn until stdin closes; report as JSON."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from tyre_wave_interfaces.srv import GetDynamicStiffness
    from tyre_wave_ros.ros.qos import service_qos
    from tyre_wave_ros.ros.settings import SERVICE_QUEUE_DEPTH

    stop = threading.Event()
    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    node = Node(f'soak_client_{os.getpid()}', context=context, start_parameter_services=False)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    # Fast DDS hands every client every answer: a deep history keeps this client's own (docs/node.md).
    client = node.create_client(GetDynamicStiffness, '/get_dynamic_stiffness',
                                qos_profile=service_qos(SERVICE_QUEUE_DEPTH))
    if not client.wait_for_service(timeout_sec=60.0):
        print(json.dumps({'error': 'no /get_dynamic_stiffness within 60 s'}), flush=True)
        return 1
    time.sleep(1.0)                       # the node's answer writer matches this client's reader a moment later
    print('ready', flush=True)
    sys.stdin.readline()                  # go
    threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()
    rng = np.random.default_rng(seed)
    request = GetDynamicStiffness.Request(quantity='hub_force_per_displacement', frequencies_hz=CLIENT_GRID_HZ)
    report = {'sent': 0, 'answered': 0, 'failed': 0, 'unanswered': 0, 'latencies_s': []}
    reported = time.monotonic()
    while not stop.is_set():
        t0 = time.perf_counter()
        future = client.call_async(request)
        report['sent'] += 1
        while not future.done() and time.perf_counter() - t0 < 10.0:
            executor.spin_once(timeout_sec=0.05)
        if future.done():
            report['answered'] += 1
            report['failed'] += not future.result().success
            report['latencies_s'].append(time.perf_counter() - t0)
        else:
            report['unanswered'] += 1
            client.remove_pending_request(future)
        stop.wait(rng.uniform(0.0, 2.0 / rate_per_s))
        if time.monotonic() - reported >= CLIENT_REPORT_S or stop.is_set():
            print(json.dumps(report), flush=True)
            report = {'sent': 0, 'answered': 0, 'failed': 0, 'unanswered': 0, 'latencies_s': []}
            reported = time.monotonic()
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    return 0


class ClientLoad:
    """``count`` soak client processes and what they report (collected by one reader thread each)."""

    def __init__(self, count: int, rate_per_s: float) -> None:
        self.procs = [subprocess.Popen([sys.executable, __file__, '--role', 'client', '--client-rate',
                                        str(rate_per_s), '--seed', str(k)], stdin=subprocess.PIPE,
                                       stdout=subprocess.PIPE, text=True) for k in range(count)]
        self.reports: list[dict] = []
        self._lock = threading.Lock()
        for proc in self.procs:
            line = proc.stdout.readline()
            if line.strip() != 'ready':
                raise SystemExit(f'bench: a client did not start: {line}')
        self._threads = [threading.Thread(target=self._read, args=(p,), daemon=True) for p in self.procs]
        for t in self._threads:
            t.start()

    def _read(self, proc: subprocess.Popen) -> None:
        for line in proc.stdout:
            with self._lock:
                self.reports.append(json.loads(line))

    def go(self) -> None:
        """Let the clients start calling."""
        for proc in self.procs:
            proc.stdin.write('go\n')
            proc.stdin.flush()

    def take(self) -> list[dict]:
        """Return the reports since the last call."""
        with self._lock:
            out, self.reports = self.reports, []
        return out

    def stop(self) -> None:
        """Close the clients' stdin (they send their last report and exit) and wait for them."""
        for proc in self.procs:
            with contextlib.suppress(OSError):
                proc.stdin.close()
        for proc, thread in zip(self.procs, self._threads, strict=True):
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            thread.join(5)


def percentiles_ms(values: list[float]) -> tuple[float, float]:
    """Return (p50, p99) of ``values`` (seconds) in milliseconds, NaN if empty."""
    if not values:
        return float('nan'), float('nan')
    p50, p99 = np.percentile(np.asarray(values) * 1e3, [50, 99])
    return float(p50), float(p99)


def cpu_s(pid: int) -> float:
    """Return the CPU time (user + system) of process ``pid`` so far, in s."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def soak(client: Client, node_pid: int, count: int, rate: float, flip_s: float, load: ClientLoad | None = None,
         max_s: float = float('inf'), report_s: float = 60.0) -> dict:
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    from tyre_wave_interfaces.msg import DisplacementSpectrum, HubForceSpectrum
    from tyre_wave_interfaces.srv import GetDynamicStiffness
    from tyre_wave_ros.ros.conversions import fill_displacement
    from tyre_wave_ros.ros.qos import service_qos, spectrum_qos
    from tyre_wave_ros.ros.settings import SERVICE_QUEUE_DEPTH

    node, executor = client.node, client.executor
    qos = spectrum_qos(1000)
    sent_at = np.full(count + 1, np.nan)
    latencies: list[float] = []
    answered = np.zeros(count + 1, dtype=bool)

    def on_answer(msg) -> None:
        k = msg.header.stamp.sec
        if 0 < k <= count and not answered[k]:
            answered[k] = True
            latencies.append(time.perf_counter() - sent_at[k])

    diagnostics: dict[str, str] = {}
    client_totals = {'sent': 0, 'answered': 0, 'failed': 0, 'unanswered': 0}
    client_latencies: list[float] = []

    def on_diagnostics(msg) -> None:
        for status in msg.status:
            if status.name.startswith('/tyre_wave_node:'):
                diagnostics.update({kv.key: kv.value for kv in status.values})

    pub = node.create_publisher(DisplacementSpectrum, '/contact_patch/displacement_spectrum', qos)
    node.create_subscription(HubForceSpectrum, '/hub/force_spectrum', on_answer, qos)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    # Fast DDS hands every client every answer: a deep history keeps this client's own among the clients'.
    service = node.create_client(GetDynamicStiffness, '/get_dynamic_stiffness',
                                 qos_profile=service_qos(SERVICE_QUEUE_DEPTH))
    params = node.create_client(SetParameters, '/tyre_wave_node/set_parameters')
    deadline = time.monotonic() + 30.0
    while not (pub.get_subscription_count() and node.count_publishers('/hub/force_spectrum')
               and service.service_is_ready() and params.service_is_ready() and diagnostics):
        if time.monotonic() > deadline:
            raise SystemExit('bench: the node is not matched within 30 s')
        executor.spin_once(timeout_sec=0.05)

    f = np.linspace(1.0, 1024.0, BINS)
    template = fill_displacement(DisplacementSpectrum(), f, 1e-4 * np.exp(-1j * f / 300.0))
    template.header.frame_id = 'soak'
    # The stamp 0 message warms the cache; the soak numbers messages 1..count in the stamp's seconds.
    template.header.stamp = Time(sec=0, nanosec=0)
    pub.publish(template)
    executor.spin_once(timeout_sec=0.5)
    lost_at_start = int(diagnostics.get('spectra_lost', 0))
    requests_at_start = int(diagnostics.get('requests', 0)), int(diagnostics.get('requests_lost', 0))
    if load is not None:
        load.go()

    def producer() -> None:
        t0 = time.perf_counter()
        for k in range(1, count + 1):
            if time.perf_counter() - t0 > max_s:
                return                                  # the time bound: the rest is not sent
            delay = t0 + k / rate - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            template.header.stamp = Time(sec=k, nanosec=0)
            sent_at[k] = time.perf_counter()
            pub.publish(template)

    rng = np.random.default_rng(3)
    warm_grid = np.geomspace(5.0, 2000.0, 64).tolist()
    service_times: list[float] = []
    service_failures = 0
    pending: tuple | None = None
    pressures = (2.0e5, 2.1e5)
    flips = flip_failures = 0
    flip_pending = None
    minutes: list[dict] = []
    minute_start = time.perf_counter()
    cpu_mark = [cpu_s(node_pid)]
    mark = {'latencies': 0, 'service': 0}

    def report(final: bool = False) -> None:
        nonlocal minute_start
        lat = latencies[mark['latencies']:]
        svc = service_times[mark['service']:]
        mark['latencies'], mark['service'] = len(latencies), len(service_times)
        clients_lat: list[float] = []
        for r in (load.take() if load is not None else []):
            clients_lat += r['latencies_s']
            for key in client_totals:
                client_totals[key] += r[key]
        client_latencies.extend(clients_lat)
        sent = int(np.count_nonzero(~np.isnan(sent_at[1:])))
        row = {'minute': len(minutes) + 1, 'seconds': time.perf_counter() - minute_start, 'sent': sent,
               'answered': int(answered.sum()), 'node_counted_lost': int(diagnostics.get('spectra_lost', 0))
               - lost_at_start, 'node_rss_mb': rss_mb(node_pid), 'service_calls': len(service_times),
               'service_failures': service_failures, 'parameter_flips': flips, 'flip_failures': flip_failures}
        row['spectrum_p50_ms'], row['spectrum_p99_ms'] = percentiles_ms(lat)
        row['service_p50_ms'], row['service_p99_ms'] = percentiles_ms(svc)
        row['client_p50_ms'], row['client_p99_ms'] = percentiles_ms(clients_lat)
        row.update({f'client_{k}': v for k, v in client_totals.items()})
        cpu_now = cpu_s(node_pid)
        row['node_cpu_share'] = (cpu_now - cpu_mark[0]) / max(row['seconds'], 1e-9)   # of one core
        cpu_mark[0] = cpu_now
        row['final'] = final
        minutes.append(row)
        print(f'{row["minute"]:>3} {row["sent"]:>7} {row["answered"]:>7} {row["node_counted_lost"]:>5} '
              f'{row["spectrum_p50_ms"]:>8.2f} {row["spectrum_p99_ms"]:>8.2f} {row["service_p50_ms"]:>8.2f} '
              f'{row["service_p99_ms"]:>8.2f} {row["service_calls"]:>6} {row["parameter_flips"]:>5} '
              f'{row["node_rss_mb"]:>8.1f} {row["client_p50_ms"]:>8.2f} {row["client_p99_ms"]:>8.2f} '
              f'{row["client_sent"]:>7} {row["client_unanswered"]:>5} {row["node_cpu_share"]:>6.2f}', flush=True)
        minute_start = time.perf_counter()

    print(f'{"min":>3} {"sent":>7} {"answered":>7} {"lost":>5} {"spec p50":>8} {"spec p99":>8} {"svc p50":>8} '
          f'{"svc p99":>8} {"calls":>6} {"flips":>5} {"RSS MB":>8} {"cli p50":>8} {"cli p99":>8} {"cli sent":>7} '
          f'{"unans":>5} {"node CPU":>6}  (ms; cumulative counts; CPU: cores used by the node)', flush=True)
    thread = threading.Thread(target=producer, daemon=True)
    t_start = time.perf_counter()
    thread.start()
    next_call = next_flip = time.perf_counter()
    next_flip += flip_s
    cold = False
    while thread.is_alive() or (not answered[1:].all() and time.perf_counter() - sent_at[count] < 10.0):
        executor.spin_once(timeout_sec=0.005)
        now = time.perf_counter()
        if pending is None and now >= next_call and thread.is_alive():
            grid = np.sort(rng.uniform(5.0, 2000.0, 64)).tolist() if cold else warm_grid
            cold = not cold
            pending = (service.call_async(GetDynamicStiffness.Request(frequencies_hz=grid,
                                                                      quantity='hub_force_per_displacement')), now)
            next_call = now + 0.1
        if pending is not None and pending[0].done():
            if pending[0].result().success:
                service_times.append(time.perf_counter() - pending[1])
            else:
                service_failures += 1
            pending = None
        if flip_pending is None and now >= next_flip and thread.is_alive():
            value = pressures[flips % 2 == 0]
            flip_pending = params.call_async(SetParameters.Request(
                parameters=[Parameter('pressure_pa', value=value).to_parameter_msg()]))
            next_flip = now + flip_s
        if flip_pending is not None and flip_pending.done():
            flips += 1
            flip_failures += not flip_pending.result().results[0].successful
            flip_pending = None
        if now - minute_start >= report_s:
            report()
    if pending is not None:                            # this process's last call: its answer or none
        end = time.monotonic() + 10.0
        while not pending[0].done() and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        if pending[0].done() and pending[0].result().success:
            service_times.append(time.perf_counter() - pending[1])
        else:
            service_failures += 1
    if load is not None:
        load.stop()
    end = time.monotonic() + 2.5                       # one more /diagnostics message
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    report(final=True)
    total_s = time.perf_counter() - t_start
    p50, p99 = percentiles_ms(latencies)
    s50, s99 = percentiles_ms(service_times)
    c50, c99 = percentiles_ms(client_latencies)
    sent_requests = len(service_times) + service_failures + client_totals['sent']
    taken = int(diagnostics.get('requests', 0)) - requests_at_start[0]
    requests_lost = int(diagnostics.get('requests_lost', 0)) - requests_at_start[1]
    sent_spectra = int(np.count_nonzero(~np.isnan(sent_at[1:])))
    return {'count': count, 'sent': sent_spectra, 'rate_per_s': rate, 'seconds': total_s,
            'answered': int(answered.sum()), 'lost_seen_here': sent_spectra - int(answered.sum()),
            'node_counted_lost': minutes[-1]['node_counted_lost'],
            'clients': len(load.procs) if load is not None else 0, 'client_calls': client_totals['sent'],
            'client_unanswered': client_totals['unanswered'], 'client_failed': client_totals['failed'],
            'client_p50_ms': c50, 'client_p99_ms': c99, 'requests_sent': sent_requests, 'requests_taken': taken,
            'requests_lost': requests_lost,
            'spectrum_p50_ms': p50, 'spectrum_p99_ms': p99, 'service_calls': len(service_times),
            'service_failures': service_failures, 'service_p50_ms': s50, 'service_p99_ms': s99,
            'parameter_flips': flips, 'flip_failures': flip_failures,
            'rss_first_mb': minutes[0]['node_rss_mb'], 'rss_last_mb': minutes[-1]['node_rss_mb'],
            'minutes': minutes}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--count', type=int, default=100_000, help='spectra to send (default 100000)')
    parser.add_argument('--rate', type=float, default=400.0, help='spectra per second (default 400)')
    parser.add_argument('--flip-s', type=float, default=5.0, help='seconds between parameter flips (default 5)')
    parser.add_argument('--clients', type=int, default=20,
                        help='concurrent service client processes (default 20; 0: none)')
    parser.add_argument('--client-rate', type=float, default=5.0,
                        help='calls per second of each client, on average (default 5)')
    parser.add_argument('--max-s', type=float, default=None,
                        help='stop sending spectra after this many seconds (default: 1.5 x count / rate + 60)')
    parser.add_argument('--report-s', type=float, default=60.0,
                        help='seconds between two report rows (default 60: one a minute)')
    parser.add_argument('--json', metavar='FILE', help='also write the results as JSON')
    parser.add_argument('--role', choices=('client',), help=argparse.SUPPRESS)
    parser.add_argument('--seed', type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role == 'client':
        return client_main(args.client_rate, args.seed)
    if not 0 <= args.clients <= 100:
        parser.error('--clients must be from 0 to 100')
    max_s = args.max_s if args.max_s is not None else 1.5 * args.count / args.rate + 60.0
    load_before = os.getloadavg()[0]
    with contextlib.ExitStack() as stack:
        domain = reserve_domain(stack)
        log = Path(tempfile.mkstemp(prefix='tyre_wave_bench_soak_', suffix='.log')[1])
        proc = start_node(log)
        client = Client()
        print(f'tyre_wave_node soak: {platform.node()}, {os.cpu_count()} cores, Python {platform.python_version()}, '
              f'ROS_DOMAIN_ID {domain} (LOCALHOST), {args.count} spectra of {BINS} bins at {args.rate:g}/s, '
              f'{args.clients} service clients at {args.client_rate:g} calls/s each, params {CONFIG.name}',
              flush=True)
        load = None
        try:
            load = ClientLoad(args.clients, args.client_rate) if args.clients else None
            result = soak(client, proc.pid, args.count, args.rate, args.flip_s, load, max_s, args.report_s)
        finally:
            if load is not None:
                load.stop()
            client.close()
            stop(proc)
        log.unlink(missing_ok=True)
    r = result
    print(f'\n1-minute load average before / after: {load_before:.2f} / {os.getloadavg()[0]:.2f}')
    print(f'{r["sent"]} of {r["count"]} spectra sent in {r["seconds"]:.0f} s: {r["answered"]} answered, '
          f'{r["lost_seen_here"]} lost (node counted {r["node_counted_lost"]}); spectrum latency p50 '
          f'{r["spectrum_p50_ms"]:.2f} ms, p99 {r["spectrum_p99_ms"]:.2f} ms')
    print(f'{r["clients"]} clients: {r["client_calls"]} calls, {r["client_unanswered"]} unanswered, '
          f'{r["client_failed"]} failed; p50 {r["client_p50_ms"]:.2f} ms, p99 {r["client_p99_ms"]:.2f} ms')
    print(f'service accounting: {r["requests_sent"]} requests sent, {r["requests_taken"]} taken by the node, '
          f'{r["requests_lost"]} counted lost: '
          + ('every request accounted for' if r['requests_sent'] == r['requests_taken'] + r['requests_lost']
             else f'{r["requests_sent"] - r["requests_taken"] - r["requests_lost"]} UNACCOUNTED'))
    print(f'{r["service_calls"]} service calls ({r["service_failures"]} failed): p50 {r["service_p50_ms"]:.2f} ms, '
          f'p99 {r["service_p99_ms"]:.2f} ms; {r["parameter_flips"]} parameter flips '
          f'({r["flip_failures"]} refused); node RSS {r["rss_first_mb"]:.1f} -> {r["rss_last_mb"]:.1f} MB')
    if args.json:
        Path(args.json).write_text(json.dumps(r, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
