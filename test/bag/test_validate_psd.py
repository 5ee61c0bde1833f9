"""``tyre-wave validate`` on DisplacementPsd input: HubForcePsd predictions and level errors in dB per band."""

from __future__ import annotations

import json

import numpy as np
import pytest

from helpers.paths import DEFAULT_CONFIG
from tyre_wave_ros.cli.main import main

F = np.arange(5.0, 3600.0, 5.0)          # a uniform grid covering every band 20 Hz .. 3.15 kHz
STAMP0 = 1_767_225_600 * 10**9


def _write_bag(path, messages):
    from rosbags.rosbag2 import StoragePlugin, Writer

    from tyre_wave_ros.bag.messages import header_message as _header
    from tyre_wave_ros.bag.typestore import DISPLACEMENT_PSD, HUB_FORCE_PSD, typestore

    store = typestore()
    zero = np.zeros(F.size)
    with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conns = {'in': writer.add_connection('/contact_patch/displacement_psd', DISPLACEMENT_PSD, typestore=store),
                 'meas': writer.add_connection('/hub/force_psd_measured', HUB_FORCE_PSD, typestore=store)}
        for i, (s, measured) in enumerate(messages):
            stamp = STAMP0 + i * 10**8
            msg = store.types[DISPLACEMENT_PSD](header=_header(store, stamp, 'front_left'), frequencies_hz=F,
                                                psd_m2_per_hz=np.asarray(s, dtype=float), averages=8, window='hann')
            writer.write(conns['in'], stamp + 1000, store.serialize_cdr(msg, DISPLACEMENT_PSD))
            if measured is not None:
                m = store.types[HUB_FORCE_PSD](
                    header=_header(store, stamp, 'front_left'), frequencies_hz=F, total_n2_per_hz=measured,
                    contact_patch_n2_per_hz=zero, free_belt_n2_per_hz=zero, free_acoustic_n2_per_hz=zero,
                    forced_acoustic_n2_per_hz=zero, circumferential_n2_per_hz=zero, total_level_db=zero,
                    total_level_db_lower=np.empty(0), total_level_db_upper=np.empty(0), band_confidence=0.0)
                writer.write(conns['meas'], stamp + 2000, store.serialize_cdr(m, HUB_FORCE_PSD))


def _band_db(f, energy_per_hz, bands):
    """Independent band level: 10 log10 of the sum of S df over the bins in [lower, upper) (uniform grid, df)."""
    df = f[1] - f[0]
    return np.array([10 * np.log10(np.sum(energy_per_hz[(f >= lo) & (f < hi)]) * df)
                     for lo, hi in zip(bands.lower_hz, bands.upper_hz, strict=True)])


def test_psd_validate_reports_the_level_error_of_a_perturbed_tyre_per_band(tmp_path, capsys):
    from rosbags.highlevel import AnyReader

    from tyre_wave_ros.bag.example import perturbed_tyre
    from tyre_wave_ros.model import load_tyre_yaml
    from tyre_wave_ros.model.hubforce import hub_force_transfer
    from tyre_wave_ros.signal import road_psd_temporal, third_octave_bands

    nominal = load_tyre_yaml(DEFAULT_CONFIG)
    h_nom = np.abs(hub_force_transfer(nominal, F).total) ** 2
    h_meas = np.abs(hub_force_transfer(perturbed_tyre(nominal), F).total) ** 2
    road = road_psd_temporal(F, 20.0, 'B')
    bad = road.copy()
    bad[3] = -1e-9
    messages = [(road * (1 + 0.5 * i), h_meas * road * (1 + 0.5 * i)) for i in range(3)] + [(bad, None)]
    _write_bag(tmp_path / 'bag', messages)
    out = tmp_path / 'out'
    assert main(['validate', str(tmp_path / 'bag'), '--config', str(DEFAULT_CONFIG), '--topic',
                 '/contact_patch/displacement_psd', '--measured-topic', '/hub/force_psd_measured', '--out', str(out),
                 '--no-plots']) == 0
    captured = capsys.readouterr()
    assert '4 messages: 3 compared, 0 predicted only, 1 skipped' in captured.out, captured.out
    assert 'psd_m2_per_hz[3] = -1e-09' in captured.err
    report = json.loads((out / 'report.json').read_text())
    bands = third_octave_bands()
    expected = _band_db(F, h_nom * road, bands) - _band_db(F, h_meas * road, bands)
    got = np.array([report['overall']['band_diff_db'][n] for n in bands.nominal])
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
    assert np.ptp(expected) > 1.0              # the perturbation changes the bands differently: not vacuous
    assert report['predicted_topic'] == '/hub/force_psd' and 'S_FF df' in report['definitions']
    assert 'HubForcePsd' in (out / 'report.md').read_text()
    # the predictions bag: HubForcePsd with the inputs' stamps, total = |H|^2 S
    with AnyReader([out / 'predictions']) as reader:
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()]
    assert [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in msgs] == [STAMP0 + i * 10**8
                                                                                   for i in range(3)]
    np.testing.assert_allclose(msgs[1].total_n2_per_hz, h_nom * road * 1.5, rtol=1e-12)


def test_psd_validate_of_the_nominal_tyre_against_itself_is_zero_db(tmp_path, capsys):
    from tyre_wave_ros.model import load_tyre_yaml
    from tyre_wave_ros.model.hubforce import hub_force_transfer
    from tyre_wave_ros.signal import road_psd_temporal

    road = road_psd_temporal(F, 15.0, 'E')
    h = np.abs(hub_force_transfer(load_tyre_yaml(DEFAULT_CONFIG), F).total) ** 2
    _write_bag(tmp_path / 'bag', [(road, h * road)])
    assert main(['validate', str(tmp_path / 'bag'), '--config', str(DEFAULT_CONFIG), '--topic',
                 '/contact_patch/displacement_psd', '--measured-topic', '/hub/force_psd_measured', '--out',
                 str(tmp_path / 'out'), '--no-plots']) == 0
    report = json.loads((tmp_path / 'out' / 'report.json').read_text())
    assert report['overall']['level_diff_db'] == pytest.approx(0.0, abs=1e-9)
    assert max(abs(v) for v in report['overall']['band_diff_db'].values()) < 1e-9


def test_estimate_output_validates_without_a_measurement(tmp_path, capsys):
    from helpers.signal import SAMPLE_RATE_HZ, sine_plus_noise

    x = sine_plus_noise(6 * 4096)
    path = tmp_path / 'r.csv'
    np.savetxt(path, np.column_stack([np.arange(x.size) / SAMPLE_RATE_HZ, x]), delimiter=',',
               header='time_s,displacement_m', comments='', fmt='%.17g')
    assert main(['estimate', str(path), '--out', str(tmp_path / 'est'), '--frame-id', 'fl']) == 0
    assert main(['validate', str(tmp_path / 'est' / 'estimates'), '--topic', '/contact_patch/displacement_psd',
                 '--out', str(tmp_path / 'val'), '--no-plots']) == 0
    assert '4 messages: 0 compared, 4 predicted only, 0 skipped' in capsys.readouterr().out


def test_psd_validate_refuses_an_output_inside_its_input_bag_and_leaves_it_intact(tmp_path, capsys):
    # Issue 10 point 1 for PSD input: --out inside the input, with --overwrite, used to write into the recording.
    from tyre_wave_ros.signal import road_psd_temporal

    road = road_psd_temporal(F, 15.0, 'E')
    _write_bag(tmp_path / 'bag', [(road, road)])
    before = sorted((p.name, p.stat().st_size) for p in (tmp_path / 'bag').rglob('*'))
    assert main(['validate', str(tmp_path / 'bag'), '--config', str(DEFAULT_CONFIG), '--topic',
                 '/contact_patch/displacement_psd', '--out', str(tmp_path / 'bag'), '--overwrite',
                 '--no-plots']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'input bag' in err[0]
    assert sorted((p.name, p.stat().st_size) for p in (tmp_path / 'bag').rglob('*')) == before
