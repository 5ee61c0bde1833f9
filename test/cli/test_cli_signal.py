"""road-psd, force-psd and estimate: the issue's values, round trips, the estimator offline, one-line errors."""

from __future__ import annotations

import csv
import json
import re

import numpy as np
import pytest

from helpers.bag import run_cli
from helpers.paths import DEFAULT_CONFIG, REPO
from helpers.signal import (
    SAMPLE_RATE_HZ,
    START_NS,
    check_amplitude,
    check_estimate,
    chunks,
    sine_plus_noise,
)
from tyre_wave_ros.cli.main import main

ISO8608_TABLE = {'A': 16, 'B': 64, 'C': 256, 'D': 1024, 'E': 4096, 'F': 16384, 'G': 65536, 'H': 262144}


def _json(capsys, *args) -> dict:
    assert main([str(a) for a in args]) == 0
    return json.loads(capsys.readouterr().out)


def test_road_psd_class_b_36_kmh_1_hz_is_6_4e_6_and_every_class_at_n0(capsys):
    out = _json(capsys, 'road-psd', '--class', 'B', '--speed-kmh', '36', '--frequencies-hz', '1', '--format', 'json')
    assert set(out) == {'frequencies_hz', 'psd_m2_per_hz', 'unit'} and out['unit'] == 'm^2/Hz'
    assert out['frequencies_hz'] == [1.0]
    assert out['psd_m2_per_hz'][0] == pytest.approx(6.4e-6, rel=1e-12)
    for road_class, gd in ISO8608_TABLE.items():
        # 72 km/h = 20 m/s: n0 = 0.1 cycles/m is f = 2 Hz, where G = G_d(n0) / v
        out = _json(capsys, 'road-psd', '--class', road_class, '--speed-kmh', '72', '--frequencies-hz', '2',
                    '--format', 'json')
        assert out['psd_m2_per_hz'][0] == pytest.approx(gd * 1e-6 / 20.0, rel=1e-12), road_class


def test_road_psd_console_example_of_the_docs_is_current(capsys):
    text = (REPO / 'docs' / 'signal.md').read_text()
    block = re.search(r'```console\n\$ tyre-wave (road-psd .+?)\n(.*?)```', text, flags=re.S)
    assert main(block.group(1).split()) == 0
    assert capsys.readouterr().out == block.group(2)


def _stiffness_json(capsys, f) -> np.ndarray:
    out = _json(capsys, 'stiffness', '--config', DEFAULT_CONFIG, '--quantity', 'hub_force_per_displacement',
                '--format', 'json', '--frequencies-hz', *[repr(float(v)) for v in f])
    return np.array(out['real']) + 1j * np.array(out['imag'])


def test_force_psd_is_stiffness_modulus_squared_times_the_road_psd_and_csv_round_trips(capsys, tmp_path):
    road = ['--class', 'D', '--speed-kmh', '54', '--log-range', '5', '3000', '400']
    assert main(['road-psd', *road, '--format', 'csv']) == 0
    csv_path = tmp_path / 'road.csv'
    csv_path.write_text(capsys.readouterr().out)
    by_csv = _json(capsys, 'force-psd', '--config', DEFAULT_CONFIG, '--psd-csv', csv_path, '--format', 'json')
    by_class = _json(capsys, 'force-psd', '--config', DEFAULT_CONFIG, '--road-class', 'D', '--speed-kmh', '54',
                     '--log-range', '5', '3000', '400', '--format', 'json')
    f = np.array(by_class['frequencies_hz'])
    s = np.array(by_class['psd_m2_per_hz'])
    h = _stiffness_json(capsys, f)
    np.testing.assert_allclose(by_class['total_n2_per_hz'], np.abs(h) ** 2 * s, rtol=1e-9, atol=0)
    # the CSV carries 17 significant digits: the same frequencies, so the same numbers (with 10 digits the
    # frequencies moved by 5e-11 relative, and |H|^2 near the sharp side-wall peaks by up to 2e-8)
    assert by_csv['frequencies_hz'] == by_class['frequencies_hz']
    np.testing.assert_allclose(by_csv['total_n2_per_hz'], by_class['total_n2_per_hz'], rtol=1e-15)
    # band rms: sqrt of the trapezoidal integral of S_FF over the frequencies inside the band, independently
    s_ff = np.array(by_class['total_n2_per_hz'])
    for band in by_class['bands']:
        inside = (f >= band['lower_hz']) & (f < band['upper_hz'])
        if band['upper_hz'] > f[-1]:                # the grid ends at 3 kHz: the 3150 Hz band is only partly there
            assert band['rms_n'] is None and band['nominal_hz'] == '3150', band
            continue
        width = np.gradient(f)[inside]          # = half the distance to each neighbour on this grid, inside
        assert band['rms_n'] == pytest.approx(np.sqrt(np.sum(s_ff[inside] * width)), rel=1e-9), band
        assert band['level_db'] == pytest.approx(10 * np.log10(band['rms_n'] ** 2), rel=1e-12)


def test_force_psd_out_writes_csv_json_png(capsys, tmp_path):
    out = tmp_path / 'out'
    assert main(['force-psd', '--road-class', 'B', '--speed-kmh', '36', '--log-range', '10', '2000', '60',
                 '--out', str(out)]) == 0
    table = capsys.readouterr().out
    assert 'band_hz' in table and '[N, dB re 1 N^2]' in table
    for name in ('force_psd.csv', 'bands.csv', 'force_psd.json', 'force_psd.png'):
        assert (out / name).stat().st_size > 0, name
    with (out / 'force_psd.csv').open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 60 and 'free_belt_n2_per_hz' in rows[0] and 'circumferential_n2_per_hz' in rows[0]
    with (out / 'bands.csv').open() as fh:
        bands = list(csv.DictReader(fh))
    assert [b['nominal_hz'] for b in bands][:3] == ['20', '25', '31.5'] and len(bands) == 23


@pytest.mark.parametrize(('args', 'needle'), [
    (['road-psd', '--class', 'B', '--speed-kmh', '0', '--frequencies-hz', '1'], '--speed-kmh 0 is not allowed'),
    (['road-psd', '--class', 'B', '--speed-kmh', '-3', '--frequencies-hz', '1'], '--speed-kmh -3'),
    (['road-psd', '--class', 'B', '--speed-kmh', 'nan', '--frequencies-hz', '1'], '--speed-kmh nan'),
    (['road-psd', '--class', 'B', '--speed-kmh', '36', '--frequencies-hz', '0'], 'value 1 (0) is not allowed'),
    (['road-psd', '--class', 'B', '--speed-kmh', '36', '--log-range', '10', '1', '3'], '0 < START < STOP'),
    (['road-psd', '--class', 'B', '--speed-kmh', '36', '--frequencies-hz', '1', '--waviness', '0'], 'waviness'),
    (['road-psd', '--class', 'J', '--speed-kmh', '36', '--frequencies-hz', '1'], 'invalid choice'),
    (['road-psd', '--class', 'B', '--speed-kmh', '36', '--frequencies-hz', '1e-300', '--waviness', '10'],
     'the road PSD overflows'),
    (['force-psd', '--road-class', 'B', '--speed-kmh', '36', '--frequencies-hz', '2e6'], 'from 1e-06 to 1e+06 Hz'),
    (['force-psd'], '--psd-csv FILE, or --road-class'),
    (['force-psd', '--road-class', 'B'], '--psd-csv FILE, or --road-class'),
    (['force-psd', '--psd-csv', '/no/such.csv'], 'cannot read'),
    (['estimate', '/no/such_bag', '--out', '/tmp/x_never'], 'no such file'),
    (['estimate', 'x.csv', '--out', '/tmp/x_never', '--segment-length', '3'], 'segment_length = 3'),
    (['estimate', 'x.csv', '--out', '/tmp/x_never', '--overlap', '0.99'], 'overlap = 0.99'),
])
def test_errors_are_one_line_exit_2(args, needle, capsys):
    rc, stderr = _in_process(args, capsys)
    assert rc == 2, stderr
    assert 'Traceback' not in stderr and len(stderr.strip().splitlines()) == 1, stderr
    assert needle in stderr, stderr


def _in_process(args, capsys) -> tuple[int, str]:
    """Run tyre-wave in this process; return (exit code, stderr); argparse errors exit via SystemExit."""
    try:
        rc = main([str(a) for a in args])
    except SystemExit as exc:
        rc = exc.code
    return rc, capsys.readouterr().err


def test_a_real_process_exits_2_with_one_line():
    result = run_cli('road-psd', '--class', 'B', '--speed-kmh', '0', '--frequencies-hz', '1')
    assert result.returncode == 2 and result.stderr.count('\n') == 1 and 'Traceback' not in result.stderr


@pytest.mark.parametrize(('text', 'needle'), [
    ('frequency_hz,psd\n1,2\n', 'missing column(s) psd_m2_per_hz'),
    ('frequency_hz,psd_m2_per_hz\n1,-2\n', 'row 2'),
    ('frequency_hz,psd_m2_per_hz\n1,x\n', 'not a number'),
    ('frequency_hz,psd_m2_per_hz\n', 'no data rows'),
    ('frequency_hz,psd_m2_per_hz\n1,1\n1,2\n', 'appears twice'),
])
def test_force_psd_bad_csv(tmp_path, text, needle, capsys):
    path = tmp_path / 'psd.csv'
    path.write_text(text)
    rc, stderr = _in_process(['force-psd', '--psd-csv', path], capsys)
    assert rc == 2 and needle in stderr and len(stderr.splitlines()) == 1, stderr


def _read_estimates(bag_path):
    from rosbags.highlevel import AnyReader

    out: dict[str, list] = {}
    with AnyReader([bag_path]) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return out


def test_estimate_csv_meets_the_issue_checks(tmp_path, capsys):
    x = sine_plus_noise(20 * 4096)
    t = np.arange(x.size) / SAMPLE_RATE_HZ
    path = tmp_path / 'record.csv'
    np.savetxt(path, np.column_stack([t, x]), delimiter=',', header='time_s,displacement_m', comments='',
               fmt='%.17g')
    assert main(['estimate', str(path), '--out', str(tmp_path / 'out')]) == 0
    printed = capsys.readouterr().out
    assert '81920 samples at 4096 Hz' in printed and '0 gaps' in printed
    f, p = np.loadtxt(tmp_path / 'out' / 'psd.csv', delimiter=',', skiprows=1, unpack=True)
    check_estimate(f, p, float(np.var(x)))
    summary = json.loads((tmp_path / 'out' / 'psd.json').read_text())
    assert summary['streams']['']['averages'] == 39
    bag = _read_estimates(tmp_path / 'out' / 'estimates')
    expected = 1 + (x.size - 18432) // 2048
    assert len(bag['/contact_patch/displacement_psd']) == len(bag['/contact_patch/displacement_spectrum']) == expected
    for msg in bag['/contact_patch/displacement_spectrum']:
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        # the CSV starts at t = 0: compare with START_NS-based helpers by shifting
        check_amplitude(msg.frequencies_hz, msg.displacement_m.real + 1j * msg.displacement_m.imag,
                        stamp + START_NS)


def _samples_bag(path, pieces):
    from rosbags.rosbag2 import StoragePlugin, Writer

    from tyre_wave_ros.bag.messages import header_message as _header
    from tyre_wave_ros.bag.typestore import DISPLACEMENT_SAMPLES, typestore

    store = typestore()
    with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conn = writer.add_connection('/contact_patch/displacement_samples', DISPLACEMENT_SAMPLES, typestore=store)
        for stamp, rate, values, frame in pieces:
            msg = store.types[DISPLACEMENT_SAMPLES](header=_header(store, stamp, frame), sample_rate_hz=rate,
                                                    displacement_m=np.asarray(values, dtype=float))
            writer.write(conn, stamp, store.serialize_cdr(msg, DISPLACEMENT_SAMPLES))


def test_estimate_bag_equals_the_streaming_estimator_and_counts_bad_chunks(tmp_path, capsys):
    from tyre_wave_ros.signal import StreamingEstimator, WelchSettings

    x = sine_plus_noise(10 * 4096)
    pieces = [(stamp, SAMPLE_RATE_HZ, chunk, 'rear_left') for stamp, chunk in chunks(x, (1000,))]
    bad = list(pieces[30])
    bad[2] = np.where(np.arange(1000) == 7, np.nan, bad[2])       # one NaN in chunk 30
    pieces[30] = tuple(bad)
    _samples_bag(tmp_path / 'in', pieces)
    assert main(['estimate', str(tmp_path / 'in'), '--out', str(tmp_path / 'out')]) == 0
    out, err = capsys.readouterr()
    assert 'message 30' in err and 'displacement_m[7] = nan' in err, err
    assert '1 refused, 1 gaps' in out, out
    # the same estimates as the library's streaming estimator given the same chunks (the node's code path)
    est = StreamingEstimator(WelchSettings(), 2048)
    expected = []
    for k, (stamp, rate, chunk, _) in enumerate(pieces):
        if k != 30:
            expected += est.push(stamp, rate, chunk).estimates
    got = _read_estimates(tmp_path / 'out' / 'estimates')['/contact_patch/displacement_psd']
    assert len(got) == len(expected) > 0
    for msg, e in zip(got, expected, strict=True):
        assert msg.header.frame_id == 'rear_left' and msg.averages == 8 and msg.window == 'hann'
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == e.stamp_ns
        np.testing.assert_array_equal(msg.psd_m2_per_hz, e.psd_m2_per_hz)
        # no estimate contains the refused chunk's time span
        assert not (pieces[30][0] - 18432 * 1e9 / SAMPLE_RATE_HZ < e.stamp_ns - 14336 * 1e9 / SAMPLE_RATE_HZ
                    < pieces[31][0])
