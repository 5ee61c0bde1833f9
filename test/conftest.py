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
import tempfile
from collections.abc import Iterator

import pytest

from helpers.node import NO_SURROGATE, NodeProcess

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
# A child that hangs is sent SIGABRT; it then writes every thread's stack to its stderr (helpers/hang.py).
os.environ['PYTHONFAULTHANDLER'] = '1'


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
