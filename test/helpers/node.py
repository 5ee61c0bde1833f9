"""Helpers for the node tests: one rclpy client node per test module, parameters, spectra and diagnostics.

conftest.py gives every test process its own ROS domain; these helpers add a
module-scoped client (:class:`RosClient`) so that one ``tyre_wave_node``
subprocess can serve all the tests of a module.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from helpers.hang import abort_for_stacks
from helpers.paths import BIN, REPO

NODE = 'tyre_wave_node'


def node_process(args: Sequence[str], namespace: str = '') -> NodeProcess:
    """Start the real executable (``--ros-args`` + ``args``, optionally in ``namespace``)."""
    ros_args = list(args)
    if namespace:
        ros_args += ['-r', f'__ns:={namespace}']
    return NodeProcess(ros_args, namespace)


def stop_process(proc: NodeProcess) -> None:
    """Stop a node started with :func:`node_process`; assert it exits 0 without a traceback."""
    try:
        rc = proc.stop()
        out = proc.output()
        assert rc == 0, out
        assert 'Traceback' not in out, out
    finally:
        if proc.proc.poll() is None:
            proc.proc.kill()
            proc.proc.wait()
        proc.stdout_path.unlink(missing_ok=True)


def managed_node(args: Sequence[str], namespace: str = '') -> Iterator[NodeProcess]:
    """Yield a running node and stop it cleanly afterwards (the body of a module-scoped fixture)."""
    proc = node_process(args, namespace)
    try:
        yield proc
    finally:
        stop_process(proc)


def qualified(namespace: str, relative: str) -> str:
    """Return ``relative`` in ``namespace`` as an absolute name."""
    ns = namespace.strip('/')
    return f'/{ns}/{relative}' if ns else f'/{relative}'


def status_values(status: Any) -> dict[str, str]:
    """Return the key/value pairs of a ``DiagnosticStatus`` as a dict."""
    return {kv.key: kv.value for kv in status.values}


class RosClient:
    """An rclpy context with one client node and an executor, for the tests of one module."""

    def __init__(self, name: str = 'test_client') -> None:
        """Initialise a context of its own and create the node and the executor."""
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node(name, context=self.context, start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._clients: dict[tuple[type, str], Any] = {}
        self.diagnostics: list[Any] = []
        self._diag_sub = None

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        import rclpy

        self.executor.remove_node(self.node)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    # -- spinning --
    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, deadline - time.monotonic())))

    def spin_until(self, predicate: Callable[[], bool], timeout_s: float = 20.0, what: str = 'condition') -> None:
        """Process callbacks until ``predicate()`` is true; fail after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline:
                raise AssertionError(f'{what} not met within {timeout_s} s')
            self.executor.spin_once(timeout_sec=0.05)

    # -- services --
    def client(self, srv_type: type, name: str, proc: NodeProcess | None = None) -> Any:
        """Return a (cached) client for service ``name``, waiting until it is available."""
        key = (srv_type, name)
        if key not in self._clients:
            client = self.node.create_client(srv_type, name)
            wait_for_service(self.node, client, proc)
            self._clients[key] = client
        return self._clients[key]

    def call(self, srv_type: type, name: str, request: Any, proc: NodeProcess | None = None,
             idempotent: bool = True) -> Any:
        """Call service ``name`` and return its response.

        An ``idempotent`` request is sent again while unanswered (Fast DDS drops an answer to a client the node
        has not discovered yet); a lifecycle transition is sent once.
        """
        from tyre_wave_ros.ros.service_call import FIRST_RESEND_S, call_until_answered

        client = self.client(srv_type, name, proc)
        # spin_once inside, not spin_until_future_complete: in rclpy 7.1 the latter slows down with every call.
        response = call_until_answered(self.executor, client, request, time.monotonic() + 20.0,
                                       FIRST_RESEND_S if idempotent else math.inf)
        if response is None:
            raise AssertionError(f'no answer from {name} within 20 s' + (f'; the node said:\n{proc.output()}'
                                                                       if proc is not None else ''))
        return response

    def stiffness(self, namespace: str, quantity: str, frequencies_hz: Sequence[float],
                  proc: NodeProcess | None = None) -> Any:
        """Call the node's ``get_dynamic_stiffness``."""
        from tyre_wave_interfaces.srv import GetDynamicStiffness

        request = GetDynamicStiffness.Request(frequencies_hz=[float(f) for f in frequencies_hz], quantity=quantity)
        return self.call(GetDynamicStiffness, qualified(namespace, 'get_dynamic_stiffness'), request, proc)

    # -- parameters (the SetParameters services of the node, as `ros2 param set` uses them) --
    def set_parameters(self, namespace: str, values: Mapping[str, Any], atomically: bool = False) -> list[Any]:
        """Set parameters of the node in ``namespace``; return the SetParametersResult list."""
        from rcl_interfaces.srv import SetParameters, SetParametersAtomically
        from rclpy.parameter import Parameter

        params = [Parameter(name, value=value).to_parameter_msg() for name, value in values.items()]
        if atomically:
            response = self.call(SetParametersAtomically, qualified(namespace, f'{NODE}/set_parameters_atomically'),
                                 SetParametersAtomically.Request(parameters=params))
            return [response.result]
        response = self.call(SetParameters, qualified(namespace, f'{NODE}/set_parameters'),
                             SetParameters.Request(parameters=params))
        return list(response.results)

    def get_parameters(self, namespace: str, names: Sequence[str]) -> dict[str, Any]:
        """Return the current values of some parameters of the node in ``namespace``."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        response = self.call(GetParameters, qualified(namespace, f'{NODE}/get_parameters'),
                             GetParameters.Request(names=list(names)))
        return {n: parameter_value_to_python(v) for n, v in zip(names, response.values, strict=True)}

    # -- diagnostics --
    def watch_diagnostics(self) -> None:
        """Subscribe to /diagnostics (once); statuses collect in :attr:`diagnostics`."""
        if self._diag_sub is None:
            from diagnostic_msgs.msg import DiagnosticArray

            self._diag_sub = self.node.create_subscription(
                DiagnosticArray, '/diagnostics', lambda m: self.diagnostics.extend(m.status), 50)

    def wait_diagnostics(self, namespace: str, predicate: Callable[[dict[str, str]], bool],
                         timeout_s: float = 20.0) -> tuple[Any, dict[str, str]]:
        """Wait for a status of the node in ``namespace`` whose values satisfy ``predicate``; return it."""
        self.watch_diagnostics()
        prefix = qualified(namespace, NODE) + ':'
        found: list[Any] = []

        def check() -> bool:
            while self.diagnostics:
                status = self.diagnostics.pop(0)
                if status.name.startswith(prefix) and predicate(status_values(status)):
                    found.append(status)
            return bool(found)

        self.spin_until(check, timeout_s, f'diagnostics of {prefix} matching the expectation')
        return found[-1], status_values(found[-1])

    def current_diagnostics(self, namespace: str, timeout_s: float = 20.0) -> dict[str, str]:
        """Return the values of a status of ``namespace`` published after everything done so far.

        Drops what is queued and takes the second status that arrives, so a
        message already in flight before the call cannot be returned.
        """
        self.watch_diagnostics()
        self.diagnostics.clear()
        seen: list[dict[str, str]] = []

        def second(values: dict[str, str]) -> bool:
            seen.append(values)
            return len(seen) >= 2

        return self.wait_diagnostics(namespace, second, timeout_s)[1]


class SpectrumLink:
    """A publisher of displacement spectra and a subscriber of hub force spectra for one node."""

    def __init__(self, ros: RosClient, namespace: str = '', depth: int = 1000) -> None:
        """Create both endpoints with the node's QoS and wait until both are matched."""
        from tyre_wave_interfaces.msg import DisplacementSpectrum, HubForceSpectrum
        from tyre_wave_ros.ros.tyre_node import spectrum_qos

        self.ros = ros
        self.received: list[Any] = []
        self.input_topic = qualified(namespace, 'contact_patch/displacement_spectrum')
        self.output_topic = qualified(namespace, 'hub/force_spectrum')
        self.pub = ros.node.create_publisher(DisplacementSpectrum, self.input_topic, spectrum_qos(depth))
        self.sub = ros.node.create_subscription(HubForceSpectrum, self.output_topic, self.received.append,
                                                spectrum_qos(depth))
        self._stamp = 1_000_000
        ros.spin_until(lambda: self.pub.get_subscription_count() > 0 and self.sub.get_publisher_count() > 0,
                       what=f'matching {self.input_topic} and {self.output_topic}')
        self._warm_up()

    def next_stamp(self) -> tuple[int, int]:
        """Return a fresh (sec, nanosec) stamp, unique within this link."""
        self._stamp += 1
        return self._stamp, 123

    def message(self, frequency_hz: Sequence[float], displacement_m: Any, frame_id: str = 'test_wheel',
                stamp: tuple[int, int] | None = None) -> Any:
        """Build a DisplacementSpectrum (no validation, so tests can send bad ones)."""
        from builtin_interfaces.msg import Time
        from std_msgs.msg import Header

        from tyre_wave_interfaces.msg import DisplacementSpectrum

        sec, nanosec = stamp if stamp is not None else self.next_stamp()
        x = np.asarray(displacement_m, dtype=complex)
        msg = DisplacementSpectrum(header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id))
        msg.frequencies_hz = [float(f) for f in frequency_hz]
        msg.displacement_m.real = [float(v) for v in x.real]
        msg.displacement_m.imag = [float(v) for v in x.imag]
        return msg

    def _warm_up(self) -> None:
        """Send a valid spectrum until one answer arrives, so both directions are surely matched."""
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            msg = self.message([10.0], [1e-4], frame_id='warm_up')
            self.pub.publish(msg)
            end = time.monotonic() + 1.0
            while time.monotonic() < end and not self.received:
                self.ros.executor.spin_once(timeout_sec=0.05)
            if self.received:
                self.ros.spin_for(0.2)   # let any duplicate answers of earlier warm-ups arrive
                self.received.clear()
                return
        raise AssertionError(f'no answer on {self.output_topic} within 20 s')

    def send_and_collect(self, messages: Sequence[Any], expected: int, settle_s: float = 0.3) -> list[Any]:
        """Publish ``messages``; wait for ``expected`` answers, then ``settle_s`` more; return all received."""
        self.received.clear()
        for msg in messages:
            self.pub.publish(msg)
        self.ros.spin_until(lambda: len(self.received) >= expected, 30.0,
                            f'{expected} answers on {self.output_topic} (got {len(self.received)})')
        self.ros.spin_for(settle_s)
        out = list(self.received)
        self.received.clear()
        return out


class NodeProcess:
    """The real ``tyre_wave_node`` executable running in a subprocess."""

    def __init__(self, args: list[str], namespace: str = '', env: dict[str, str] | None = None) -> None:
        self.namespace = namespace
        exe = BIN / 'tyre_wave_node'
        cmd = [str(exe)] if exe.exists() else [sys.executable, '-m', 'tyre_wave_ros.ros.tyre_node']
        self.command = cmd + ['--ros-args'] + args
        self.stdout_path = Path(tempfile.mkstemp(prefix='tyre_wave_node_', suffix='.log')[1])
        self._log = self.stdout_path.open('wb')
        self.proc = subprocess.Popen(self.command, stdout=self._log, stderr=subprocess.STDOUT, cwd=REPO,
                                     env={**os.environ, **(env or {})})

    def output(self) -> str:
        """Everything the node printed so far (stdout and stderr)."""
        if not self._log.closed:
            self._log.flush()
        return self.stdout_path.read_text(errors='replace')

    def service_name(self, relative: str = 'get_dynamic_stiffness') -> str:
        """Return the fully qualified name of one of the node's services or topics."""
        return f'{self.namespace.rstrip("/")}/{relative}' if self.namespace else f'/{relative}'

    def stop(self, timeout_s: float = 10.0) -> int:
        """Send SIGINT, wait for the exit and return the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                native = abort_for_stacks(self.proc)
                raise AssertionError(f'node did not stop on SIGINT within {timeout_s} s (its Python stacks at the '
                                     f'end):\n{self.output()}\n{native}') from None
        self._log.close()
        return self.proc.returncode


#: Prepended to every test node's arguments unless ``start_node(..., surrogate=True)``: building the certified
#: surrogate costs 0.3-0.5 CPU-s per start (measured: 1.2-1.6 against 0.9-1.2 user-s for a node that lives 6 s).
#: Tests of start-up, parameters, names and signals do not need it (the test's own arguments come later, so
#: they win); the surrogate in the node is tested in test_node_surrogate.py, and the smoke, documented-command
#: and signal tests start with it.
NO_SURROGATE = ('-p', 'surrogate.enabled:=false')


def wait_for_service(node: object, client: object, proc: NodeProcess | None = None, timeout_s: float = 20.0) -> None:
    """Wait until ``client``'s service is available, failing early if ``proc`` has exited."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if client.wait_for_service(timeout_sec=0.2):
            return
        if proc is not None and proc.proc.poll() is not None:
            raise AssertionError(f'node exited with {proc.proc.returncode} before offering its service:\n'
                                 f'{proc.output()}')
    raise AssertionError(f'service {client.srv_name} not available after {timeout_s} s'
                         + (f':\n{proc.output()}' if proc else ''))


def call(node: object, client: object, request: object, timeout_s: float = 20.0) -> object:
    """Call a service and spin ``node`` (in its own context) until the answer arrives."""
    from rclpy.executors import SingleThreadedExecutor

    from tyre_wave_ros.ros.service_call import call_until_answered

    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        response = call_until_answered(executor, client, request, time.monotonic() + timeout_s)
    finally:
        executor.remove_node(node)
        executor.shutdown()
    assert response is not None, f'no answer from {client.srv_name} within {timeout_s} s'
    return response
