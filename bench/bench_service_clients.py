"""Benchmark of ``get_dynamic_stiffness`` with 1, 5 and 20 concurrent client processes (not a test): p50/p99.

The subject is the real ``tyre_wave_node`` (a subprocess with its default
``service_queue_depth``); the floor is a minimal rclpy server of the same
``GetDynamicStiffness`` in a process of its own that returns a stored
answer (the node's answer to the same request, computed once by the library),
with the same service QoS: what rclpy and DDS cost for a call, and no more.
Both run side by side in one ROS domain of their own (LOCALHOST discovery);
the clients are ``--clients`` long-lived processes of this script (each its
own context and participant, a client with the node's service QoS), started
once.  For each number of concurrent clients (1, 5, 20), rounds alternate
node, floor, node, floor ...: in a round that many clients each make
``--calls`` calls in turn (an answer, then the next call), all starting
together, and every round-trip time is kept.  Per number of clients the
script prints p50 and p99 of both sides over all their rounds and the median
over the pairs of rounds of node / floor, for p50 and for p99, with the
calls that got no answer (``--timeout``) and the node's ``requests_lost``.

Usage: ``.venv/bin/python bench/bench_service_clients.py [--pairs 5] [--calls 20] [--clients 1 5 20]
[--json FILE]``; quickest: ``--pairs 5 --calls 5 --clients 1 5``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_node import CONFIG, Client, start_node  # noqa: E402
from ros_env import reserve_domain, spin_until_stopped, stop  # noqa: E402

QUANTITY = 'hub_force_per_displacement'
FREQUENCIES_HZ = np.geomspace(10.0, 2000.0, 64).tolist()
NODE_SERVICE = '/get_dynamic_stiffness'
FLOOR_SERVICE = '/floor/get_dynamic_stiffness'


def _request():
    from tyre_wave_interfaces.srv import GetDynamicStiffness

    return GetDynamicStiffness.Request(quantity=QUANTITY, frequencies_hz=FREQUENCIES_HZ)


def floor_main(frequencies: int | None = None) -> int:
    """Run the floor: a minimal server returning the stored answer of the node to :data:`FREQUENCIES_HZ`.

    ``frequencies``: store the answer to that many frequencies, 10 Hz-2 kHz geometric, instead (bench_node.py).
    """
    import rclpy
    from rclpy.node import Node

    from tyre_wave_interfaces.srv import GetDynamicStiffness
    from tyre_wave_ros.model import quantities
    from tyre_wave_ros.model.parameters import load_tyre_yaml
    from tyre_wave_ros.ros.conversions import fill_complex, to_field
    from tyre_wave_ros.ros.qos import service_qos
    from tyre_wave_ros.ros.settings import SERVICE_QUEUE_DEPTH

    grid = np.asarray(FREQUENCIES_HZ if frequencies is None else np.geomspace(10.0, 2000.0, frequencies))
    values, unit = quantities.evaluate(QUANTITY, load_tyre_yaml(CONFIG), grid)
    stored = GetDynamicStiffness.Response(success=True, unit=unit, frequencies_hz=to_field(grid))
    fill_complex(stored.value, values)

    def answer(request, response):
        return stored

    rclpy.init()
    node = Node('floor_server', start_parameter_services=False)
    node.create_service(GetDynamicStiffness, FLOOR_SERVICE, answer, qos_profile=service_qos(SERVICE_QUEUE_DEPTH))
    print('ready', flush=True)
    return spin_until_stopped(node)


def client_main(timeout_s: float) -> int:
    """Run a client process: for each stdin line ``SERVICE CALLS``, make the calls in turn; print one JSON line."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from tyre_wave_interfaces.srv import GetDynamicStiffness
    from tyre_wave_ros.ros.qos import service_qos
    from tyre_wave_ros.ros.settings import SERVICE_QUEUE_DEPTH

    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    node = Node(f'bench_client_{os.getpid()}', context=context, start_parameter_services=False)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    # Fast DDS hands every client every answer: a deep history keeps this client's own (docs/node.md).
    clients = {name: node.create_client(GetDynamicStiffness, name, qos_profile=service_qos(SERVICE_QUEUE_DEPTH))
               for name in (NODE_SERVICE, FLOOR_SERVICE)}
    for client in clients.values():
        if not client.wait_for_service(timeout_sec=60.0):
            print(json.dumps({'error': f'no {client.srv_name}'}), flush=True)
            return 1
    time.sleep(1.0)                   # the servers' writers match this client's readers a moment later
    print('ready', flush=True)
    request = _request()
    for line in sys.stdin:
        name, calls = line.split()
        client = clients[name]
        latencies, unanswered = [], 0
        for _ in range(int(calls)):
            t0 = time.perf_counter()
            future = client.call_async(request)
            # spin_once, not spin_until_future_complete: in rclpy 7.1 the latter slows down with every call served
            while not future.done() and time.perf_counter() - t0 < timeout_s:
                executor.spin_once(timeout_sec=0.05)
            if future.done() and future.result().success:
                latencies.append(time.perf_counter() - t0)
            else:
                unanswered += 1
                client.remove_pending_request(future)
        print(json.dumps({'latencies_s': latencies, 'unanswered': unanswered}), flush=True)
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    return 0


def _round(procs: list[subprocess.Popen], service: str, calls: int) -> tuple[list[float], int]:
    for proc in procs:                    # all start together: the lines go out before any answer is read
        proc.stdin.write(f'{service} {calls}\n')
        proc.stdin.flush()
    latencies: list[float] = []
    unanswered = 0
    for proc in procs:
        result = json.loads(proc.stdout.readline())
        latencies += result['latencies_s']
        unanswered += result['unanswered']
    return latencies, unanswered


def _pct_ms(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values) * 1e3, q)) if values else float('nan')


def node_requests(client: Client) -> dict[str, int]:
    """Return the node's ``requests`` and ``requests_lost`` from its next /diagnostics message."""
    from diagnostic_msgs.msg import DiagnosticArray

    found: dict[str, int] = {}

    def on_diagnostics(msg) -> None:
        for status in msg.status:
            if status.name.startswith('/tyre_wave_node:'):
                values = {kv.key: kv.value for kv in status.values}
                found.update(requests=int(values['requests']), requests_lost=int(values['requests_lost']))

    sub = client.node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    deadline = time.monotonic() + 10.0
    try:
        while not found and time.monotonic() < deadline:
            client.executor.spin_once(timeout_sec=0.1)
    finally:
        client.node.destroy_subscription(sub)
    return found


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--pairs', type=int, default=5, help='alternating node/floor round pairs per client count '
                                                             '(default 5, at least 5)')
    parser.add_argument('--calls', type=int, default=20, help='calls per client per round (default 20)')
    parser.add_argument('--clients', type=int, nargs='+', default=[1, 5, 20],
                        help='numbers of concurrent clients (default 1 5 20)')
    parser.add_argument('--timeout', type=float, default=10.0, help='seconds a call may take (default 10)')
    parser.add_argument('--json', metavar='FILE', help='also write the results as JSON')
    parser.add_argument('--role', choices=('client', 'floor'), help=argparse.SUPPRESS)
    parser.add_argument('--floor-frequencies', type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role == 'client':
        return client_main(args.timeout)
    if args.role == 'floor':
        return floor_main(args.floor_frequencies)
    if args.pairs < 5:
        parser.error('--pairs must be at least 5: a median of fewer pairs says little on a shared machine')

    load_before = os.getloadavg()[0]
    rows = []
    with contextlib.ExitStack() as stack:
        domain = reserve_domain(stack)
        log = Path(tempfile.mkstemp(prefix='tyre_wave_bench_clients_', suffix='.log')[1])
        node = start_node(log)
        floor = subprocess.Popen([sys.executable, __file__, '--role', 'floor'], stdout=subprocess.PIPE, text=True)
        assert floor.stdout is not None and floor.stdout.readline().strip() == 'ready'
        procs = [subprocess.Popen([sys.executable, __file__, '--role', 'client', '--timeout', str(args.timeout)],
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1)
                 for _ in range(max(args.clients))]
        client = Client()
        try:
            for proc in procs:
                line = proc.stdout.readline()
                if line.strip() != 'ready':
                    raise SystemExit(f'bench: a client did not start: {line}')
            _round(procs, NODE_SERVICE, 2)                                  # the node caches the grid
            before = node_requests(client)
            for n in args.clients:
                sides: dict[str, dict] = {s: {'latencies_s': [], 'p50': [], 'p99': [], 'unanswered': 0}
                                          for s in ('node', 'floor')}
                _round(procs[:n], NODE_SERVICE, 1)                          # untimed warm-up pair
                _round(procs[:n], FLOOR_SERVICE, 1)
                for _ in range(args.pairs):
                    for side, service in (('node', NODE_SERVICE), ('floor', FLOOR_SERVICE)):
                        latencies, unanswered = _round(procs[:n], service, args.calls)
                        s = sides[side]
                        s['latencies_s'] += latencies
                        s['p50'].append(_pct_ms(latencies, 50))
                        s['p99'].append(_pct_ms(latencies, 99))
                        s['unanswered'] += unanswered
                row = {'clients': n, 'calls_per_side': n * args.calls * args.pairs}
                for side, s in sides.items():
                    row[f'{side}_p50_ms'] = _pct_ms(s['latencies_s'], 50)
                    row[f'{side}_p99_ms'] = _pct_ms(s['latencies_s'], 99)
                    row[f'{side}_unanswered'] = s['unanswered']
                row['p50_ratio_median'] = statistics.median(a / b for a, b in zip(sides['node']['p50'],
                                                                                  sides['floor']['p50'], strict=True))
                row['p99_ratio_median'] = statistics.median(a / b for a, b in zip(sides['node']['p99'],
                                                                                  sides['floor']['p99'], strict=True))
                rows.append(row)
                print(f'{n:>2} clients: node p50 {row["node_p50_ms"]:.2f} ms p99 {row["node_p99_ms"]:.2f} ms, floor '
                      f'p50 {row["floor_p50_ms"]:.2f} ms p99 {row["floor_p99_ms"]:.2f} ms; node / floor = '
                      f'{row["p50_ratio_median"]:.2f}x (p50), {row["p99_ratio_median"]:.2f}x (p99), median of '
                      f'{args.pairs} alternating pairs; unanswered {row["node_unanswered"]} / '
                      f'{row["floor_unanswered"]}', flush=True)
            after = node_requests(client)
        finally:
            client.close()
            for proc in procs:
                proc.stdin.close()
            for proc in procs:
                try:
                    proc.wait(10)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
            for proc in (node, floor):
                stop(proc)
        log.unlink(missing_ok=True)
    expected = sum(r['clients'] * (args.calls * args.pairs + 1) for r in rows)   # timed and warm-up node rounds
    taken = after.get('requests', 0) - before.get('requests', 0)
    print(f'\ntyre_wave_node service with concurrent clients: {platform.node()}, {os.cpu_count()} cores, Python '
          f'{platform.python_version()}, ROS_DOMAIN_ID {domain} (LOCALHOST), {QUANTITY} at {len(FREQUENCIES_HZ)} '
          f'frequencies (a repeated grid: the node answers from its cache), params {CONFIG.name}')
    print(f'1-minute load average before / after: {load_before:.2f} / {os.getloadavg()[0]:.2f}')
    print(f'node: {taken} requests taken of {expected} sent to it in the timed and warm-up rounds, '
          f'requests_lost {after.get("requests_lost", 0) - before.get("requests_lost", 0)}')
    if args.json:
        Path(args.json).write_text(json.dumps({'rows': rows, 'requests_taken': taken, 'requests_sent': expected,
                                               'requests_lost': after.get('requests_lost', 0)
                                               - before.get('requests_lost', 0)}, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
