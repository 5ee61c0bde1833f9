"""Bad input to the bag tools: one line naming bag, topic and message index, exit code 2, no half-written bag.

A malformed message among good ones is skipped and counted by default (the
report shows it), and is an error with ``--strict``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

from helpers.bag import make_bag, one_line_error, read_topic, run_cli, run_cli_here, write_bag
from tyre_wave_ros.bag.typestore import DISPLACEMENT_SPECTRUM, typestore

INPUT = '/contact_patch/displacement_spectrum'


@pytest.fixture(scope='module')
def good_bags(tmp_path_factory):
    """One small example bag per storage, to be copied and damaged."""
    root = tmp_path_factory.mktemp('good')
    return {s: make_bag(root / s, s, messages=20, bins=64) for s in ('sqlite3', 'mcap')}


def _copy(src: Path, dst: Path) -> Path:
    dst.mkdir()
    for p in src.iterdir():
        (dst / p.name).write_bytes(p.read_bytes())
    return dst


def _storage_file(bag: Path) -> Path:
    return next(p for p in bag.iterdir() if p.suffix in ('.db3', '.mcap'))


def _assert_no_output_bag(out: Path) -> None:
    assert not (out / 'predictions').exists()
    if out.exists():
        assert not [p for p in out.iterdir() if 'partial' in p.name]


def _validate_fails(bag: Path, out: Path, *extra: str, process: bool = False) -> str:
    """Check that ``validate`` refuses ``bag`` in one line naming it (in this process; ``process``: a real one)."""
    result = (run_cli if process else run_cli_here)('validate', str(bag), '--out', str(out), *extra)
    assert result.returncode == 2, result.stdout + result.stderr
    _assert_no_output_bag(out)
    line = one_line_error(result.stderr)
    assert str(bag) in line
    return line


def test_missing_bag_and_folder_without_metadata(tmp_path):
    assert 'no such file' in _validate_fails(tmp_path / 'nope', tmp_path / 'o', process=True)
    (tmp_path / 'empty').mkdir()
    assert 'no metadata.yaml' in _validate_fails(tmp_path / 'empty', tmp_path / 'o')


@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
def test_truncated_bag(tmp_path, good_bags, storage):
    bag = _copy(good_bags[storage], tmp_path / 'bag')
    f = _storage_file(bag)
    os.truncate(f, f.stat().st_size // 2)
    _validate_fails(bag, tmp_path / 'o')


@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
def test_corrupt_bag(tmp_path, good_bags, storage):
    bag = _copy(good_bags[storage], tmp_path / 'bag')
    f = _storage_file(bag)
    data = bytearray(f.read_bytes())
    rng = np.random.default_rng(1)
    middle = len(data) // 2
    # 16 kB: longer than any message (about 6.5 kB here), so record headers are hit and not only one message's
    # payload (a garbled payload alone is a malformed message, skipped and counted; rosbags writes no checksums).
    data[middle:middle + 16384] = rng.integers(0, 256, 16384, dtype=np.uint8).tobytes()
    f.write_bytes(bytes(data))
    _validate_fails(bag, tmp_path / 'o')


def test_unknown_storage_in_metadata(tmp_path, good_bags):
    bag = _copy(good_bags['sqlite3'], tmp_path / 'bag')
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
    meta['rosbag2_bagfile_information']['storage_identifier'] = 'parquet'
    (bag / 'metadata.yaml').write_text(yaml.safe_dump(meta))
    assert 'parquet' in _validate_fails(bag, tmp_path / 'o')


def test_absent_and_mistyped_topics(tmp_path, good_bags):
    bag = good_bags['mcap']
    line = _validate_fails(bag, tmp_path / 'o', '--topic', '/no/such/topic')
    assert '/no/such/topic not found' in line and INPUT in line          # lists what is there
    line = _validate_fails(bag, tmp_path / 'o', '--topic', '/hub/force_spectrum_measured_synthetic')
    assert 'has type tyre_wave_interfaces/msg/HubForceSpectrum' in line
    line = _validate_fails(bag, tmp_path / 'o', '--measured-topic', INPUT)
    assert f'topic {INPUT} has type tyre_wave_interfaces/msg/DisplacementSpectrum' in line
    line = _validate_fails(bag, tmp_path / 'o', '--measured-topic', '/absent')
    assert '/absent not found' in line


def _bag_with_bad_message(tmp_path: Path, bad_index: int = 3, count: int = 8) -> Path:
    """Eight DisplacementSpectrum messages; number ``bad_index`` has 3 imaginary parts for 4 frequencies."""
    store = typestore()
    t = store.types
    msgs = []
    for i in range(count):
        imag = np.array([0.0, 1e-6, 1e-6]) if i == bad_index else np.array([0.0, 1e-6, 1e-6, 0.0])
        header = t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](sec=100 + i, nanosec=0),
                                          frame_id='rig')
        msg = t[DISPLACEMENT_SPECTRUM](
            header=header, frequencies_hz=np.array([50.0, 100.0, 200.0, 400.0]),
            displacement_m=t['tyre_wave_interfaces/msg/ComplexSpectrum'](real=np.full(4, 1e-5), imag=imag))
        msgs.append(((100 + i) * 1_000_000_000, msg))
    return write_bag(tmp_path / 'bad_lengths', INPUT, DISPLACEMENT_SPECTRUM, msgs, store=store)


def test_inconsistent_message_is_skipped_and_counted(tmp_path):
    bag = _bag_with_bad_message(tmp_path)
    out = tmp_path / 'o'
    result = run_cli_here('validate', str(bag), '--out', str(out))
    assert result.returncode == 0, result.stderr
    report = json.loads((out / 'report.json').read_text())
    assert report['counts']['skipped'] == 1 and report['counts']['predicted_only'] == 7
    rows = (out / 'messages.csv').read_text().splitlines()[1:]
    assert [r.split(',')[4] for r in rows].count('skipped') == 1
    assert rows[3].split(',')[4] == 'skipped'
    preds = read_topic(out / 'predictions', '/hub/force_spectrum')
    assert [p.header.stamp.sec for _, p in preds] == [100, 101, 102, 104, 105, 106, 107]


def test_inconsistent_message_with_strict_names_bag_topic_index(tmp_path):
    bag = _bag_with_bad_message(tmp_path)
    out = tmp_path / 'o'
    line = _validate_fails(bag, out, '--strict')
    assert f'topic {INPUT} message 3' in line and 'imag' in line


def test_bad_message_replay_strict_fails_before_touching_ros(tmp_path):
    bag = _bag_with_bad_message(tmp_path)
    result = run_cli('replay', str(bag), '--strict', '--record-out', str(tmp_path / 'rec'), '--wait', '0')
    assert result.returncode == 2
    line = one_line_error(result.stderr)
    assert str(bag) in line and f'topic {INPUT} message 3' in line
    assert not (tmp_path / 'rec').exists()


def test_replay_bad_arguments(tmp_path, good_bags):
    bag = good_bags['sqlite3']
    result = run_cli('replay', str(bag), '--loop', '--record-out', str(tmp_path / 'rec'))
    assert result.returncode == 2 and '--loop cannot be combined' in one_line_error(result.stderr)
    result = run_cli('replay', str(tmp_path / 'missing'))
    assert result.returncode == 2 and 'no such file' in one_line_error(result.stderr)
    result = run_cli('replay', str(bag), '--start', '100')
    assert result.returncode == 2 and 'no valid message to replay' in one_line_error(result.stderr)
    result = run_cli('replay', str(bag), '--rate', '-1')
    assert result.returncode == 2 and '--rate' in one_line_error(result.stderr)


def test_make_example_bag_refuses_existing_output(tmp_path, good_bags):
    result = run_cli_here('make-example-bag', str(good_bags['sqlite3']))
    assert result.returncode == 2 and 'exists already' in one_line_error(result.stderr)
    result = run_cli_here('make-example-bag', str(tmp_path / 'x'), '--storage', 'parquet')
    assert result.returncode == 2 and 'parquet' in one_line_error(result.stderr)
    assert not (tmp_path / 'x').exists()


@pytest.mark.long
def test_validate_refuses_to_overwrite_predictions(tmp_path, good_bags):
    out = tmp_path / 'o'
    assert run_cli('validate', str(good_bags['sqlite3']), '--out', str(out), '--no-plots').returncode == 0
    result = run_cli('validate', str(good_bags['mcap']), '--out', str(out), '--no-plots')
    assert result.returncode == 2 and '--overwrite' in one_line_error(result.stderr)
    result = run_cli('validate', str(good_bags['mcap']), '--out', str(out), '--no-plots', '--overwrite')
    assert result.returncode == 0, result.stderr
    assert (out / 'predictions' / 'predictions.mcap').is_file() and not list(out.glob('.*partial*'))
