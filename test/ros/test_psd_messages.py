"""The new interfaces: built, registered in the typestore, hashes as rosidl's, wire compatible, validated."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from helpers.paths import REPO
from tyre_wave_ros.bag.typestore import (
    DISPLACEMENT_PSD,
    DISPLACEMENT_SAMPLES,
    HUB_FORCE_PSD,
    HUB_FORCE_SAMPLES,
    MESSAGE_FILES,
    typestore,
)
from tyre_wave_ros.ros.conversions import SpectrumError
from tyre_wave_ros.ros.psd_conversions import HUB_FORCE_PSD_FIELDS, displacement_psd_from_msg

MSG_DIR = REPO / 'tyre_wave_interfaces' / 'msg'


def test_every_message_file_is_built_and_registered():
    files = sorted(p.name for p in MSG_DIR.glob('*.msg'))
    assert sorted(MESSAGE_FILES) == files
    cmake = (REPO / 'tyre_wave_interfaces' / 'CMakeLists.txt').read_text()
    assert all(f'"msg/{name}"' in cmake for name in files)
    store = typestore()
    for name in (DISPLACEMENT_SAMPLES, DISPLACEMENT_PSD, HUB_FORCE_PSD, HUB_FORCE_SAMPLES):
        assert name in store.fielddefs


def test_hub_force_psd_has_one_field_per_hub_force_spectrum_component():
    spectrum = [line.split()[1] for line in (MSG_DIR / 'HubForceSpectrum.msg').read_text().splitlines()
                if line.startswith('ComplexSpectrum ')]
    psd = [line.split()[1] for line in (MSG_DIR / 'HubForcePsd.msg').read_text().splitlines()
           if line.startswith('float64[] ')]
    assert [n.removesuffix('_n') + '_n2_per_hz' for n in spectrum] == [f for f, _ in HUB_FORCE_PSD_FIELDS]
    assert psd == (['frequencies_hz'] + [f for f, _ in HUB_FORCE_PSD_FIELDS]
                   + ['total_level_db', 'total_level_db_lower', 'total_level_db_upper'])


@pytest.mark.parametrize('name', [DISPLACEMENT_SAMPLES, DISPLACEMENT_PSD, HUB_FORCE_PSD, HUB_FORCE_SAMPLES])
def test_type_hash_equals_rosidl(name):
    generated = Path(sys.prefix) / 'share' / 'tyre_wave_interfaces' / 'msg' / (name.rsplit('/', 1)[1] + '.json')
    if not generated.is_file():
        pytest.skip('tyre_wave_interfaces is not built into this interpreter')
    hashes = json.loads(generated.read_text())['type_hashes']
    rosidl = next(h['hash_string'] for h in hashes if h['type_name'] == name)
    assert typestore().hash_rihs01(name) == rosidl


def _over_dds(context: object, messages: list[object]) -> list[bytes]:
    """Publish ``messages`` from one rclpy node and return the bytes a raw subscription takes, in order.

    These are the bytes of the wire, which ``ros2 bag record`` stores. (``rclpy.serialization.serialize_message``
    is not used: Fast DDS's ``rmw_serialize`` of Jazzy sizes its buffer by its estimate of the serialized size, so
    the buffer can end in bytes after the message, which rosbags refuses as a size mismatch.)
    """
    import time

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    node = rclpy.create_node('wire_check', context=context, start_parameter_services=False)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    qos = QoSProfile(depth=len(messages), reliability=ReliabilityPolicy.RELIABLE)
    got: list[tuple[int, bytes]] = []
    try:
        publishers = []
        for k, message in enumerate(messages):
            topic = f'wire_check_{k}'
            publishers.append(node.create_publisher(type(message), topic, qos))
            node.create_subscription(type(message), topic, lambda raw, k=k: got.append((k, raw)), qos, raw=True)
        deadline = time.monotonic() + 20.0
        while any(p.get_subscription_count() == 0 for p in publishers) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        for publisher, message in zip(publishers, messages, strict=True):
            publisher.publish(message)
        while len(got) < len(messages) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        node.destroy_node()
    assert len(got) == len(messages), f'{len(got)} of {len(messages)} messages arrived'
    return [raw for _, raw in sorted(got)]


def test_rclpy_and_rosbags_agree_on_the_wire(rclpy_context):
    from std_msgs.msg import Header

    from tyre_wave_interfaces.msg import DisplacementPsd, DisplacementSamples, HubForcePsd, HubForceSamples
    from tyre_wave_ros.ros.psd_conversions import fill_displacement_psd, fill_hub_force_psd

    store = typestore()
    header = Header(frame_id='rear_right')
    header.stamp.sec, header.stamp.nanosec = 12, 34
    samples = DisplacementSamples(header=header, sample_rate_hz=4096.0, displacement_m=[1e-3, -2e-3, 0.5e-3])
    psd = fill_displacement_psd(DisplacementPsd(), header, np.array([0.0, 1.0]), np.array([0.0, 2e-9]), 8, 'hann')
    parts = {c: np.array([1.0, 2.0]) * (k + 1) for k, (_, c) in enumerate(HUB_FORCE_PSD_FIELDS)}
    force = fill_hub_force_psd(HubForcePsd(), header, np.array([1.0, 2.0]), parts)
    banded = fill_hub_force_psd(HubForcePsd(), header, np.array([1.0, 2.0]), parts)
    banded.total_level_db_lower, banded.total_level_db_upper, banded.band_confidence = [-1.0, 2.0], [1.0, 4.0], 0.95
    time_samples = HubForceSamples(header=header, sample_rate_hz=1.0e4, total_n=[3.0, -1.5],
                                   contact_patch_n=[1.0, -0.5], free_belt_n=[2.0, -1.0])
    raw = _over_dds(rclpy_context, [samples, psd, force, banded, time_samples, HubForcePsd()])
    back = store.deserialize_cdr(raw[0], DISPLACEMENT_SAMPLES)
    assert back.sample_rate_hz == 4096.0 and list(back.displacement_m) == [1e-3, -2e-3, 0.5e-3]
    back = store.deserialize_cdr(raw[1], DISPLACEMENT_PSD)
    assert (back.averages, back.window, list(back.psd_m2_per_hz)) == (8, 'hann', [0.0, 2e-9])
    back = store.deserialize_cdr(raw[2], HUB_FORCE_PSD)
    assert list(back.free_belt_n2_per_hz) == [3.0, 6.0] and back.header.frame_id == 'rear_right'
    np.testing.assert_allclose(back.total_level_db, [0.0, 10 * np.log10(2.0)])
    assert (back.total_level_db_lower.size, back.total_level_db_upper.size, back.band_confidence) == (0, 0, 0.0)
    back = store.deserialize_cdr(raw[3], HUB_FORCE_PSD)
    assert (list(back.total_level_db_lower), list(back.total_level_db_upper), back.band_confidence) == \
        ([-1.0, 2.0], [1.0, 4.0], 0.95)
    back = store.deserialize_cdr(raw[4], HUB_FORCE_SAMPLES)
    assert (back.sample_rate_hz, list(back.total_n), list(back.free_belt_n), back.circumferential_n.size) == \
        (1.0e4, [3.0, -1.5], [2.0, -1.0], 0)
    assert store.deserialize_cdr(raw[5], HUB_FORCE_PSD).band_confidence == 0.0
    # ... and rosbags' own serialization is byte for byte what rclpy puts on the wire.
    assert bytes(store.serialize_cdr(store.deserialize_cdr(raw[3], HUB_FORCE_PSD), HUB_FORCE_PSD)) == raw[3]


@pytest.mark.parametrize(('f', 's', 'text'), [
    ([], [], 'frequencies_hz is empty'),
    ([1.0, 2.0], [1.0], 'psd_m2_per_hz has 1 values but frequencies_hz has 2'),
    ([1.0, 2.0], [1.0, -1.0], r'psd_m2_per_hz\[1\] = -1.0'),
    ([1.0, 2.0], [float('inf'), 1.0], r'psd_m2_per_hz\[0\] = inf'),
    ([1.0, float('nan')], [1.0, 1.0], r'frequencies_hz\[1\] = nan'),
])
def test_displacement_psd_validation_names_the_field(f, s, text):
    with pytest.raises(SpectrumError, match=text):
        displacement_psd_from_msg(SimpleNamespace(frequencies_hz=f, psd_m2_per_hz=s))
    with pytest.raises(SpectrumError, match='at most 1'):
        displacement_psd_from_msg(SimpleNamespace(frequencies_hz=[1.0, 2.0], psd_m2_per_hz=[1.0, 1.0]), 1)


def test_the_nodes_and_the_cli_do_not_import_scipy_signal():
    """scipy.signal costs 1-2 s of start-up; only offline estimates (welch_psd, coherence) need it."""
    import subprocess
    import sys

    code = ('import sys, tyre_wave_ros.ros.tyre_node, tyre_wave_ros.ros.estimator_node, tyre_wave_ros.bag.validate\n'
            'from tyre_wave_ros.cli.main import build_parser\n'
            'build_parser()\n'
            'print("scipy.signal" in sys.modules)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=120)
    assert out.stdout.strip().splitlines()[-1] == 'False', out.stdout + out.stderr
