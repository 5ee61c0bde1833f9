"""Concurrent service callers: 20 client processes x 15 calls, every call answered and counted by the node.

rclpy's default service QoS keeps the last 10 requests, so 20 clients calling
at once lost requests in the node's queue: never answered, never counted.
The node's ``service_queue_depth`` (default 100) holds them; what a too
shallow queue still drops is counted on ``/diagnostics`` (``requests_lost``,
gaps in each client's request sequence numbers).

Each client is a process of its own (this file run as a script), as callers
of a node are: its own rclpy context, participant and service client with
rclpy's default client QoS.  The clients wait at a barrier (a file) so that
their calls start together.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

#: Client processes and calls per client.
CLIENTS = 20
CALLS = 15
#: Seconds a client waits for one answer before it counts the call as unanswered.
CALL_TIMEOUT_S = 15.0
QUANTITY = 'sidewall_vertical_input'
FREQUENCIES_HZ = [10.0, 100.0, 1000.0]


def client_main(argv: list[str]) -> int:
    """One client process: wait for the service, then for the barrier file, then call ``calls`` times in turn.

    ``argv``: service name, calls, barrier path, per-call timeout in s, and ``1`` to repeat the last call until
    it is answered (so that the node sees a request after every lost one). Prints ``ready`` once the service is
    there, and at the end one JSON line: requests sent, answered, successful, latencies in s.
    """
    service_name, calls, barrier, timeout_s = argv[0], int(argv[1]), Path(argv[2]), float(argv[3])
    until_answered = argv[4:5] == ['1']
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from tyre_wave_interfaces.srv import GetDynamicStiffness
    from tyre_wave_ros.ros.qos import service_qos
    from tyre_wave_ros.ros.settings import SERVICE_QUEUE_DEPTH

    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    node = Node(f'service_client_{os.getpid()}', context=context, start_parameter_services=False)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    # Fast DDS hands every client of a service every answer, and the client drops the others': with rclpy's
    # default depth of 10, 10 answers to other clients arriving before this one takes its own push it out.
    client = node.create_client(GetDynamicStiffness, service_name, qos_profile=service_qos(SERVICE_QUEUE_DEPTH))
    result = {'sent': 0, 'answered': 0, 'successful': 0, 'latencies_s': [], 'unanswered_calls': []}
    try:
        if not client.wait_for_service(timeout_sec=60.0):
            print(json.dumps({'error': f'no service {service_name} within 60 s'}), flush=True)
            return 1
        print('ready', flush=True)
        while not barrier.exists():
            time.sleep(0.01)
        call = 0
        while call < calls:
            t0 = time.perf_counter()
            future = client.call_async(GetDynamicStiffness.Request(quantity=QUANTITY, frequencies_hz=FREQUENCIES_HZ))
            result['sent'] += 1
            while not future.done() and time.perf_counter() - t0 < timeout_s:
                executor.spin_once(timeout_sec=0.05)
            if future.done():
                result['answered'] += 1
                result['successful'] += bool(future.result().success)
                result['latencies_s'].append(time.perf_counter() - t0)
            else:
                client.remove_pending_request(future)
                result['unanswered_calls'].append(result['sent'])
                if until_answered and call == calls - 1 and result['sent'] < 10 * calls:
                    continue        # the last call again: a request after the lost ones
            call += 1
        print(json.dumps(result), flush=True)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return 0


def run_clients(service_name: str, clients: int, calls: int, barrier: Path, timeout_s: float = CALL_TIMEOUT_S,
                until_answered: bool = False) -> list[dict]:
    """Start ``clients`` client processes, release them together once all are ready, return their results.

    A client's stdout carries only its protocol (``ready``, then one JSON line); its stderr, where rclpy and
    Fast DDS log (e.g. a shared-memory port left locked by a killed process, after which Fast DDS uses UDP),
    goes to a file of its own, shown when the client fails. A client that fails before ``ready`` stops the
    run at once: the others are killed, not left waiting at the barrier.
    """
    logs = [barrier.with_name(f'{barrier.name}.client{i}.stderr') for i in range(clients)]
    procs = []
    for log in logs:
        with log.open('w') as err:
            procs.append(subprocess.Popen([sys.executable, __file__, 'client', service_name, str(calls),
                                           str(barrier), str(timeout_s), '1' if until_answered else '0'],
                                          stdout=subprocess.PIPE, stderr=err, text=True))
    try:
        for proc, log in zip(procs, logs, strict=True):
            assert proc.stdout is not None
            line = proc.stdout.readline()          # bounded: a client gives up on discovery after 60 s
            if line.strip() != 'ready':
                for other in procs:
                    other.kill()
                raise AssertionError(f'client did not get ready: {line!r}; stderr: {log.read_text()[-2000:]}')
        barrier.touch()
        results = []
        for proc, log in zip(procs, logs, strict=True):
            # A client's own worst case: 60 s for discovery, then up to 10 sends per call of timeout_s each;
            # plus a minute for Python and rclpy to start on a loaded machine.
            try:
                out, _ = proc.communicate(timeout=60 + 10 * calls * timeout_s + 60)
            except subprocess.TimeoutExpired as exc:
                native = abort_for_stacks(proc)
                raise AssertionError(f'client {proc.pid} did not exit; its stdout: {exc.stdout!r}; its stderr, '
                                     f'with its Python stacks at the end: {log.read_text()[-6000:]}\n'
                                     f'{native[-8000:]}') from None
            assert proc.returncode == 0, out + log.read_text()[-2000:]
            results.append(json.loads(out.strip().splitlines()[-1]))
        return results
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()


if __name__ == '__main__' and sys.argv[1:2] == ['client']:
    sys.exit(client_main(sys.argv[2:]))



from helpers.hang import abort_for_stacks  # noqa: E402
from helpers.node import RosClient, managed_node  # noqa: E402

pytestmark = pytest.mark.ros

NS = '/clients_test'


@pytest.fixture(scope='module')
def node(ros_domain_id):
    yield from managed_node(['-p', 'surrogate.enabled:=false', '-p', 'diagnostics_period_s:=0.2'], NS)


@pytest.fixture(scope='module')
def ros(node):
    client = RosClient('service_clients_test')
    client.stiffness(NS, QUANTITY, FREQUENCIES_HZ, node)    # waits for the service; the grid is cached from now on
    yield client
    client.close()


@pytest.mark.long
def test_twenty_client_processes_are_all_answered_and_counted(ros, node, tmp_path):
    before = ros.current_diagnostics(NS)
    results = run_clients(f'{NS}/get_dynamic_stiffness', CLIENTS, CALLS, tmp_path / 'go')
    assert [r['answered'] for r in results] == [CALLS] * CLIENTS, results
    assert [r['successful'] for r in results] == [CALLS] * CLIENTS, results
    after = ros.wait_diagnostics(
        NS, lambda v: int(v['requests']) >= int(before['requests']) + CLIENTS * CALLS, timeout_s=30.0)[1]
    assert int(after['requests']) == int(before['requests']) + CLIENTS * CALLS
    assert int(after['requests_failed']) == int(before['requests_failed'])
    assert after['requests_lost'] == before['requests_lost'] == '0'
    assert node.proc.poll() is None


@pytest.mark.long
def test_what_a_too_shallow_queue_drops_is_counted(ros_domain_id, tmp_path):
    """With a queue of one request, 20 clients lose requests: each one is counted, none is invented."""
    ns = '/shallow_queue'
    gen = managed_node(['-p', 'surrogate.enabled:=false', '-p', 'diagnostics_period_s:=0.2',
                        '-p', 'service_queue_depth:=1'], ns)
    proc = next(gen)
    ros = RosClient('shallow_queue_test')
    try:
        ros.stiffness(ns, QUANTITY, FREQUENCIES_HZ, proc)
        before = ros.current_diagnostics(ns)
        assert before['requests_lost'] == '0', before
        results = run_clients(f'{ns}/get_dynamic_stiffness', CLIENTS, 5, tmp_path / 'go', timeout_s=2.0,
                              until_answered=True)
        sent = sum(r['sent'] for r in results)
        unanswered = sent - sum(r['answered'] for r in results)
        assert unanswered > 0, 'a queue of one request held 20 clients calling at once'

        def settled(v: dict[str, str]) -> bool:
            return int(v['requests']) + int(v['requests_lost']) >= int(before['requests']) + sent

        after = ros.wait_diagnostics(ns, settled, timeout_s=30.0)[1]
        ros.spin_for(0.5)
        after = ros.current_diagnostics(ns)
        taken = int(after['requests']) - int(before['requests'])
        # Every request sent either reached the node or is counted as lost: nothing lost uncounted, none twice.
        assert taken + int(after['requests_lost']) == sent, (taken, after['requests_lost'], sent, results)
        assert 0 < int(after['requests_lost']) <= unanswered
        assert 'request(s) lost before the node took them' in proc.output()
        assert proc.proc.poll() is None
    finally:
        ros.close()
        gen.close()
