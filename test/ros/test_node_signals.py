"""Signals to the real node: while spectra stream, during start-up, between rclpy.init and the executor.

Each run must exit 0 without a traceback (issue 10 point 6: "every time, 20 times under load").

A module of its own (it was part of test_node_startup.py) so that ``make test``'s workers share the longest tests.
"""

from __future__ import annotations

import random
import signal
import time

import pytest

from helpers.node import RosClient
from helpers.paths import DEFAULT_CONFIG, REPO

pytestmark = pytest.mark.ros


@pytest.fixture(scope='module')
def ros(ros_domain_id):
    client = RosClient('signal_test_client')
    yield client
    client.close()


# -- issue 10 point 6: signals ------------------------------------------------------------------------------------

def test_an_executor_cut_short_by_a_signal_prints_nothing(ros_domain_id):
    """A signal between rclpy.init and the executor leaves no traceback.

    The context is shut down and rclpy's executor constructor fails half-way; its __del__ then printed
    "Exception ignored ... AttributeError: _sigint_gc" (seen once in the signal test below under load).
    Deterministic here: construct both on a shut-down context.
    """
    import subprocess
    import sys

    code = ('import gc, rclpy\n'
            'from tyre_wave_ros.ros.executors import QuietMultiThreadedExecutor, QuietSingleThreadedExecutor\n'
            'rclpy.init(); rclpy.shutdown()\n'
            'for cls in (QuietSingleThreadedExecutor, QuietMultiThreadedExecutor):\n'
            '    try:\n'
            '        cls()\n'
            '    except Exception as exc:\n'
            '        print("refused", type(exc).__name__)\n'
            '    gc.collect()\n')
    run = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert run.returncode == 0 and run.stdout.count('refused') == 2, run
    assert 'Exception ignored' not in run.stderr and 'Traceback' not in run.stderr, run.stderr


_SIGNAL_WHILE_BUILDING = '''
import os, signal, sys, time
import rclpy.node
from tyre_wave_ros.ros import tyre_node as tyre_wave_node

original = rclpy.node.Node.create_publisher

def create_publisher(self, *args, **kwargs):   # the first publisher of the node: signal, as Ctrl-C would
    if not getattr(create_publisher, 'sent', False):
        create_publisher.sent = True
        os.kill(os.getpid(), signal.SIGINT)
        deadline = time.monotonic() + 5.0
        while rclpy.ok() and time.monotonic() < deadline:   # rclpy's handler shuts the context down
            time.sleep(0.01)
    return original(self, *args, **kwargs)

rclpy.node.Node.create_publisher = create_publisher
sys.exit(tyre_wave_node.main(['tyre_wave_node', '--ros-args', '-r', '__ns:=/built_while_signalled',
                              '-p', 'surrogate.enabled:=false']))
'''


def test_a_signal_while_the_node_is_built_is_a_shutdown_not_a_refused_command_line(ros_domain_id):
    """SIGINT after rclpy.init, while the node creates its endpoints: exit 0, no error line.

    The publishers after it then fail on the shut-down context ("rcl node's context is invalid"), which was
    reported as "error: ROS refused the command line" with exit code 2 (seen once in the test below).
    Deterministic here: the signal is sent from the node's first create_publisher.
    """
    import subprocess
    import sys

    run = subprocess.run([sys.executable, '-c', _SIGNAL_WHILE_BUILDING], capture_output=True, text=True, cwd=REPO,
                         timeout=60)
    assert run.returncode == 0, run
    assert 'error' not in run.stderr and 'Traceback' not in run.stderr, run.stderr


@pytest.mark.long
@pytest.mark.slow
def test_sigint_and_sigterm_while_spectra_stream_exit_0_without_traceback(ros, start_node):
    from tyre_wave_interfaces.msg import DisplacementSpectrum
    from tyre_wave_ros.ros.tyre_node import spectrum_qos

    rng = random.Random(20261214)
    msg = DisplacementSpectrum(frequencies_hz=[float(f) for f in range(1, 257)])
    msg.displacement_m.real, msg.displacement_m.imag = [1e-4] * 256, [0.0] * 256
    runs = 0
    for batch in range(5):                    # 5 x 4 nodes = 20 runs, each signalled while spectra stream
        namespaces = [f'/sig{batch}_{k}' for k in range(4)]
        # The first batch also builds the surrogate (signalled while its worker thread builds).
        procs = [start_node('-p', 'duplicate_check_s:=0.0', namespace=ns, surrogate=batch == 0) for ns in namespaces]
        pubs = [ros.node.create_publisher(DisplacementSpectrum, f'{ns}/contact_patch/displacement_spectrum',
                                          spectrum_qos(1000)) for ns in namespaces]
        try:
            ros.spin_until(lambda pubs=pubs: all(p.get_subscription_count() > 0 for p in pubs), 30.0,
                           'nodes subscribed')
            order = list(procs)
            rng.shuffle(order)
            for proc in order:
                end = time.monotonic() + rng.uniform(0.2, 0.8)
                while time.monotonic() < end:
                    for p in pubs:
                        p.publish(msg)
                    ros.executor.spin_once(timeout_sec=0.002)
                proc.proc.send_signal(rng.choice([signal.SIGINT, signal.SIGTERM]))
            for proc in procs:
                rc = proc.proc.wait(30)
                out = proc.output()
                assert rc == 0 and 'Traceback' not in out, out
                runs += 1
        finally:
            for pub in pubs:
                ros.node.destroy_publisher(pub)
    assert runs == 20


def _wait_until_loaded(proc, library: str, timeout_s: float = 60.0) -> None:
    """Wait until the node process has mapped ``library`` (its own code is running by then)."""
    deadline = time.monotonic() + timeout_s
    maps = f'/proc/{proc.proc.pid}/maps'
    while time.monotonic() < deadline and proc.proc.poll() is None:
        try:
            with open(maps) as stream:
                if library in stream.read():
                    return
        except OSError:
            pass
        time.sleep(0.01)
    raise AssertionError(f'{library} never loaded:\n{proc.output()}')


@pytest.mark.slow
@pytest.mark.parametrize(('moment', 'number'), [('_multiarray_umath', signal.SIGINT), ('librcl.so', signal.SIGTERM),
                                                ('librcl.so', signal.SIGINT), ('loaded tyre', signal.SIGTERM)],
                         ids=['importing_numpy', 'rcl_loaded_term', 'rcl_loaded_int', 'just_started'])
def test_signal_during_start_up_exits_0_without_traceback(start_node, moment, number):
    # (A signal while Python itself starts, before any of the package runs, is Python's: not tested.)
    proc = start_node('--params-file', str(DEFAULT_CONFIG), namespace=f'/early_{number}_{len(moment)}',
                      surrogate=True)       # the worker thread building it is part of start-up
    if moment == 'loaded tyre':
        deadline = time.monotonic() + 60
        while moment not in proc.output() and time.monotonic() < deadline:
            time.sleep(0.01)
    else:
        _wait_until_loaded(proc, moment)
    proc.proc.send_signal(number)
    rc = proc.proc.wait(30)
    out = proc.output()
    assert rc == 0 and 'Traceback' not in out, out
