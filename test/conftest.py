"""Shared test fixtures: a hermetic ROS domain per test process, rclpy contexts, the node as a subprocess.

Isolation: before anything can call ``rclpy.init()``, this module reserves a
machine-wide unique ``ROS_DOMAIN_ID`` with ``domain_coordinator`` (it holds a
TCP port as a lock for the whole session) and sets
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``.  Both are needed: either alone
lets two concurrent test runs on one machine see each other.  Child processes
(the node executable) inherit both.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CONFIG_DIR = REPO / 'config'
DEFAULT_CONFIG = CONFIG_DIR / 'default_tyre.yaml'
TABLE1_CONFIG = CONFIG_DIR / 'paper_table1_sidewall.yaml'
BIN = Path(sys.executable).parent

_domain_stack = contextlib.ExitStack()


def _reserve_domain() -> int | None:
    try:
        import domain_coordinator
    except ImportError:  # no ROS in this interpreter: the ROS tests will be skipped
        return None
    return _domain_stack.enter_context(domain_coordinator.domain_id())


_DOMAIN = _reserve_domain()
if _DOMAIN is not None:
    os.environ['ROS_DOMAIN_ID'] = str(_DOMAIN)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    os.environ.setdefault('ROS_LOG_DIR', tempfile.mkdtemp(prefix='tyre_wave_ros_log_'))
    os.environ.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Release the reserved domain id."""
    _domain_stack.close()


@pytest.fixture(autouse=True)
def _no_stored_surrogate() -> Iterator[None]:
    """Each test starts without the process-wide surrogates of method ``auto`` (``surrogate.store``).

    A surrogate stored by one test made ``auto`` answers of a later test in the same process differ from
    exact ones at 1e-9 (test_psd_chain, when an xdist worker had run a surrogate module before it).
    """
    from tyre_wave_ros.model import surrogate

    surrogate.clear_store()
    yield


@pytest.fixture(scope='session')
def ros_domain_id() -> int:
    """Return the ROS_DOMAIN_ID reserved for this test process."""
    if _DOMAIN is None:
        pytest.skip('rclpy is not installed in this interpreter')
    return _DOMAIN


@pytest.fixture()
def rclpy_context(ros_domain_id: int) -> Iterator[object]:
    """Yield an initialised rclpy context of its own for one test, shut down afterwards."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


class NodeProcess:
    """The real ``tyre_wave_node`` executable running in a subprocess."""

    def __init__(self, args: list[str], namespace: str = '', env: dict[str, str] | None = None) -> None:
        self.namespace = namespace
        exe = BIN / 'tyre_wave_node'
        cmd = [str(exe)] if exe.exists() else [sys.executable, '-m', 'tyre_wave_ros.node']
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
                self.proc.kill()
                self.proc.wait()
                raise AssertionError(f'node did not stop on SIGINT within {timeout_s} s:\n{self.output()}') from None
        self._log.close()
        return self.proc.returncode


#: Prepended to every test node's arguments unless ``start_node(..., surrogate=True)``: building the certified
#: surrogate costs 0.3-0.5 CPU-s per start (measured: 1.2-1.6 against 0.9-1.2 user-s for a node that lives 6 s).
#: Tests of start-up, parameters, names and signals do not need it (the test's own arguments come later, so
#: they win); the surrogate in the node is tested in test_node_surrogate.py, and the smoke, documented-command
#: and signal tests start with it.
NO_SURROGATE = ('-p', 'surrogate.enabled:=false')


@pytest.fixture()
def start_node(ros_domain_id: int) -> Iterator[object]:
    """Start ``tyre_wave_node`` subprocesses; any still running are stopped after the test."""
    started: list[NodeProcess] = []

    def start(*args: str, namespace: str = '', env: dict[str, str] | None = None,
              surrogate: bool = False) -> NodeProcess:
        ros_args = ([] if surrogate else list(NO_SURROGATE)) + list(args)
        if namespace:
            ros_args += ['-r', f'__ns:={namespace}']
        proc = NodeProcess(ros_args, namespace, env)
        started.append(proc)
        return proc

    yield start
    for proc in started:
        if proc.proc.poll() is None:
            proc.proc.kill()
            proc.proc.wait()
        proc._log.close()
        proc.stdout_path.unlink(missing_ok=True)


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

    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        future = client.call_async(request)
        executor.spin_until_future_complete(future, timeout_sec=timeout_s)
    finally:
        executor.remove_node(node)
        executor.shutdown()
    assert future.done(), f'no answer from {client.srv_name} within {timeout_s} s'
    return future.result()


#: Modules that take longest (wall-clock seconds on one xdist worker, 15 December 2026: colcon 29-38,
#: node_startup 49, campaign 32, node_signals 24, launch 23, bag_bad_input 23, bag_replay 19, psd_chain 16,
#: multistart 15, node_cli 13, cli_hardening 12), run first so that with ``make test``'s pytest-xdist workers
#: none of them starts last and leaves the other workers idle at the end (longest processing time first; the
#: colcon build leads because it is one test that cannot be shared out). ``make test`` passes
#: ``--no-loadscope-reorder`` so that xdist keeps this order. Whole modules move, so module-scoped fixtures
#: are still set up once per worker.
LONGEST_FIRST = ('test_colcon.py', 'test_node_startup.py', 'test_campaign.py', 'test_node_signals.py',
                 'test_launch.py', 'test_bag_bad_input.py', 'test_bag_replay.py', 'test_psd_chain.py',
                 'test_multistart.py', 'test_node_cli.py', 'test_cli_hardening.py')


def pytest_collection_modifyitems(session: pytest.Session, config: pytest.Config, items: list) -> None:
    """Run :data:`LONGEST_FIRST` modules first (stable: every other test keeps its order)."""
    items.sort(key=lambda item: LONGEST_FIRST.index(item.path.name) if item.path.name in LONGEST_FIRST
               else len(LONGEST_FIRST))
