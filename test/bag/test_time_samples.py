"""Time samples in real bags: DisplacementSamples -> time-response -> HubForceSamples, and validate of samples.

Bags are written with rosbags (the package's writer) and read back with it.
The filter (10 kHz, the default tyre) is built once per process (the library
caches the design), so the tests that need it are marked long (a build takes
seconds); the fast ones check the refusals that come before any filter.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from tyre_wave_ros.bag.errors import BagError
from tyre_wave_ros.bag.messages import header_message
from tyre_wave_ros.bag.reader import Bag
from tyre_wave_ros.bag.typestore import DISPLACEMENT_SAMPLES, HUB_FORCE_SAMPLES, typestore
from tyre_wave_ros.bag.writer import atomic_bag_writer
from tyre_wave_ros.cli.main import main

RATE_HZ = 10_000.0
CHUNK = 500
CHUNKS = 40                       # 2 s per stream: several Welch segments of 4096 samples
FRAMES = ('front_left', 'rear_right')
TOPIC = '/contact_patch/displacement_samples'
MEASURED = '/hub/force_samples_measured'


def _displacements(seed: int = 30) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {frame: 1e-3 * rng.standard_normal(CHUNK * CHUNKS) for frame in FRAMES}


def _write_samples_bag(path, displacements, measured=None, bad_rate_index=None) -> None:
    """Write both streams chunk by chunk, interleaved; ``measured``: {frame: [HubForceSamples per chunk]}."""
    store = typestore()
    with atomic_bag_writer(path) as writer:
        conn = writer.add_connection(TOPIC, DISPLACEMENT_SAMPLES, typestore=store)
        meas = writer.add_connection(MEASURED, HUB_FORCE_SAMPLES, typestore=store) if measured else None
        for i in range(CHUNKS):
            for k, frame in enumerate(FRAMES):
                stamp = 10**9 + round(i * CHUNK * 1e9 / RATE_HZ)
                rate = 0.0 if (i, k) == bad_rate_index else RATE_HZ
                msg = store.types[DISPLACEMENT_SAMPLES](
                    header=header_message(store, stamp, frame), sample_rate_hz=rate,
                    displacement_m=displacements[frame][i * CHUNK:(i + 1) * CHUNK])
                writer.write(conn, stamp + k, store.serialize_cdr(msg, DISPLACEMENT_SAMPLES))
                if meas is not None:
                    writer.write(meas, stamp + k, store.serialize_cdr(measured[frame][i], HUB_FORCE_SAMPLES))


def _read(path, topic):
    with Bag(path) as bag:
        t = bag.topic(topic, (HUB_FORCE_SAMPLES, DISPLACEMENT_SAMPLES))
        return [bag.deserialize(raw, t.msgtype) for _, _, _, raw in bag.messages([t])]


@pytest.fixture(scope='module')
def predicted():
    """Return the library's prediction of each chunk of each stream: {frame: [(chunk, HubForceSamples)]}."""
    from tyre_wave_ros.bag.time_samples import SampleChunk, StreamFilters
    from tyre_wave_ros.model.parameters import default_tyre

    filters = StreamFilters(default_tyre())
    x = _displacements()
    out = {frame: [] for frame in FRAMES}
    for i in range(CHUNKS):
        for frame in FRAMES:
            chunk = SampleChunk(i, 0, 10**9 + round(i * CHUNK * 1e9 / RATE_HZ), frame, RATE_HZ,
                                x[frame][i * CHUNK:(i + 1) * CHUNK])
            out[frame].append((chunk, filters.process(chunk)[0]))
    assert filters.restarts_gap == filters.restarts_rate_change == 0
    return out


def _measured(predicted, noise: float = 0.0, seed: int = 7) -> dict:
    from tyre_wave_ros.bag.time_samples import force_samples_message

    store = typestore()
    rng = np.random.default_rng(seed)
    out = {}
    for frame, items in predicted.items():
        rms = np.sqrt(np.mean(np.concatenate([s.total for _, s in items]) ** 2))
        out[frame] = []
        for chunk, samples in items:
            msg = force_samples_message(store, chunk, samples)
            if noise:
                msg.total_n = msg.total_n + noise * rms * rng.standard_normal(msg.total_n.size)
            out[frame].append(msg)
    return out


@pytest.mark.long
def test_time_response_of_a_bag_round_trips(tmp_path, predicted, capsys):
    _write_samples_bag(tmp_path / 'in', _displacements())
    assert main(['time-response', str(tmp_path / 'in'), '--out', str(tmp_path / 'out')]) == 0, \
        capsys.readouterr().err
    inputs = _read(tmp_path / 'in', TOPIC)
    outputs = _read(tmp_path / 'out' / 'force_samples', '/hub/force_samples')
    assert len(outputs) == len(inputs) == CHUNKS * len(FRAMES)
    counters = {frame: 0 for frame in FRAMES}
    for msg_in, msg_out in zip(inputs, outputs, strict=True):
        frame = msg_in.header.frame_id
        assert msg_out.header.frame_id == frame and msg_out.header.stamp == msg_in.header.stamp
        assert msg_out.sample_rate_hz == RATE_HZ and msg_out.total_n.size == msg_in.displacement_m.size
        expected = predicted[frame][counters[frame]][1]
        counters[frame] += 1
        np.testing.assert_array_equal(msg_out.total_n, expected.total)     # same code, same chunks
        np.testing.assert_array_equal(msg_out.free_belt_n, expected.free_belt)
    csv_lines = (tmp_path / 'out' / 'force_samples.csv').read_text().splitlines()
    assert csv_lines[0].startswith('frame_id,time_s,displacement_m,contact_patch_n')
    assert csv_lines[0].endswith(',total_n') and len(csv_lines) == 1 + CHUNK * CHUNKS * len(FRAMES)
    assert (tmp_path / 'out' / 'force_samples.png').stat().st_size > 1000


@pytest.mark.long
def test_validate_of_the_own_prediction_and_of_a_noisy_one(tmp_path, predicted, capsys):
    x = _displacements()
    _write_samples_bag(tmp_path / 'same', x, _measured(predicted))
    assert main(['validate', str(tmp_path / 'same'), '--topic', TOPIC, '--out', str(tmp_path / 'v1')]) == 0, \
        capsys.readouterr().err
    report = json.loads((tmp_path / 'v1' / 'report.json').read_text())
    assert report['compared'] == CHUNKS * len(FRAMES) and report['measured_topic'] == MEASURED
    assert report['overall']['relative_rms_error'] < 1e-12
    assert report['overall']['coherence_mean'] > 1 - 1e-9
    assert len(_read(tmp_path / 'v1' / 'predictions', '/hub/force_samples')) == CHUNKS * len(FRAMES)
    bands = (tmp_path / 'v1' / 'bands.csv').read_text().splitlines()
    assert len(bands) > 1 + 2 * 15                     # 20 Hz .. 1.6 kHz at least, for both streams
    assert all(abs(float(row.split(',')[-1])) < 1e-9 for row in bands[1:])

    _write_samples_bag(tmp_path / 'noisy', x, _measured(predicted, noise=0.05))
    assert main(['validate', str(tmp_path / 'noisy'), '--topic', TOPIC, '--measured-topic', MEASURED,
                 '--out', str(tmp_path / 'v2')]) == 0, capsys.readouterr().err
    noisy = json.loads((tmp_path / 'v2' / 'report.json').read_text())['overall']
    assert 0.04 < noisy['relative_rms_error'] < 0.06, noisy        # 5 % white noise of the rms
    assert noisy['coherence_mean'] < 0.999, noisy


def test_validate_of_samples_without_a_measured_topic_is_refused(tmp_path):
    from tyre_wave_ros.bag.time_samples import validate_samples_bag
    from tyre_wave_ros.model.parameters import default_tyre

    _write_samples_bag(tmp_path / 'in', _displacements())
    with pytest.raises(BagError, match='needs a measured HubForceSamples topic'):
        validate_samples_bag(tmp_path / 'in', default_tyre(), tmp_path / 'out', topic=TOPIC)
    assert not (tmp_path / 'out').exists()


def test_a_bad_chunk_in_the_bag_stops_time_response_in_one_line(tmp_path, capsys):
    _write_samples_bag(tmp_path / 'in', _displacements(), bad_rate_index=(3, 1))
    assert main(['time-response', str(tmp_path / 'in'), '--out', str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'message 7' in err and 'sample_rate_hz = 0.0' in err, err
    assert not (tmp_path / 'out').exists()
