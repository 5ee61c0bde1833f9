"""``tyre-wave make-example-bag`` and ``validate`` on real bags in both storages, checked independently."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from helpers.bag import PERTURBED, cli, cplx, make_bag, read_topic, stamp, third_octave_edges, write_bag
from helpers.paths import DEFAULT_CONFIG, REPO
from tyre_wave_ros.model.hubforce import hub_force_transfer
from tyre_wave_ros.model.parameters import default_tyre

INPUT = '/contact_patch/displacement_spectrum'
MEASURED = '/hub/force_spectrum_measured_synthetic'


@pytest.fixture(scope='module')
def transfers():
    """Nominal and perturbed transfer functions on the example grid, straight from the library."""
    f = np.arange(1, 1025) * 3.125
    nominal = default_tyre()
    return f, hub_force_transfer(nominal, f), hub_force_transfer(nominal.replace(**PERTURBED), f)


@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
def test_example_bag_is_labelled_synthetic_and_self_describing(tmp_path, storage):
    bag = make_bag(tmp_path / 'example', storage, messages=5, bins=32)
    suffix = '.db3' if storage == 'sqlite3' else '.mcap'
    assert [p.suffix for p in bag.iterdir() if p.name != 'metadata.yaml'] == [suffix]
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == storage
    assert info['custom_data']['tyre_wave_ros.synthetic'] == 'true'
    assert 'SYNTHETIC' in info['custom_data']['tyre_wave_ros.description']
    # AnyReader without any typestore: the definitions are embedded in the bag.
    inputs = read_topic(bag, INPUT)
    measured = read_topic(bag, MEASURED)
    assert len(inputs) == len(measured) == 5
    for (t, msg), (_, meas) in zip(inputs, measured, strict=True):
        assert msg.header.frame_id == meas.header.frame_id == 'synthetic_front_left'
        assert stamp(msg) == stamp(meas) == t - 5_000_000        # recorded 5 ms after the stamp
        np.testing.assert_allclose(msg.frequencies_hz, np.arange(1, 33) * 3.125)
        assert len(msg.displacement_m.real) == len(msg.displacement_m.imag) == 32
        total = sum(cplx(getattr(meas, k)) for k in ('contact_patch_n', 'free_belt_n', 'free_acoustic_n',
                                                      'forced_acoustic_n'))
        np.testing.assert_allclose(cplx(meas.total_n), total, rtol=1e-9)


@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
def test_validate_recovers_the_known_perturbation(tmp_path, storage, transfers):
    f, nominal, perturbed = transfers
    bag = make_bag(tmp_path / 'example', storage, messages=16, bins=1024)
    out = tmp_path / 'report'
    assert cli('validate', bag, '--config', DEFAULT_CONFIG, '--out', out) == 0

    # Expected from the library alone: nominal against perturbed tyre on the recorded displacements.
    lower, upper = third_octave_edges()
    inputs = read_topic(bag, INPUT)
    band_nom = np.zeros(lower.size)
    band_pert = np.zeros(lower.size)
    band_w2 = np.zeros(lower.size)      # sum of squared bin energies: the noise's spread (below)
    for _, msg in inputs:
        x = cplx(msg.displacement_m)
        for b in range(lower.size):
            sel = (f >= lower[b]) & (f < upper[b])
            w = np.abs(perturbed.total[sel] * x[sel]) ** 2
            band_nom[b] += np.sum(np.abs(nominal.total[sel] * x[sel]) ** 2)
            band_pert[b] += np.sum(w)
            band_w2[b] += np.sum(w ** 2)
    expected = 10 * np.log10(band_nom.sum() / band_pert.sum())
    assert abs(expected) > 0.5, 'the perturbation must be visible, or this test proves nothing'
    # The synthetic measurement carries complex noise of relative rms 2 % (docs/bags.md): its energy is
    # biased by 10 log10(1 + 0.02**2) and spread by sqrt(2 * 0.02**2 * sum w**2) / sum w (relative).
    sigma2 = 0.02 ** 2
    bias = 10 * np.log10(1 + sigma2)

    def tolerance(w_sum, w2_sum):
        return 4 * (10 / np.log(10)) * np.sqrt(2 * sigma2 * w2_sum) / w_sum + 1e-3

    report = json.loads((out / 'report.json').read_text())
    assert report['counts']['compared'] == 16 and report['counts']['skipped'] == 0
    overall = report['overall']
    tol = tolerance(band_pert.sum(), band_w2.sum())
    assert tol < 0.1 * abs(expected)
    assert overall['level_diff_db'] == pytest.approx(expected - bias, abs=tol)
    for b, name in enumerate(overall['band_diff_db']):
        want = 10 * np.log10(band_nom[b] / band_pert[b]) - bias
        assert overall['band_diff_db'][name] == pytest.approx(want, abs=tolerance(band_pert[b], band_w2[b])), name

    with (out / 'messages.csv').open() as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r['index']) for r in rows] == list(range(16))
    assert {r['status'] for r in rows} == {'compared'}
    with (out / 'bands.csv').open() as fh:
        bands = list(csv.DictReader(fh))
    names = [b['nominal_centre_hz'] for b in bands]
    assert len(names) == 23 and names[0] == '20' and names[-1] == '3150'
    for name in ('spectrum.png', 'third_octave.png', 'level_difference.png'):
        assert (out / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n', name

    # The predictions bag: one per input, same stamps and record times, equal to transfer x displacement.
    predictions = read_topic(out / 'predictions', '/hub/force_spectrum')
    assert len(predictions) == len(inputs)
    assert not [p for p in out.iterdir() if 'partial' in p.name]
    for (t_in, msg), (t_out, pred) in zip(inputs, predictions, strict=True):
        assert t_in == t_out and stamp(pred) == stamp(msg) and pred.header.frame_id == msg.header.frame_id
        x = cplx(msg.displacement_m)
        for field, attr in (('total_n', 'total'), ('contact_patch_n', 'contact_patch'), ('free_belt_n', 'free_belt'),
                            ('free_acoustic_n', 'free_acoustic'), ('forced_acoustic_n', 'forced_acoustic')):
            np.testing.assert_allclose(cplx(getattr(pred, field)), getattr(nominal, attr) * x, rtol=1e-12,
                                       atol=1e-300)
        # Not in the nominal tyre's total, so all zeros (HubForceSpectrum.msg).
        assert not nominal.includes_circumferential
        np.testing.assert_array_equal(cplx(pred.circumferential_n), np.zeros(x.size))


def test_validate_against_the_perturbed_tyre_itself_is_noise_only(tmp_path):
    bag = make_bag(tmp_path / 'example', messages=8, bins=512)
    config = tmp_path / 'perturbed.yaml'
    config.write_text('tyre_wave_node:\n  ros__parameters:\n    pressure_pa: 230000.0\n'
                      '    sidewall:\n      shear_modulus_pa: 3000000.0\n')
    out = tmp_path / 'report'
    assert cli('validate', bag, '--config', config, '--out', out, '--no-plots') == 0
    overall = json.loads((out / 'report.json').read_text())['overall']
    assert abs(overall['level_diff_db']) < 0.02
    assert overall['message_level_diff_max_abs_db'] < 0.1


def test_validate_without_measurements_predicts_only(tmp_path, transfers):
    f, nominal, _ = transfers
    bag = make_bag(tmp_path / 'example', messages=3, bins=1024)
    src = read_topic(bag, INPUT)
    only_inputs = write_bag(tmp_path / 'inputs_only', INPUT, 'tyre_wave_interfaces/msg/DisplacementSpectrum', src)
    out = tmp_path / 'report'
    assert cli('validate', only_inputs, '--out', out) == 0
    report = json.loads((out / 'report.json').read_text())
    assert report['measured_topic'] is None
    assert report['counts']['predicted_only'] == 3 and report['overall'] == {'compared_messages': 0}
    assert len(read_topic(out / 'predictions', '/hub/force_spectrum')) == 3


def test_float64_multiarray_layout(tmp_path):
    """Rigs without custom types: rows [frequencies, real, imag]; stamp = record time."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    t = store.types
    f = np.array([25.0, 100.0, 400.0, 1600.0])
    x = np.array([1e-4 + 2e-5j, 3e-5 - 1e-5j, 2e-6j, 1e-7])
    msgs = []
    for i in range(3):
        layout = t['std_msgs/msg/MultiArrayLayout'](
            dim=[t['std_msgs/msg/MultiArrayDimension'](label='row', size=3, stride=12),
                 t['std_msgs/msg/MultiArrayDimension'](label='frequency', size=4, stride=4)], data_offset=0)
        data = np.concatenate([f, (x * (i + 1)).real, (x * (i + 1)).imag])
        msgs.append((1_000_000_000 + i * 50_000_000, t['std_msgs/msg/Float64MultiArray'](layout=layout, data=data)))
    bag = write_bag(tmp_path / 'flat', '/rig/displacement', 'std_msgs/msg/Float64MultiArray', msgs, store=store)
    out = tmp_path / 'report'
    assert cli('validate', bag, '--topic', '/rig/displacement', '--out', out, '--no-plots') == 0
    preds = read_topic(out / 'predictions', '/hub/force_spectrum')
    transfer = hub_force_transfer(default_tyre(), f)
    assert [stamp(p) for _, p in preds] == [t for t, _ in msgs]
    for i, (_, p) in enumerate(preds):
        np.testing.assert_allclose(cplx(p.total_n), transfer.total * x * (i + 1), rtol=1e-12)


def test_validate_never_imports_rclpy(tmp_path):
    bag = make_bag(tmp_path / 'example', messages=2, bins=16)
    code = ('import sys\nfrom tyre_wave_ros.cli.main import main\n'
            f'rc = main(["validate", {str(bag)!r}, "--out", {str(tmp_path / "r")!r}])\n'
            'assert rc == 0, rc\n'
            'bad = sorted(m for m in sys.modules if m == "rclpy" or m.startswith("rclpy."))\n'
            'assert not bad, bad\n')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, cwd=REPO,
                            env=dict(os.environ), timeout=120)
    assert result.returncode == 0, result.stderr
    assert Path(tmp_path / 'r' / 'report.json').is_file()


def test_pairing_by_stamp_and_frame_in_any_record_order(tmp_path):
    """Measurements recorded before their inputs still pair; unmatched ones on either side are counted."""
    from rosbags.rosbag2 import Writer

    from tyre_wave_ros.bag.messages import displacement_message, hub_force_message
    from tyre_wave_ros.bag.typestore import DISPLACEMENT_SPECTRUM, HUB_FORCE_SPECTRUM, typestore
    from tyre_wave_ros.model.hubforce import hub_force_spectrum

    store = typestore()
    f = np.array([100.0, 200.0, 400.0])
    transfer = hub_force_transfer(default_tyre(), f)
    x = np.array([1e-5, 2e-6j, 1e-6])
    bag = tmp_path / 'pairs'
    stamps = [1_000_000_000 * (10 + i) for i in range(4)]
    with Writer(bag, version=9) as writer:
        d = writer.add_connection(INPUT, DISPLACEMENT_SPECTRUM, typestore=store)
        m = writer.add_connection('/rig/force', HUB_FORCE_SPECTRUM, typestore=store)
        # Measurements of inputs 2, 1, 0 (twice the predicted force: +6.02 dB), recorded before the inputs;
        # one with a frame id no input has; input 3 has none.
        for k, i in enumerate((2, 1, 0)):
            twice = hub_force_spectrum(transfer, 2 * x)
            writer.write(m, 1_000 + k, store.serialize_cdr(hub_force_message(stamps[i], 'wheel', twice, store),
                                                           HUB_FORCE_SPECTRUM))
        writer.write(m, 2_000, store.serialize_cdr(hub_force_message(stamps[0], 'other', twice, store),
                                                   HUB_FORCE_SPECTRUM))
        for st in stamps:
            writer.write(d, st, store.serialize_cdr(displacement_message(st, 'wheel', f, x, store),
                                                    DISPLACEMENT_SPECTRUM))
    out = tmp_path / 'report'
    assert cli('validate', bag, '--measured-topic', '/rig/force', '--out', out, '--no-plots') == 0
    report = json.loads((out / 'report.json').read_text())
    assert report['counts'] == {'inputs': 4, 'compared': 3, 'predicted_only': 1, 'skipped': 0,
                                'skipped_measured': 0, 'unpaired_measured': 1}
    assert report['overall']['level_diff_db'] == pytest.approx(-20 * np.log10(2), abs=1e-9)
    with (out / 'messages.csv').open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r['status'] for r in rows] == ['compared', 'compared', 'compared', 'predicted_only']


def test_message_cells_are_the_per_value_format():
    """messages.csv's six level cells, formatted in one call when finite, equal :func:`_fmt` value by value."""
    import math

    from tyre_wave_ros.bag.report import format_value as _fmt
    from tyre_wave_ros.bag.report import level_cells as _cells
    from tyre_wave_ros.bag.results import MessageRow

    rng = np.random.default_rng(3)
    specials = [math.nan, math.inf, -math.inf, -0.0, 0.0, 1e308, -1e308, 5e-5, -5e-5, 123456.78905, None]
    for _ in range(3000):
        v = [float(x) for x in rng.normal(size=6) * 10.0 ** rng.integers(-6, 6, 6)]
        for j in rng.choice(6, int(rng.integers(0, 3)), replace=False):
            v[j] = specials[int(rng.integers(len(specials)))]
        row = MessageRow(0, 0, 0, '', 'compared', '', *v)
        assert _cells(row) == [_fmt(x) for x in v], v


def test_messages_csv_is_what_csv_writer_writes():
    """messages.csv, one format operation a row, equals ``csv.writer``'s text: odd frame ids and reasons too."""
    import io
    import math

    from tyre_wave_ros.bag.report import MESSAGES_CSV_HEADER, messages_csv
    from tyre_wave_ros.bag.report import format_value as _fmt
    from tyre_wave_ros.bag.results import MessageRow

    rng = np.random.default_rng(8)
    names = ['wheel', '', 'front left', 'a,b', 'say "hi"', 'line\nbreak', 'cr\rhere', ' spaced ', 'é/ü', '"', ',']
    reasons = ['', 'no measured spectrum with this stamp and frame id', 'grid 4, 5', 'quote " here', 'two\nlines']
    specials = [math.nan, math.inf, -0.0, None, 1e308, 5e-5]
    rows = []
    for i in range(2000):
        v = [float(x) for x in rng.normal(size=6) * 10.0 ** rng.integers(-3, 4, 6)]
        for j in rng.choice(6, int(rng.integers(0, 2)), replace=False):
            v[j] = specials[int(rng.integers(len(specials)))]
        rows.append(MessageRow(i, int(rng.integers(0, 2**62)), -int(rng.integers(0, 10**12)),
                               names[int(rng.integers(len(names)))], ('compared', 'predicted_only', 'skipped')[i % 3],
                               reasons[int(rng.integers(len(reasons)))], *v))
    want = io.StringIO(newline='')
    w = csv.writer(want)
    w.writerow(MESSAGES_CSV_HEADER)
    for r in rows:
        w.writerow([r.index, r.timestamp_ns, r.stamp_ns, r.frame_id, r.status,
                    *[_fmt(x) for x in (r.level_pred_db, r.level_meas_db, r.level_diff_db, r.band_mean_diff_db,
                                        r.band_rms_diff_db, r.band_max_abs_diff_db)], r.reason])
    assert messages_csv(rows) == want.getvalue()
    assert messages_csv([]) == want.getvalue().split('\r\n')[0] + '\r\n'
