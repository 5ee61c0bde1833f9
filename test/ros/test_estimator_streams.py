"""The estimator's streams over real DDS: idle frame ids expire, refused chunks take no place, a fuzz never wedges it.

``spectrum_estimator_node`` estimates at most 64 frame ids at once.  It used
to keep every frame id it had ever seen, so after 64 (even of refused chunks,
even silent for minutes) every new one was refused until a restart.  Now a
refused chunk opens no stream, and a stream without an accepted chunk for
``stream_idle_s`` is forgotten (``streams_expired`` on ``/diagnostics``).

One estimator (real executable, namespace ``/streams_test``, small Welch
settings so that a PSD needs 640 samples) serves the module.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from helpers.estimator import EstimatorProcess, samples_message, stamp_of
from helpers.node import RosClient, qualified, status_values, stop_process

pytestmark = [pytest.mark.ros, pytest.mark.long]

NS = '/streams_test'
RATE_HZ = 4096.0
#: Welch settings of the module's estimator: buffer 256 + 3 x 128 = 640 samples, an estimate every 128.
SETTINGS = {'segment_length': 256, 'overlap': 0.5, 'averages': 4, 'hop': 128, 'max_chunk_samples': 1024}
BUFFER = 640
IDLE_S = 2.0
START_NS = 1_767_225_600 * 1_000_000_000


@pytest.fixture(scope='module')
def estimator(ros_domain_id):
    args = ['-p', 'diagnostics_period_s:=0.2', '-p', f'stream_idle_s:={IDLE_S}']
    for name, value in SETTINGS.items():
        args += ['-p', f'{name}:={value}']
    proc = EstimatorProcess(args, NS)
    try:
        yield proc
    finally:
        stop_process(proc)


class Link:
    """A sample publisher and a PSD subscriber of the module's estimator, and its diagnostics."""

    def __init__(self, ros: RosClient, proc: EstimatorProcess) -> None:
        from tyre_wave_interfaces.msg import DisplacementPsd, DisplacementSamples
        from tyre_wave_ros.ros.qos import estimator_qos

        self.ros = ros
        self.psds: list = []
        qos = estimator_qos(1000)
        self.pub = ros.node.create_publisher(DisplacementSamples, qualified(NS, 'contact_patch/displacement_samples'),
                                             qos)
        ros.node.create_subscription(DisplacementPsd, qualified(NS, 'contact_patch/displacement_psd'),
                                     self.psds.append, qos)
        ros.watch_diagnostics()
        ros.spin_until(lambda: self.pub.get_subscription_count() > 0 or proc.proc.poll() is not None, 30.0,
                       'the estimator to subscribe')
        assert proc.proc.poll() is None, proc.output()
        # Our PSD subscription may match the estimator's publisher a moment after its subscription matched ours.
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            frame = f'warm_up_{time.monotonic_ns()}'
            self.stream(np.zeros(BUFFER), frame, START_NS)
            end = time.monotonic() + 2.0
            while time.monotonic() < end and not self.psds_of(frame):
                ros.executor.spin_once(timeout_sec=0.05)
            if self.psds_of(frame):
                return
        raise AssertionError('no PSD from the estimator within 30 s')

    def psds_of(self, frame: str) -> list:
        return [m for m in self.psds if m.header.frame_id == frame]

    def send(self, stamp_ns: int, rate_hz: float, values, frame: str) -> None:
        self.pub.publish(samples_message(stamp_ns, rate_hz, values, frame))

    def stream(self, x: np.ndarray, frame: str, start_ns: int, chunk: int = 64) -> None:
        for i in range(0, x.size, chunk):
            self.send(start_ns + int(round(i * 1e9 / RATE_HZ)), RATE_HZ, x[i:i + chunk], frame)

    def status(self, predicate=lambda v: True, timeout_s: float = 20.0) -> dict[str, str]:
        """Return the values of an estimator status published from now on that satisfy ``predicate``."""
        prefix = f'{NS}/spectrum_estimator_node:'
        found: list[dict[str, str]] = []
        self.ros.diagnostics.clear()

        def check() -> bool:
            while self.ros.diagnostics:
                status = self.ros.diagnostics.pop(0)
                if status.name.startswith(prefix) and predicate(status_values(status)):
                    found.append(status_values(status))
            return bool(found)

        self.ros.spin_until(check, timeout_s, 'estimator diagnostics matching the expectation')
        return found[-1]


@pytest.fixture(scope='module')
def link(estimator):
    ros = RosClient('estimator_streams_test')
    try:
        yield Link(ros, estimator)
    finally:
        ros.close()


def _offline(chunks: list[tuple[int, float, np.ndarray]]) -> tuple[list, int]:
    """Return the estimates of one stream of ``chunks`` (stamp, rate, samples) as the node makes them, and restarts."""
    from tyre_wave_ros.signal import ChunkError, StreamingEstimator, WelchSettings

    est = StreamingEstimator(WelchSettings(segment_length=256, overlap=0.5, averages=4), hop=128,
                             max_chunk_samples=SETTINGS['max_chunk_samples'])
    estimates, restarts = [], 0
    for stamp, rate, x in chunks:
        try:
            result = est.push(stamp, rate, x)
        except ChunkError:
            continue
        restarts += result.restart is not None
        estimates += result.estimates
    return estimates, restarts


def _wait_for_psds(link: Link, frame: str, count: int, timeout_s: float = 30.0) -> list:
    link.ros.spin_until(lambda: len(link.psds_of(frame)) >= count, timeout_s,
                        f'{count} PSDs of {frame!r} (got {len(link.psds_of(frame))})')
    link.ros.spin_for(0.3)
    return link.psds_of(frame)


def test_idle_streams_expire_and_make_room_for_new_frame_ids(link, estimator):
    before = link.status(lambda v: v['streams'] == '', timeout_s=10 * IDLE_S + 10)   # earlier streams expired
    base = START_NS + 10**12
    for k in range(64):                                   # 64 live streams
        link.send(base, RATE_HZ, np.zeros(16), f'wheel_{k}')
    link.send(base, RATE_HZ, np.zeros(16), 'wheel_64')    # the 65th: refused while the others are fresh
    values = link.status(lambda v: int(v['chunks_received']) >= int(before['chunks_received']) + 65)
    assert int(values['chunks_rejected']) == int(before['chunks_rejected']) + 1
    assert 'would be stream 65' in values['last_warning'] and 'stream_idle_s' in values['last_warning'], values
    # Silence for longer than stream_idle_s: all 64 are forgotten, and a new frame id gets its PSD.
    values = link.status(lambda v: int(v['streams_expired']) >= int(before['streams_expired']) + 64,
                         timeout_s=10 * IDLE_S + 10)
    assert int(values['streams_expired']) == int(before['streams_expired']) + 64
    assert 'wheel_' not in values['streams'], values['streams']
    x = np.random.default_rng(5).standard_normal(BUFFER + 128) * 1e-4
    link.stream(x, 'late_wheel', base)
    psds = _wait_for_psds(link, 'late_wheel', 2)
    expected, _ = _offline([(base + int(round(i * 1e9 / RATE_HZ)), RATE_HZ, x[i:i + 64])
                            for i in range(0, x.size, 64)])
    assert len(psds) == len(expected) == 2
    for msg, want in zip(psds, expected, strict=True):
        assert stamp_of(msg) == want.stamp_ns
        np.testing.assert_allclose(np.asarray(msg.psd_m2_per_hz), want.psd_m2_per_hz, rtol=1e-12, atol=0)
    assert estimator.proc.poll() is None
    assert f'forgotten after {IDLE_S:g} s without a chunk' in estimator.output()


def test_refused_chunks_of_new_frame_ids_take_no_stream(link):
    """100 refused chunks, each on a frame id never seen, and at once a valid stream on another gets its PSD."""
    before = link.status()
    base = START_NS + 2 * 10**12
    for k in range(100):
        link.send(base, RATE_HZ, [0.0, float('nan')], f'broken_{k}')
    x = np.random.default_rng(6).standard_normal(BUFFER) * 1e-4
    link.stream(x, 'good_wheel', base)
    assert len(_wait_for_psds(link, 'good_wheel', 1)) == 1
    values = link.status(lambda v: int(v['chunks_received']) >= int(before['chunks_received']) + 110)
    assert int(values['chunks_rejected']) == int(before['chunks_rejected']) + 100
    assert 'broken_' not in values['streams'], values['streams']


def _fuzz(seed: int, frame: str, base_ns: int) -> tuple[list[tuple[int, float, list[float], str]], int,
                                                          list[tuple[int, float, np.ndarray]]]:
    """Return a seeded sequence of bad chunks, how many of them the node must refuse, and the target's accepted ones.

    Refused: a NaN, an infinity or a sample beyond 1 km, an empty chunk, a rate of 0, < 0, NaN, inf or
    above 10 MHz, a chunk longer than ``max_chunk_samples``, on the target frame id or on one never seen
    (120 of them, more than the 64 streams). Accepted but discontinuous, on the target: a stamp jumping back
    or ahead, another rate.
    """
    rng = np.random.default_rng(seed)
    chunks, refused, target = [], 0, []
    stamp = base_ns
    for _ in range(300):
        kind = int(rng.integers(10))
        n = int(rng.integers(1, 200))
        x = rng.standard_normal(n) * 1e-4
        where = frame if rng.random() < 0.5 else f'junk_{seed}_{int(rng.integers(120))}'
        rate = RATE_HZ
        if kind == 0:
            x[int(rng.integers(n))] = np.nan
        elif kind == 1:
            x[int(rng.integers(n))] = -np.inf if rng.random() < 0.5 else np.inf
        elif kind == 2:
            x[int(rng.integers(n))] = 10 ** float(rng.uniform(3.1, 300))
        elif kind == 3:
            x = x[:0]
        elif kind == 4:
            rate = float(rng.choice([0.0, -RATE_HZ, np.nan, np.inf, 1e8]))
        elif kind == 5:
            x = rng.standard_normal(SETTINGS['max_chunk_samples'] + 1 + int(rng.integers(100))) * 1e-4
        else:                                             # accepted on the target: a jump of the stamp or the rate
            where = frame
            stamp += int(rng.integers(-10**9, 10**9))
            rate = RATE_HZ if kind < 9 else 2 * RATE_HZ
            target.append((stamp, rate, x))
            chunks.append((stamp, rate, x.tolist(), where))
            continue
        refused += 1
        chunks.append((stamp, rate, x.tolist(), where))
    return chunks, refused, target


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_a_fuzz_of_bad_chunks_then_a_valid_stream_always_gives_its_psd(link, estimator, seed):
    frame = f'fuzzed_{seed}'
    base = START_NS + (10 + seed) * 10**12
    chunks, refused, target = _fuzz(seed, frame, base)
    before = link.status()
    for stamp, rate, values, where in chunks:
        link.send(stamp, rate, values, where)
    start = base + 10**13                                  # the valid stream, far from every fuzzed stamp
    x = np.random.default_rng(100 + seed).standard_normal(BUFFER + 3 * 128) * 1e-4
    valid = [(start + int(round(i * 1e9 / RATE_HZ)), RATE_HZ, x[i:i + 64]) for i in range(0, x.size, 64)]
    for stamp, rate, values in valid:
        link.send(stamp, rate, values, frame)
    estimates, restarts = _offline(target + valid)
    expected = [e for e in estimates if e.stamp_ns >= start]
    assert len(expected) == 4
    psds = [m for m in _wait_for_psds(link, frame, len(estimates)) if stamp_of(m) >= start]
    assert len(psds) == len(expected)
    for msg, want in zip(psds, expected, strict=True):
        assert stamp_of(msg) == want.stamp_ns
        np.testing.assert_array_equal(np.asarray(msg.frequencies_hz), want.frequency_hz)
        np.testing.assert_allclose(np.asarray(msg.psd_m2_per_hz), want.psd_m2_per_hz, rtol=1e-12, atol=0)
    values = link.status(lambda v: int(v['chunks_received']) >= int(before['chunks_received'])
                         + len(chunks) + len(valid))
    assert int(values['chunks_received']) == int(before['chunks_received']) + len(chunks) + len(valid)
    assert int(values['chunks_rejected']) == int(before['chunks_rejected']) + refused
    restarted = (int(values['restarts_gap']) + int(values['restarts_rate_change'])
                 - int(before['restarts_gap']) - int(before['restarts_rate_change']))
    assert restarted == restarts
    assert f'junk_{seed}' not in values['streams'], values['streams']
    assert estimator.proc.poll() is None
