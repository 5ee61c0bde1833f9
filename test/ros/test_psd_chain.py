"""Samples -> spectrum_estimator_node -> tyre_wave_node over real DDS: PSD, amplitude spectrum, hub-force PSD.

One estimator and one tyre node (real executables, namespace ``/psd_chain``)
serve the module.  The checks are the issue's: a sine of amplitude A at f0
plus white noise, sampled at 4096 Hz and streamed in chunks, gives a PSD
peaking at f0 (+-1 bin) whose sum times the bin width is the record's
variance within 2 %, an amplitude spectrum reading A at f0 within 1 %, and a
HubForcePsd whose total is |hub_force_per_displacement|^2 x PSD (the transfer
as ``tyre-wave stiffness`` prints it) within 1e-9.
"""

from __future__ import annotations

import io
import json
import time
from contextlib import redirect_stdout

import numpy as np
import pytest

from helpers.estimator import EstimatorProcess, samples_message, stamp_of
from helpers.node import RosClient, managed_node, qualified, status_values, stop_process
from helpers.paths import DEFAULT_CONFIG
from helpers.signal import SAMPLE_RATE_HZ, START_NS, check_amplitude, check_estimate, chunks, sine_plus_noise

pytestmark = pytest.mark.ros

NS = '/psd_chain'
RECORD = 12 * 4096          # 16 estimates with the defaults (buffer 18432, hop 2048)
CHUNK = 512


@pytest.fixture(scope='module')
def tyre_node(ros_domain_id):
    # surrogate.enabled false: the chain is compared with the exact `tyre-wave stiffness` to 1e-9 (the node's
    # certified surrogate, 1e-7, is tested in test_node_surrogate.py).
    yield from managed_node(['--params-file', str(DEFAULT_CONFIG), '-p', 'diagnostics_period_s:=0.2',
                             '-p', 'surrogate.enabled:=false'], NS)


@pytest.fixture(scope='module')
def estimator(ros_domain_id):
    proc = EstimatorProcess(['-p', 'diagnostics_period_s:=0.2'], NS)
    try:
        yield proc
    finally:
        stop_process(proc)


class Chain:
    """The test's endpoints: a sample publisher and subscribers of every output of the chain."""

    def __init__(self, ros: RosClient) -> None:
        from tyre_wave_interfaces.msg import (
            DisplacementPsd,
            DisplacementSamples,
            DisplacementSpectrum,
            HubForcePsd,
            HubForceSpectrum,
        )
        from tyre_wave_ros.ros.estimator_node import estimator_qos

        self.ros = ros
        qos = estimator_qos(1000)
        self.got: dict[str, list] = {'psd': [], 'spectrum': [], 'force_psd': [], 'force_spectrum': []}
        self.pub = ros.node.create_publisher(DisplacementSamples, qualified(NS, 'contact_patch/displacement_samples'),
                                             qos)
        self.psd_pub = ros.node.create_publisher(DisplacementPsd, qualified(NS, 'contact_patch/displacement_psd'),
                                                 qos)
        for key, kind, topic in (('psd', DisplacementPsd, 'contact_patch/displacement_psd'),
                                 ('spectrum', DisplacementSpectrum, 'contact_patch/displacement_spectrum'),
                                 ('force_psd', HubForcePsd, 'hub/force_psd'),
                                 ('force_spectrum', HubForceSpectrum, 'hub/force_spectrum')):
            ros.node.create_subscription(kind, qualified(NS, topic), self.got[key].append, qos)
        # the estimator's input, and the tyre node's PSD input (it has two publishers: us and the estimator)
        ros.spin_until(lambda: self.pub.get_subscription_count() > 0 and self.psd_pub.get_subscription_count() > 1,
                       30.0, 'the estimator and the tyre node to match')
        self._warm_up()

    def _warm_up(self) -> None:
        """Stream one buffer on a fresh frame id until all four outputs answer it.

        Matching is per publisher-subscriber pair: the estimator's publishers
        may meet the tyre node (and us) later than our own endpoints do, and
        what is published before that is lost (volatile), so wait for the
        whole chain once. A buffer unanswered after 3 s is taken as lost and the next one is sent (it was
        10 s: 13 s of set-up whenever the first buffer went before the estimator matched); answers of an
        earlier buffer arrive before those of a later one on every topic, so the final clear drops them.
        """
        deadline = time.monotonic() + 60.0
        k = 0
        while time.monotonic() < deadline:
            frame = f'warm_up_{k}'
            self.stream(np.zeros(18432), sizes=(4096,), start_ns=START_NS + k * 10**10, frame=frame)
            end = time.monotonic() + 3.0
            while time.monotonic() < end:
                self.ros.executor.spin_once(timeout_sec=0.05)
                if all(any(m.header.frame_id == frame for m in v) for v in self.got.values()):
                    self.ros.spin_for(0.3)
                    self.clear()
                    return
            k += 1
        raise AssertionError('the chain did not answer within 60 s')

    def clear(self) -> None:
        for v in self.got.values():
            v.clear()

    def stream(self, x: np.ndarray, sizes=(CHUNK,), start_ns: int = START_NS, frame: str = 'front_left') -> None:
        for stamp, chunk in chunks(x, sizes, start_ns):
            self.pub.publish(samples_message(stamp, SAMPLE_RATE_HZ, chunk, frame))


@pytest.fixture(scope='module')
def ros(tyre_node, estimator):
    client = RosClient('psd_chain_client')
    yield client
    client.close()


@pytest.fixture(scope='module')
def chain(ros):
    return Chain(ros)


def _stiffness_cli_transfer(frequency_hz: np.ndarray) -> np.ndarray:
    """|H|: the hub force per displacement exactly as ``tyre-wave stiffness --method exact`` prints it.

    ``--method exact``, like the node here: the default ``auto`` uses a surrogate stored in this process by
    an earlier test (certified 1e-7), which made this 1e-9 comparison fail when such a module had run
    before on the same xdist worker.
    """
    from tyre_wave_ros.cli.main import main

    out = io.StringIO()
    with redirect_stdout(out):
        assert main(['stiffness', '--config', str(DEFAULT_CONFIG), '--quantity', 'hub_force_per_displacement',
                     '--method', 'exact', '--format', 'json',
                     '--frequencies-hz', *[repr(float(f)) for f in frequency_hz]]) == 0
    data = json.loads(out.getvalue())
    assert data['frequencies_hz'] == list(frequency_hz) and data['unit'] == 'N/m'
    return np.array(data['real']) + 1j * np.array(data['imag'])


def test_sine_plus_noise_through_the_chain(ros, chain):
    from tyre_wave_ros.ros.psd_conversions import hub_force_psd_from_msg

    x = sine_plus_noise(RECORD)
    chain.clear()
    chain.stream(x)
    expected = 1 + (RECORD - 18432) // 2048
    ros.spin_until(lambda: all(len(v) >= expected for v in chain.got.values()), 60.0,
                   f'{expected} messages on every output')
    ros.spin_for(0.3)
    assert {k: len(v) for k, v in chain.got.items()} == dict.fromkeys(chain.got, expected)
    psds = {stamp_of(m): m for m in chain.got['psd']}
    spectra = {stamp_of(m): m for m in chain.got['spectrum']}
    assert set(psds) == set(spectra) and len(psds) == expected
    for stamp, msg in psds.items():
        assert msg.header.frame_id == 'front_left' and msg.averages == 8 and msg.window == 'hann'
        f = np.asarray(msg.frequencies_hz)
        assert f.size == 2049 and f[1] == 1.0
        first = round((stamp - START_NS) * SAMPLE_RATE_HZ * 1e-9) + 4096 - 18432   # first sample of the buffer
        record = x[first:first + 18432]
        check_estimate(f, np.asarray(msg.psd_m2_per_hz), float(np.var(record)))
        s = spectra[stamp]
        check_amplitude(np.asarray(s.frequencies_hz),
                        np.asarray(s.displacement_m.real) + 1j * np.asarray(s.displacement_m.imag), stamp)
    # hub/force_psd: one per PSD, stamps and frame kept, total = |H|^2 S with H from `tyre-wave stiffness`
    h = _stiffness_cli_transfer(np.asarray(chain.got['psd'][0].frequencies_hz))
    force = {stamp_of(m): m for m in chain.got['force_psd']}
    assert set(force) == set(psds)
    for stamp, msg in force.items():
        assert msg.header.frame_id == 'front_left'
        f, fields = hub_force_psd_from_msg(msg)
        np.testing.assert_array_equal(f, np.asarray(psds[stamp].frequencies_hz))
        s = np.asarray(psds[stamp].psd_m2_per_hz)
        np.testing.assert_allclose(fields['total_n2_per_hz'], np.abs(h) ** 2 * s, rtol=1e-9, atol=0)
        with np.errstate(divide='ignore'):
            np.testing.assert_allclose(fields['total_level_db'], 10 * np.log10(fields['total_n2_per_hz']),
                                       rtol=1e-12)
        assert np.all(fields['total_n2_per_hz'][1:] > 0)
    assert {stamp_of(m) for m in chain.got['force_spectrum']} == set(spectra)


def _estimator_status(ros: RosClient, predicate) -> dict[str, str]:
    ros.watch_diagnostics()
    prefix = f'{NS}/spectrum_estimator_node:'
    found: list[dict[str, str]] = []

    def check() -> bool:
        while ros.diagnostics:
            status = ros.diagnostics.pop(0)
            if status.name.startswith(prefix) and predicate(status_values(status)):
                found.append(status_values(status))
        return bool(found)

    ros.spin_until(check, 20.0, 'estimator diagnostics matching the expectation')
    return found[-1]


def test_gaps_rate_changes_and_bad_chunks_are_counted_and_never_estimated(ros, chain, estimator):
    ros.watch_diagnostics()
    ros.diagnostics.clear()
    before = _estimator_status(ros, lambda v: True)
    base = START_NS + 10**12
    x = np.zeros(1000)
    chain.clear()
    for msg in (samples_message(base, SAMPLE_RATE_HZ, x, 'gappy'),
                samples_message(base + 10**9, SAMPLE_RATE_HZ, x, 'gappy'),          # 1 s gap
                samples_message(base + 2 * 10**9, 2 * SAMPLE_RATE_HZ, x, 'gappy'),  # new rate
                samples_message(base + 3 * 10**9, SAMPLE_RATE_HZ, [0.0, float('nan')], 'gappy'),
                samples_message(base + 4 * 10**9, 0.0, x, 'gappy'),
                samples_message(base + 5 * 10**9, -4096.0, x, 'gappy'),
                samples_message(base + 6 * 10**9, SAMPLE_RATE_HZ, [], 'gappy')):
        chain.pub.publish(msg)

    def counted(v: dict[str, str]) -> bool:
        return (int(v['chunks_received']) >= int(before['chunks_received']) + 7
                and int(v['chunks_rejected']) == int(before['chunks_rejected']) + 4)

    values = _estimator_status(ros, counted)
    assert int(values['restarts_gap']) == int(before['restarts_gap']) + 1
    assert int(values['restarts_rate_change']) == int(before['restarts_rate_change']) + 1
    assert 'empty' in values['last_warning'], values['last_warning']
    assert 'gappy: 8192 Hz' in values['streams']          # the rate of the last chunk accepted
    ros.spin_for(0.3)
    assert not any(chain.got.values()), 'nothing may be estimated from a broken stream'
    assert estimator.proc.poll() is None
    out = estimator.output()
    assert 'a gap of 0.75' in out and 'buffer restarted' in out, out     # the first warning (then throttled)


def test_bad_displacement_psd_is_counted_by_the_tyre_node_and_a_good_one_still_answered(ros, chain, tyre_node):
    from builtin_interfaces.msg import Time
    from std_msgs.msg import Header

    from tyre_wave_interfaces.msg import DisplacementPsd

    def psd(f, s, sec):
        return DisplacementPsd(header=Header(stamp=Time(sec=sec, nanosec=5), frame_id='manual'),
                               frequencies_hz=[float(v) for v in f], psd_m2_per_hz=[float(v) for v in s],
                               averages=0, window='')

    status, before = ros.wait_diagnostics(NS, lambda v: True)
    chain.clear()
    for msg in (psd([10.0, 20.0], [1e-6, -1e-9], 1), psd([10.0, 20.0], [1e-6, float('nan')], 2),
                psd([10.0, 20.0], [1e-6], 3), psd([], [], 4), psd([10.0, -1.0], [1e-6, 1e-6], 5),
                psd([10.0, 20.0], [1e-6, 1e-300 * 1e300 * 1e300], 6)):
        chain.psd_pub.publish(msg)
    chain.psd_pub.publish(psd([10.0, 100.0], [1e-6, 1e-8], 7))
    ros.spin_until(lambda: chain.got['force_psd'], 20.0, 'the answer to the valid PSD')
    _, values = ros.wait_diagnostics(NS, lambda v: int(v['psds_rejected']) >= int(before['psds_rejected']) + 6)
    assert int(values['psds_rejected']) == int(before['psds_rejected']) + 6
    ros.spin_for(0.3)
    [answer] = chain.got['force_psd']
    assert answer.header.stamp.sec == 7 and answer.header.frame_id == 'manual'
    assert tyre_node.proc.poll() is None


def test_estimator_parameters_are_validated_as_a_whole(ros, chain):
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.parameter import Parameter, parameter_value_to_python

    name = qualified(NS, 'spectrum_estimator_node')

    def set_(**values):
        params = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        return list(ros.call(SetParameters, f'{name}/set_parameters', SetParameters.Request(parameters=params))
                    .results)

    def get(*names):
        response = ros.call(GetParameters, f'{name}/get_parameters', GetParameters.Request(names=list(names)))
        return [parameter_value_to_python(v) for v in response.values]

    [r] = set_(overlap=1.0)
    assert not r.successful
    [r] = set_(window='kaiser')
    assert not r.successful and 'kaiser' in r.reason and 'hann' in r.reason
    [r] = set_(segment_length=1 << 21)                      # with 8 averages the buffer is too big
    assert not r.successful and 'buffer' in r.reason, r.reason
    assert get('segment_length', 'overlap', 'window') == [4096, 0.5, 'hann']
    [r] = set_(segment_length=1024)
    assert r.successful, r.reason
    try:
        chain.clear()
        chain.stream(sine_plus_noise(3 * 4096 + 1000), start_ns=START_NS + 2 * 10**12, frame='short')
        ros.spin_until(lambda: chain.got['psd'], 20.0, 'an estimate with the new settings')
        assert len(chain.got['psd'][0].frequencies_hz) == 513
    finally:
        [r] = set_(segment_length=4096)
        assert r.successful, r.reason


def _refused_line(proc: EstimatorProcess) -> str:
    """Wait for the estimator to stop; assert exit code 2 with one line and no traceback; return the line."""
    try:
        rc = proc.proc.wait(30)
        out = proc.output()
    finally:
        proc.stop()
        proc.stdout_path.unlink(missing_ok=True)
    lines = [line for line in out.splitlines() if line.strip()]
    assert rc == 2 and len(lines) == 1 and 'Traceback' not in out, out
    return lines[0]


@pytest.mark.parametrize(('args', 'text'), [
    (['-p', 'segment_length:=2'], "parameter 'segment_length': value 2 is not allowed"),
    (['-p', 'window:=kaiser'], "parameter 'window': value 'kaiser' is not allowed"),
    (['-p', 'no_such_thing:=1'], "unknown parameter(s) 'no_such_thing'"),
    (['-p', 'segment_length:=2097152'], 'needs a buffer of'),
])
def test_bad_start_up_parameters_stop_the_estimator_with_one_line(ros_domain_id, args, text):
    line = _refused_line(EstimatorProcess(args))
    assert text in line, line


_LATE_SIGNAL = '''
import signal, sys
from rclpy.executors import ExternalShutdownException
import tyre_wave_ros.ros.estimator_node as est

def spin(node, executor=None):              # the context shut down by a signal
    raise ExternalShutdownException()

original = est.SpectrumEstimatorNode.destroy_node

def destroy_node(self):                      # the signal passed on by rclpy's handler arrives only now
    handler = signal.getsignal(signal.SIGINT)
    if callable(handler):                    # as Python delivers it (nothing happens for SIG_IGN)
        handler(signal.SIGINT, None)
    return original(self)

est.rclpy.spin = spin
est.SpectrumEstimatorNode.destroy_node = destroy_node
code = est.main(['spectrum_estimator_node', '--ros-args', '-r', '__ns:=/late_signal'])
# From here on, what is left is the interpreter's exit: a further signal must not kill it (it resets Python
# handlers to the default, so a Ctrl-C then died of SIGINT, exit code -2 under ros2 launch).
print('ignored after main:', all(signal.getsignal(s) is signal.SIG_IGN for s in (signal.SIGINT, signal.SIGTERM)))
sys.exit(code)
'''


def test_a_signal_handled_late_does_not_kill_the_estimator_in_its_shutdown(ros_domain_id):
    """After rclpy.init the estimator's own SIGINT handler must not raise.

    rclpy's handler shuts the context down and passes the signal on to the Python handler; with Python's
    default one, a KeyboardInterrupt fired wherever the main thread was, under ``ros2 launch`` in
    ``destroy_node``: a traceback and "process has died [... exit code -2]" for every estimator on Ctrl-C
    (seen with the real launch). Here that late delivery is made deterministic. And once main returns,
    SIGINT and SIGTERM stay ignored: a second Ctrl-C (the terminal's, then launch's own) during the
    interpreter's exit killed two of four estimators with exit code -2 (real launch, three runs clean after).
    """
    import subprocess
    import sys

    run = subprocess.run([sys.executable, '-c', _LATE_SIGNAL], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0 and 'Traceback' not in run.stderr, run.stdout + run.stderr
    assert 'ignored after main: True' in run.stdout, run.stdout + run.stderr


def test_a_bare_estimator_block_in_a_namespace_is_refused_not_ignored(ros_domain_id, tmp_path):
    """A block keyed ``spectrum_estimator_node:`` reaches only the root namespace: in a wheel's, defaults ran."""
    path = tmp_path / 'estimator.yaml'
    path.write_text('spectrum_estimator_node:\n  ros__parameters:\n    segment_length: 2048\n')
    line = _refused_line(EstimatorProcess(['--params-file', str(path)], '/front_left'))
    assert str(path) in line and "'spectrum_estimator_node'" in line, line
    assert '"/**/spectrum_estimator_node:"' in line and '"/front_left/spectrum_estimator_node:"' in line, line
