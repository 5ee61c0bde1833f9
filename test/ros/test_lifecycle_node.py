"""``tyre_wave_lifecycle_node``, the managed tyre node, driven through its lifecycle services (as ``ros2 lifecycle``).

The real executable runs in a subprocess; an rclpy client calls its
``<node>/change_state`` and ``<node>/get_state`` (lifecycle_msgs), the same
services ``ros2 lifecycle set/get`` use, and compares what it serves while
active with a plain ``tyre_wave_node`` on the same tyre.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from helpers.hang import abort_for_stacks
from helpers.node import NO_SURROGATE, RosClient, SpectrumLink, managed_node, qualified
from helpers.paths import BIN, DEFAULT_CONFIG, REPO

#: Over 10 s in all: make test leaves it to .ci/run (and make test-all).
pytestmark = pytest.mark.long

NODE = 'tyre_wave_node'
FREQUENCIES_HZ = [5.0, 40.0, 120.0]


class LifecycleProcess:
    """The real ``tyre_wave_lifecycle_node`` in a subprocess (output in a temporary file)."""

    def __init__(self, args: list[str], namespace: str) -> None:
        exe = BIN / 'tyre_wave_lifecycle_node'
        cmd = [str(exe)] if exe.exists() else [sys.executable, '-m', 'tyre_wave_ros.ros.lifecycle_node']
        self.namespace = namespace
        self.log_path = Path(tempfile.mkstemp(prefix='tyre_wave_lifecycle_', suffix='.log')[1])
        self._log = self.log_path.open('wb')
        self.proc = subprocess.Popen(cmd + ['--ros-args', '-r', f'__ns:={namespace}', *args], stdout=self._log,
                                     stderr=subprocess.STDOUT, cwd=REPO, env=dict(os.environ))

    def output(self) -> str:
        self._log.flush()
        return self.log_path.read_text(errors='replace')

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        self.log_path.unlink(missing_ok=True)


@pytest.fixture(scope='module')
def ros(ros_domain_id):
    client = RosClient('lifecycle_test_client')
    yield client
    client.close()


def state(ros: RosClient, proc: LifecycleProcess) -> str:
    from lifecycle_msgs.srv import GetState

    return ros.call(GetState, qualified(proc.namespace, f'{NODE}/get_state'), GetState.Request()).current_state.label


def transition(ros: RosClient, proc: LifecycleProcess, transition_id: int = 0, label: str = '') -> bool:
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState

    request = ChangeState.Request(transition=Transition(id=transition_id, label=label))
    response = ros.call(ChangeState, qualified(proc.namespace, f'{NODE}/change_state'), request, idempotent=False)
    return bool(response.success)


def wait_exit(proc: LifecycleProcess, timeout_s: float = 15.0) -> int:
    try:
        return proc.proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        native = abort_for_stacks(proc.proc)
        raise AssertionError(f'the node did not exit within {timeout_s} s (its Python stacks at the end):\n'
                             f'{proc.output()}\n{native}') from None


def test_a_refused_tyre_fails_configure_with_the_reason_and_stays_unconfigured(ros, tmp_path):
    from lifecycle_msgs.msg import Transition

    bad = tmp_path / 'bad.yaml'
    bad.write_text('tyre_wave_node:\n  ros__parameters:\n    pressure_pa: -3.0e5\n')
    proc = LifecycleProcess([*NO_SURROGATE, '--params-file', str(bad)], '/lc_bad')
    try:
        assert state(ros, proc) == 'unconfigured', proc.output()
        assert not transition(ros, proc, Transition.TRANSITION_CONFIGURE)
        ros.spin_for(0.3)
        assert state(ros, proc) == 'unconfigured'
        out = proc.output()
        assert 'configure refused' in out and 'pressure_pa' in out and str(bad) in out, out
        assert 'Traceback' not in out, out
        assert not transition(ros, proc, Transition.TRANSITION_CONFIGURE)       # still refused, still alive
        assert state(ros, proc) == 'unconfigured'
        assert transition(ros, proc, Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
        assert wait_exit(proc) == 0, proc.output()
    finally:
        proc.close()


def _inactive_output_is_nothing(ros: RosClient, namespace: str) -> None:
    """Check that a spectrum sent to the node gives no hub force within a second."""
    from tyre_wave_interfaces.msg import DisplacementSpectrum, HubForceSpectrum
    from tyre_wave_ros.ros.tyre_node import spectrum_qos

    received: list[object] = []
    pub = ros.node.create_publisher(DisplacementSpectrum, qualified(namespace, 'contact_patch/displacement_spectrum'),
                                    spectrum_qos(10))
    sub = ros.node.create_subscription(HubForceSpectrum, qualified(namespace, 'hub/force_spectrum'), received.append,
                                       spectrum_qos(10))
    try:
        ros.spin_until(lambda: pub.get_subscription_count() > 0 and sub.get_publisher_count() > 0,
                       what='matching the inactive node')
        msg = DisplacementSpectrum()
        msg.frequencies_hz = [10.0]
        msg.displacement_m.real = [1e-4]
        msg.displacement_m.imag = [0.0]
        for _ in range(5):
            pub.publish(msg)
            ros.spin_for(0.2)
        assert received == []
    finally:
        ros.node.destroy_publisher(pub)
        ros.node.destroy_subscription(sub)


def test_transitions_serve_only_while_active_and_shutdown_exits_0(ros):
    from lifecycle_msgs.msg import Transition

    args = [*NO_SURROGATE, '--params-file', str(DEFAULT_CONFIG)]
    proc = LifecycleProcess(args, '/lc_good')
    try:
        assert state(ros, proc) == 'unconfigured', proc.output()
        assert transition(ros, proc, Transition.TRANSITION_CONFIGURE), proc.output()
        assert state(ros, proc) == 'inactive'
        # A transition not available now (a second configure, by id or label): before, rclpy's callback raised
        # RCLError and the process ended with a traceback; now success=false, one warning, the node serves on.
        assert not transition(ros, proc, Transition.TRANSITION_CONFIGURE)
        assert not transition(ros, proc, label='configure')
        assert not transition(ros, proc, label='no_such_transition')
        assert state(ros, proc) == 'inactive'
        ros.spin_until(lambda: proc.output().count('is not available in state') == 3, 10.0, 'three warnings')
        out = proc.output()
        assert ("change_state: transition id 1 is not available in state 'inactive' (available: cleanup (2), "
                'activate (3), shutdown (6)); refused, the node stays inactive') in out, out
        assert "transition 'no_such_transition' is not available" in out and 'Traceback' not in out, out
        answer = ros.stiffness('/lc_good', 'belt_radial_line_input_mobility', FREQUENCIES_HZ)
        assert not answer.success and answer.message == 'inactive'
        _inactive_output_is_nothing(ros, '/lc_good')

        assert transition(ros, proc, Transition.TRANSITION_ACTIVATE)
        assert state(ros, proc) == 'active'
        managed = ros.stiffness('/lc_good', 'belt_radial_line_input_mobility', FREQUENCIES_HZ)
        link = SpectrumLink(ros, '/lc_good')
        spectrum = link.send_and_collect([link.message(FREQUENCIES_HZ, [1e-4, 2e-5, 1e-6])], 1)
        for plain_proc in managed_node(args, '/lc_plain'):
            plain = ros.stiffness('/lc_plain', 'belt_radial_line_input_mobility', FREQUENCIES_HZ, plain_proc)
            plain_link = SpectrumLink(ros, '/lc_plain')
            plain_spectrum = plain_link.send_and_collect([plain_link.message(FREQUENCIES_HZ, [1e-4, 2e-5, 1e-6])], 1)
        assert managed.success and plain.success, (managed.message, plain.message)
        assert managed.unit == plain.unit
        np.testing.assert_array_equal(managed.value.real, plain.value.real)
        np.testing.assert_array_equal(managed.value.imag, plain.value.imag)
        assert len(spectrum) == 1 and len(plain_spectrum) == 1
        np.testing.assert_array_equal(spectrum[0].total_n.real, plain_spectrum[0].total_n.real)

        assert transition(ros, proc, Transition.TRANSITION_DEACTIVATE)
        assert state(ros, proc) == 'inactive'
        answer = ros.stiffness('/lc_good', 'belt_radial_line_input_mobility', FREQUENCIES_HZ)
        assert not answer.success and answer.message == 'inactive'

        assert transition(ros, proc, Transition.TRANSITION_CLEANUP)
        assert state(ros, proc) == 'unconfigured'
        ros.spin_until(lambda: 'cleaned up' in proc.output(), 10.0, 'the clean-up line')
        assert transition(ros, proc, Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
        assert wait_exit(proc) == 0, proc.output()
        assert 'Traceback' not in proc.output(), proc.output()
    finally:
        proc.close()


def test_a_plain_start_is_unconfigured_and_sigint_exits_0(ros):
    proc = LifecycleProcess(list(NO_SURROGATE), '/lc_sigint')
    try:
        assert state(ros, proc) == 'unconfigured', proc.output()
    finally:
        rc_proc = proc
        rc_proc.proc.send_signal(signal.SIGINT)
        assert wait_exit(rc_proc) == 0, rc_proc.output()
        rc_proc.close()


