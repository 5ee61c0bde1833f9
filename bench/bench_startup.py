"""Benchmark of ``tyre_wave_node`` start-up to service ready (not a test): the node against a minimal rclpy server.

Each run starts a fresh process and times it from just before the process is
spawned to the first answer of its ``get_dynamic_stiffness`` (a 64-frequency
request): imports, ``rclpy.init``, parameters, endpoints, discovery by the
client in this process and the first evaluation.  The subject is the real
``tyre_wave_node`` as a user starts it (``--params-file
config/default_tyre.yaml``, its default settings, the surrogate building in
the background); the floor is a minimal rclpy server of the same
``GetDynamicStiffness`` and service QoS that answers with a stored response
(read from a JSON file this script writes: no numpy, no model).  Runs
alternate node, floor, node, floor ... (:mod:`ratio`), each in a namespace of
its own (so no run meets the previous one's name) in a ROS domain of this
script (LOCALHOST discovery); the client polls for the server every few
milliseconds, sends the request once it is listed, and sends it again every
:data:`RESEND_S` until answered (a request sent before the server's answer
writer has matched this client can be lost; both sides alike).

``--node-args`` adds node arguments for one more comparison, e.g.
``--node-args '-p duplicate_check_s:=0.0'`` or ``'-p surrogate.enabled:=false'``.

Usage: ``.venv/bin/python bench/bench_startup.py [--pairs 7] [--node-args ARGS] [--json FILE]``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_node import CONFIG, REPO, Client  # noqa: E402
from ratio import add_ratio_arguments, compare, write_json  # noqa: E402
from ros_env import reserve_domain, spin_until_stopped, stop  # noqa: E402

QUANTITY = 'hub_force_per_displacement'
#: Seconds after which an unanswered first request is sent again.
RESEND_S = 0.25
#: Seconds a start-up may take before the benchmark gives up.
START_TIMEOUT_S = 60.0


def frequencies_hz() -> list[float]:
    """Return the request's 64 frequencies, 10 Hz to 2 kHz, geometric (as in bench_service_clients.py)."""
    return [10.0 * (200.0 ** (k / 63)) for k in range(64)]


def floor_main(answer_path: str) -> int:
    """Run the floor: a minimal server in the namespace of ``--ros-args`` returning the stored answer."""
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    from tyre_wave_interfaces.srv import GetDynamicStiffness

    stored_values = json.loads(Path(answer_path).read_text())
    stored = GetDynamicStiffness.Response(success=True, unit=stored_values['unit'],
                                          frequencies_hz=stored_values['frequencies_hz'])
    stored.value.real = stored_values['real']
    stored.value.imag = stored_values['imag']

    def answer(request, response):
        return stored

    rclpy.init()
    # The node's service QoS (tyre_wave_ros.ros.qos.service_qos) spelt out, without importing the package.
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=stored_values['depth'],
                     reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
    node = Node('floor_server', start_parameter_services=False)
    node.create_service(GetDynamicStiffness, 'get_dynamic_stiffness', answer, qos_profile=qos)
    return spin_until_stopped(node)


def write_answer(path: Path) -> None:
    """Store the node's answer to the request (computed once by the library) and the service depth as JSON."""
    import numpy as np

    from tyre_wave_ros.model import quantities
    from tyre_wave_ros.model.parameters import load_tyre_yaml
    from tyre_wave_ros.ros.qos import service_qos
    from tyre_wave_ros.ros.settings import SERVICE_QUEUE_DEPTH

    values, unit = quantities.evaluate(QUANTITY, load_tyre_yaml(CONFIG), np.asarray(frequencies_hz()))
    values = np.asarray(values, dtype=complex)
    depth = service_qos(SERVICE_QUEUE_DEPTH).depth
    path.write_text(json.dumps({'unit': unit, 'frequencies_hz': frequencies_hz(), 'real': values.real.tolist(),
                                'imag': values.imag.tolist(), 'depth': depth}))


class StartUp:
    """Start processes and time each from spawn to the first answer of its service."""

    def __init__(self, client: Client, log_dir: Path) -> None:
        self.client = client
        self.log_dir = log_dir
        self.runs = 0
        #: The sum of the times measured so far: ``compare``'s timer, so that stopping a process is not timed.
        self.clock_s = 0.0

    def timer(self) -> float:
        """Return :attr:`clock_s` (the timer :func:`ratio.compare` reads around each run)."""
        return self.clock_s

    def run(self, command: list[str]) -> None:
        """Time one start of ``command`` and add it to :attr:`clock_s`."""
        self.clock_s += self.time_one(command)

    def time_one(self, command: list[str]) -> float:
        """Spawn ``command`` in a fresh namespace; return the seconds to its first answer; stop it (untimed)."""
        from tyre_wave_interfaces.srv import GetDynamicStiffness
        from tyre_wave_ros.ros.qos import service_qos
        from tyre_wave_ros.ros.settings import SERVICE_QUEUE_DEPTH

        self.runs += 1
        ns = f'/startup_{os.getpid()}_{self.runs}'
        node, executor = self.client.node, self.client.executor
        cli = node.create_client(GetDynamicStiffness, f'{ns}/get_dynamic_stiffness',
                                 qos_profile=service_qos(SERVICE_QUEUE_DEPTH))
        request = GetDynamicStiffness.Request(quantity=QUANTITY, frequencies_hz=frequencies_hz())
        log = (self.log_dir / f'run_{self.runs}.log').open('wb')
        t0 = time.perf_counter()
        proc = subprocess.Popen([*command, '-r', f'__ns:={ns}'], stdout=log, stderr=subprocess.STDOUT, cwd=REPO)
        try:
            future, sent, ready_s, sends = None, 0.0, None, 0
            while True:
                now = time.perf_counter()
                if now - t0 > START_TIMEOUT_S or proc.poll() is not None:
                    raise SystemExit(f'bench: {command[0]} gave no answer (exit code {proc.poll()}); log in '
                                     f'{log.name}')
                if future is not None and future.done():
                    elapsed = time.perf_counter() - t0
                    if not future.result().success:
                        raise SystemExit(f'bench: the first call failed: {future.result().message}')
                    if os.environ.get('BENCH_STARTUP_TRACE'):
                        print(f'{command[-1]}: ready {ready_s:.3f} s, sends {sends}, answered {elapsed:.3f} s',
                              file=sys.stderr)
                    return elapsed
                if cli.service_is_ready() and (future is None or now - sent > RESEND_S):
                    if future is not None:
                        cli.remove_pending_request(future)
                    future, sent = cli.call_async(request), now
                    ready_s = now - t0 if ready_s is None else ready_s
                    sends += 1
                executor.spin_once(timeout_sec=0.002)
        finally:
            stop(proc, 20.0)
            log.close()
            node.destroy_client(cli)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    add_ratio_arguments(parser)
    parser.add_argument('--node-args', default='', help='extra node arguments for one more comparison, '
                                                        "e.g. '-p duplicate_check_s:=0.0'")
    parser.add_argument('--role', choices=('floor',), help=argparse.SUPPRESS)
    parser.add_argument('--answer', help=argparse.SUPPRESS)
    args, ros_args = parser.parse_known_args()
    if args.role == 'floor':
        return floor_main(args.answer)

    exe = Path(sys.executable).parent / 'tyre_wave_node'
    node_cmd = [str(exe)] if exe.exists() else [sys.executable, '-m', 'tyre_wave_ros.ros.tyre_node']
    node_cmd += ['--ros-args', '--params-file', str(CONFIG)]
    load_before = os.getloadavg()[0]
    comparisons = []
    with contextlib.ExitStack() as stack:
        domain = reserve_domain(stack)
        work = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix='tyre_wave_bench_startup_')))
        answer = work / 'answer.json'
        write_answer(answer)
        floor_cmd = [sys.executable, __file__, '--role', 'floor', '--answer', str(answer), '--ros-args']
        client = Client()
        stack.callback(client.close)
        runner = StartUp(client, work)
        sides = [('node start-up to service ready', node_cmd, 'tyre_wave_node')]
        if args.node_args:
            sides.append((f'node start-up, {args.node_args}', node_cmd + shlex.split(args.node_args),
                          'tyre_wave_node'))
        for label, cmd, name in sides:
            comparison = compare(label, lambda cmd=cmd: runner.run(cmd), lambda: runner.run(floor_cmd),
                                 pairs=args.pairs, timer=runner.timer, subject_name=name,
                                 floor_name='minimal server')
            print(comparison.line(), flush=True)
            comparisons.append(comparison)
    print(f'\nstart-up to the first answer (64 frequencies, {QUANTITY}): {platform.node()}, {os.cpu_count()} cores, '
          f'Python {platform.python_version()}, ROS_DOMAIN_ID {domain} (LOCALHOST); 1-minute load average before / '
          f'after: {load_before:.2f} / {os.getloadavg()[0]:.2f}')
    write_json(comparisons, args.json)
    return 0


if __name__ == '__main__':
    sys.exit(main())
