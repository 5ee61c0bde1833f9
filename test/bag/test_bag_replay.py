"""``tyre-wave replay`` against the real node over DDS: answers equal the library's, one per input, stamps kept."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from helpers.bag import cli, cplx, make_bag, read_topic, stamp
from helpers.paths import DEFAULT_CONFIG
from tyre_wave_ros.model.hubforce import hub_force_spectrum, hub_force_transfer
from tyre_wave_ros.model.parameters import default_tyre
from tyre_wave_ros.ros.conversions import HUB_FORCE_FIELDS

pytestmark = pytest.mark.ros

INPUT = '/contact_patch/displacement_spectrum'

#: The answers are compared with the exact library to 1e-9: keep the node's certified surrogate (1e-7) off.
EXACT = ('-p', 'surrogate.enabled:=false')


def _check_answers(source_bag, record, namespace, expected_stamps):
    """Every recorded input has exactly one answer equal to transfer x displacement, with the input's header."""
    sent = read_topic(record, f'{namespace}{INPUT}')
    answers = read_topic(record, f'{namespace}/hub/force_spectrum')
    assert [stamp(m) for _, m in sent] == expected_stamps
    by_stamp = {}
    for _, a in answers:
        by_stamp.setdefault((stamp(a), a.header.frame_id), []).append(a)
    assert len(answers) == len(sent)
    originals = {stamp(m): m for _, m in read_topic(source_bag, INPUT)}
    tyre = default_tyre()
    for _, msg in sent:
        original = originals[stamp(msg)]
        np.testing.assert_array_equal(cplx(msg.displacement_m), cplx(original.displacement_m))
        [answer] = by_stamp[(stamp(msg), msg.header.frame_id)]
        f = np.asarray(msg.frequencies_hz)
        np.testing.assert_array_equal(np.asarray(answer.frequencies_hz), f)
        want = hub_force_spectrum(hub_force_transfer(tyre, f), cplx(msg.displacement_m))
        for field, attr in HUB_FORCE_FIELDS:
            np.testing.assert_allclose(cplx(getattr(answer, field)), getattr(want, attr), rtol=1e-9, atol=1e-300,
                                       err_msg=field)


def test_replay_as_fast_as_possible_records_one_answer_per_input(tmp_path, start_node):
    bag = make_bag(tmp_path / 'example', 'sqlite3', messages=25, bins=128)
    params = tmp_path / 'any_namespace.yaml'     # keyed "/**" so that the node in /bagtest takes it
    params.write_text(DEFAULT_CONFIG.read_text().replace('tyre_wave_node:\n', '/**:\n', 1))
    proc = start_node('--params-file', str(params), *EXACT, namespace='/bagtest')
    record = tmp_path / 'record'
    try:
        rc = cli('replay', bag, '--namespace', '/bagtest', '--rate', '0', '--record-out', record, '--wait', '30')
    finally:
        assert proc.stop() == 0, proc.output()
    assert rc == 0, proc.output()
    expected = [stamp(m) for _, m in read_topic(bag, INPUT)]
    _check_answers(bag, record, '/bagtest', expected)


def test_replay_time_window_at_rate_from_mcap(tmp_path, start_node):
    bag = make_bag(tmp_path / 'example', 'mcap', messages=20, bins=32)
    proc = start_node('--params-file', str(DEFAULT_CONFIG), *EXACT)
    record = tmp_path / 'record'
    try:
        # Messages every 0.1 s: [0.5 s, 1.5 s) holds numbers 5 to 14; at rate 20 that takes 0.05 s.
        rc = cli('replay', bag, '--rate', '20', '--start', '0.5', '--duration', '1.0', '--record-out', record,
                 '--storage', 'mcap')
    finally:
        assert proc.stop() == 0, proc.output()
    assert rc == 0, proc.output()
    assert next(p.suffix for p in record.iterdir() if p.name != 'metadata.yaml') == '.mcap'
    expected = [stamp(m) for _, m in read_topic(bag, INPUT)][5:15]
    _check_answers(bag, record, '', expected)


class _FakeNode:
    """A stand-in for the node that answers every input twice (with the input's header), in a thread."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from tyre_wave_interfaces.msg import DisplacementSpectrum, HubForceSpectrum

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node('fake_tyre_wave_node', context=self.context, start_parameter_services=False)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        pub = self.node.create_publisher(HubForceSpectrum, 'hub/force_spectrum', qos)

        def answer(msg: DisplacementSpectrum) -> None:
            for _ in range(2):
                pub.publish(HubForceSpectrum(header=msg.header, frequencies_hz=msg.frequencies_hz))

        self.node.create_subscription(DisplacementSpectrum, 'contact_patch/displacement_spectrum', answer, qos)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.running = threading.Event()
        self.running.set()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while self.running.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def stop(self) -> None:
        import rclpy

        self.running.clear()
        self.thread.join(5)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def test_replay_detects_duplicate_answers(tmp_path, ros_domain_id):
    bag = make_bag(tmp_path / 'example', 'sqlite3', messages=5, bins=8)
    fake = _FakeNode()
    record = tmp_path / 'record'
    try:
        rc = cli('replay', bag, '--rate', '0', '--record-out', record)
    finally:
        fake.stop()
    assert rc == 1
    # The recording of what happened is still complete: 5 inputs, 10 answers.
    assert len(read_topic(record, INPUT)) == 5
    assert len(read_topic(record, '/hub/force_spectrum')) == 10


def test_replay_skips_a_bad_message_and_converts_float64_multiarray(tmp_path, start_node):
    from rosbags.rosbag2 import Writer

    from tyre_wave_ros.bag.messages import displacement_message
    from tyre_wave_ros.bag.typestore import DISPLACEMENT_SPECTRUM, FLOAT64_MULTI_ARRAY, typestore

    store = typestore()
    t = store.types
    f = np.array([20.0, 80.0, 320.0])
    x = np.array([1e-4, 2e-5 + 1e-5j, 3e-6j])
    bag = tmp_path / 'mixed'
    with Writer(bag, version=9) as writer:
        good = writer.add_connection(INPUT, DISPLACEMENT_SPECTRUM, typestore=store)
        flat = writer.add_connection('/rig/flat', FLOAT64_MULTI_ARRAY, typestore=store)
        for i in range(6):
            ts = 5_000_000_000 + i * 10_000_000
            msg = displacement_message(ts, 'rig', f, x * (i + 1), store)
            if i == 2:
                msg.displacement_m.imag = msg.displacement_m.imag[:2]          # inconsistent lengths
            writer.write(good, ts, store.serialize_cdr(msg, DISPLACEMENT_SPECTRUM))
            layout = t['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0)
            data = np.concatenate([f, (x * (i + 1)).real, (x * (i + 1)).imag])
            writer.write(flat, ts + 1, store.serialize_cdr(t[FLOAT64_MULTI_ARRAY](layout=layout, data=data),
                                                            FLOAT64_MULTI_ARRAY))
    proc = start_node('--params-file', str(DEFAULT_CONFIG), *EXACT)
    try:
        rc_good = cli('replay', bag, '--rate', '0', '--record-out', tmp_path / 'rec_good')
        rc_flat = cli('replay', bag, '--topic', '/rig/flat', '--rate', '0', '--record-out', tmp_path / 'rec_flat')
    finally:
        assert proc.stop() == 0, proc.output()
    assert rc_good == 0 and rc_flat == 0, proc.output()
    expected = [5_000_000_000 + i * 10_000_000 for i in range(6)]
    _check_answers(bag, tmp_path / 'rec_good', '', expected[:2] + expected[3:])
    # Float64MultiArray: sent as DisplacementSpectrum stamped with the record time, empty frame id.
    sent = read_topic(tmp_path / 'rec_flat', INPUT)
    answers = read_topic(tmp_path / 'rec_flat', '/hub/force_spectrum')
    assert [stamp(m) for _, m in sent] == [ts + 1 for ts in expected]
    assert sorted(stamp(a) for _, a in answers) == [ts + 1 for ts in expected]
    transfer = hub_force_transfer(default_tyre(), f)
    for _, a in answers:
        i = (stamp(a) - 5_000_000_001) // 10_000_000
        assert a.header.frame_id == ''
        np.testing.assert_allclose(cplx(a.total_n), transfer.total * x * (i + 1), rtol=1e-9)
