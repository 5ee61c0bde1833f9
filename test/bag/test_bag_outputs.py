"""Nothing destroyed, nothing half-written (issue 10 points 1, 5, 8, 13): outputs of validate and replay.

* an output that is, contains or lies inside the input bag is refused, with or without --overwrite;
* a full disk (a real 3 MB tmpfs when the tests run as root, and ENOSPC injected into the report and the
  sqlite3 writer everywhere) leaves nothing new and prints one line, exit code 2;
* SIGTERM cleans up like Ctrl-C;
* a stored DisplacementSpectrum definition without a field this package reads is refused in one line;
* replay bounds --rate and refuses a bag whose index lists more messages than can be read.
"""

from __future__ import annotations

import errno
import hashlib
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from helpers.bag import cli, make_bag, one_line_error, read_topic, run_cli, stamp, write_bag
from helpers.paths import REPO
from tyre_wave_ros.bag.typestore import DISPLACEMENT_SPECTRUM, typestore

INPUT = '/contact_patch/displacement_spectrum'


def _fails(capsys, *args: object) -> str:
    """Run ``tyre-wave ARGS`` in this process; assert exit code 2 and one error line; return it."""
    capsys.readouterr()
    assert cli(*args) == 2
    return one_line_error(capsys.readouterr().err)


def _snapshot(folder: Path) -> dict[str, str]:
    """Every file below ``folder`` (hidden ones too) with a hash of its content."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else 'dir'
            for p in sorted(folder.rglob('*'))}


# ---- point 1: the output must not be, contain or lie inside the input

@pytest.mark.parametrize('overwrite', [True, False])
def test_validate_refuses_outputs_in_the_input_bag(tmp_path, overwrite, capsys):
    d = tmp_path / 'D'
    bag = make_bag(d / 'predictions', 'sqlite3', messages=4, bins=32)   # a recording that happens to be named so
    (tmp_path / 'link').symlink_to(d)
    before = _snapshot(bag)
    extra = ('--overwrite',) if overwrite else ()
    for out in (d, bag, bag / 'report', tmp_path / 'link', tmp_path / 'link' / 'predictions' / 'x'):
        line = _fails(capsys, 'validate', bag, '--out', out, '--no-plots', *extra)
        assert 'input bag' in line and str(bag) in line, line
        assert _snapshot(bag) == before, out
    assert sorted(p.name for p in d.iterdir()) == ['predictions']


def test_validate_output_beside_the_input_still_works(tmp_path):
    d = tmp_path / 'D'
    bag = make_bag(d / 'bag', 'sqlite3', messages=4, bins=32)
    assert cli('validate', bag, '--out', d, '--no-plots') == 0
    assert (d / 'predictions' / 'metadata.yaml').is_file() and (d / 'report.md').is_file()


def test_replay_refuses_a_recording_inside_the_input(tmp_path, capsys):
    bag = make_bag(tmp_path / 'bag', 'sqlite3', messages=3, bins=16)
    before = _snapshot(bag)
    assert 'input bag' in _fails(capsys, 'replay', bag, '--record-out', bag / 'rec', '--wait', '0')
    assert _snapshot(bag) == before


# ---- point 5: atomic outputs on a full disk, SIGTERM

def _old_run(tmp_path: Path) -> tuple[Path, Path, dict[str, str]]:
    bag = make_bag(tmp_path / 'bag', 'sqlite3', messages=6, bins=64)
    out = tmp_path / 'out'
    assert cli('validate', bag, '--out', out, '--no-plots') == 0
    return bag, out, _snapshot(out)


def test_full_disk_while_writing_the_report_changes_nothing(tmp_path, monkeypatch, capsys):
    bag, out, before = _old_run(tmp_path)
    write_text = Path.write_text

    def full(self: Path, *args: object, **kwargs: object) -> int:
        if self.name == 'report.md':             # the last file: the CSVs and report.json are written by then
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return write_text(self, *args, **kwargs)

    monkeypatch.setattr(Path, 'write_text', full)
    other = make_bag(tmp_path / 'other', 'sqlite3', messages=7, bins=64)   # another recording: other results
    capsys.readouterr()
    assert cli('validate', other, '--out', out, '--no-plots', '--overwrite') == 2
    line = one_line_error(capsys.readouterr().err)
    assert 'No space left on device' in line and str(out) in line
    assert _snapshot(out) == before


def test_full_disk_while_writing_the_sqlite_bag_leaves_nothing(tmp_path, monkeypatch, capsys):
    from tyre_wave_ros.bag.writer import BagWriter

    bag = make_bag(tmp_path / 'bag', 'sqlite3', messages=6, bins=64)

    def full(self: BagWriter, *args: object) -> None:
        raise sqlite3.OperationalError('database or disk is full')

    monkeypatch.setattr(BagWriter, 'write_many', full)
    out = tmp_path / 'new' / 'out'
    capsys.readouterr()
    assert cli('validate', bag, '--out', out) == 2
    assert 'database or disk is full' in one_line_error(capsys.readouterr().err)
    assert not (tmp_path / 'new').exists()


@pytest.fixture
def small_tmpfs(tmp_path):
    """Mount a 3 MB tmpfs (needs root and the right to mount; skipped otherwise)."""
    mount = tmp_path / 'small'
    mount.mkdir()
    done = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=3m', 'tmpfs', str(mount)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here: {done.stderr.decode().strip()}')
    try:
        yield mount
    finally:
        subprocess.run(['umount', str(mount)], check=True)


@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
def test_real_full_disk_one_line_and_nothing_left(tmp_path, small_tmpfs, storage):
    bag = make_bag(tmp_path / 'bag', storage, messages=64, bins=1024)    # predictions about 6.4 MB > 3 MB
    result = run_cli('validate', str(bag), '--out', str(small_tmpfs / 'out'))
    assert result.returncode == 2, result.stdout + result.stderr
    line = one_line_error(result.stderr)
    assert 'cannot write the results' in line or 'cannot create' in line, line
    assert list(small_tmpfs.iterdir()) == []


@pytest.mark.slow
def test_sigterm_cleans_up_like_ctrl_c(tmp_path):
    bag = make_bag(tmp_path / 'bag', 'sqlite3', messages=400, bins=1024)
    out = tmp_path / 'out'
    code = 'import sys; from tyre_wave_ros.cli.main import main; sys.exit(main(sys.argv[1:]))'
    proc = subprocess.Popen([sys.executable, '-c', code, 'validate', str(bag), '--out', str(out)], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (out.is_dir() and any(p.name.startswith('.validate.partial-') for p in out.iterdir())):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.005)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert err.strip().splitlines()[-1] == 'tyre-wave validate: terminated' and 'Traceback' not in err
    assert not out.exists(), list(out.rglob("*"))


def test_sigterm_stops_a_bag_writing_command_like_ctrl_c(tmp_path):
    """Not only validate: every command without ROS turns SIGTERM into a clean stop (cli.main), exit 143.

    The bag being written was only a hidden ``.partial`` folder, and it is gone; no traceback.
    """
    code = 'import sys; from tyre_wave_ros.cli.main import main; sys.exit(main(sys.argv[1:]))'
    out = tmp_path / 'out'
    proc = subprocess.Popen([sys.executable, '-c', code, 'make-example-bag', str(out), '--messages', '3000',
                             '--bins', '1024'], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not any(p.name.startswith(f'.{out.name}.partial-') for p in tmp_path.iterdir()):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.005)
    time.sleep(0.2)                                   # messages being written (3000 take a few seconds)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert err.strip().splitlines()[-1] == 'tyre-wave make-example-bag: terminated' and 'Traceback' not in err, err
    assert list(tmp_path.iterdir()) == []


def test_only_the_ros_commands_keep_rclpys_signal_handling():
    """The subcommands that talk to ROS are marked ``ros_signals`` (rclpy contexts of their own).

    rclpy installs no signal handler for such a context, so cli.main turns SIGTERM into a clean stop in
    these too (test_replay_record_failures.py sends it to a real replay).
    """
    from tyre_wave_ros.cli.main import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == 'command')
    ros = {'call-stiffness', 'send-spectrum', 'param', 'replay'}
    for name, command in sub.choices.items():
        verbs = [a for a in command._actions if getattr(a, 'choices', None) and isinstance(a.choices, dict)]
        parsers = list(verbs[0].choices.values()) if verbs else [command]
        for p in parsers:
            assert bool(p.get_default('ros_signals')) == (name in ros), name


# ---- point 8 (bag side): a stored definition that differs

def _custom_store(displacement_msg: str):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    ours = typestore()
    store.register({k: v for k, v in ours.fielddefs.items() if k.startswith('tyre_wave_interfaces/')
                    and k != DISPLACEMENT_SPECTRUM})
    store.register(get_types_from_msg(displacement_msg, DISPLACEMENT_SPECTRUM))
    return store


def test_definition_without_a_field_is_refused_in_one_line(tmp_path, capsys):
    store = _custom_store('std_msgs/Header header\nfloat64[] frequencies_hz\nComplexSpectrum displacement_m\n'
                          .replace('ComplexSpectrum displacement_m', 'float64[] displacement_real_m'))
    t = store.types
    msg = t[DISPLACEMENT_SPECTRUM](header=t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](
        sec=1, nanosec=0), frame_id='x'), frequencies_hz=np.array([10.0, 20.0]), displacement_real_m=np.ones(2))
    bag = write_bag(tmp_path / 'odd', INPUT, DISPLACEMENT_SPECTRUM, [(1, msg)], store=store)
    for command in ('validate', 'replay'):
        args = ('--out', tmp_path / 'o') if command == 'validate' else ('--wait', '0')
        line = _fails(capsys, command, bag, *args)
        assert str(bag) in line and INPUT in line, line
        if command == 'validate':
            assert 'DisplacementSpectrum definition differs' in line and 'field displacement_m.real missing' in line
    assert not (tmp_path / 'o').exists()


def test_definition_with_an_extra_field_is_decoded_by_the_typestore(tmp_path):
    store = _custom_store('std_msgs/Header header\nfloat64[] frequencies_hz\nComplexSpectrum displacement_m\n'
                          'float64 speed_mps\n')
    ours = typestore()
    t = store.types
    rng = np.random.default_rng(3)
    f = np.arange(1, 65) * 3.125
    msgs = []
    for k in range(3):
        x = rng.normal(size=64) + 1j * rng.normal(size=64)
        header = t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](sec=k, nanosec=0), frame_id='w')
        msgs.append(t[DISPLACEMENT_SPECTRUM](header=header, frequencies_hz=f, speed_mps=20.0,
                                             displacement_m=t['tyre_wave_interfaces/msg/ComplexSpectrum'](
                                                 real=x.real.copy(), imag=x.imag.copy())))
    odd = write_bag(tmp_path / 'odd', INPUT, DISPLACEMENT_SPECTRUM, [(k + 1, m) for k, m in enumerate(msgs)],
                    store=store)
    plain = [(k + 1, ours.types[DISPLACEMENT_SPECTRUM](header=m.header, frequencies_hz=m.frequencies_hz,
                                                       displacement_m=m.displacement_m)) for k, m in enumerate(msgs)]
    ref = write_bag(tmp_path / 'plain', INPUT, DISPLACEMENT_SPECTRUM, plain)
    for bag in (odd, ref):
        assert cli('validate', bag, '--out', tmp_path / f'o_{bag.name}', '--no-plots') == 0
    got = read_topic(tmp_path / 'o_odd' / 'predictions', '/hub/force_spectrum')
    want = read_topic(tmp_path / 'o_plain' / 'predictions', '/hub/force_spectrum')
    assert [stamp(m) for _, m in got] == [0, 1_000_000_000, 2_000_000_000]
    for (_, a), (_, b) in zip(got, want, strict=True):
        np.testing.assert_array_equal(np.asarray(a.total_n.real), np.asarray(b.total_n.real))


def test_topics_whose_definitions_of_one_type_conflict_are_refused(tmp_path, capsys):
    # The displacement topic stores a ComplexSpectrum with an extra field, the measured topic
    # (HubForceSpectrum) the package's: registering the second topic's definitions must fail on
    # ComplexSpectrum, in a second bag too (the generated classes of the first are reused per process).
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from tyre_wave_ros.bag.typestore import HUB_FORCE_SPECTRUM

    ours = typestore()
    odd = get_typestore(Stores.ROS2_JAZZY)
    odd.register(get_types_from_msg('float64[] real\nfloat64[] imag\nfloat64 scale\n',
                                    'tyre_wave_interfaces/msg/ComplexSpectrum'))
    odd.register({DISPLACEMENT_SPECTRUM: ours.fielddefs[DISPLACEMENT_SPECTRUM]})
    t, o = odd.types, ours.types
    complex_odd = t['tyre_wave_interfaces/msg/ComplexSpectrum'](real=np.ones(2), imag=np.zeros(2), scale=1.0)
    header = o['std_msgs/msg/Header'](stamp=o['builtin_interfaces/msg/Time'](sec=1, nanosec=0), frame_id='w')
    disp = t[DISPLACEMENT_SPECTRUM](header=header, frequencies_hz=np.array([10.0, 20.0]), displacement_m=complex_odd)
    zero = o['tyre_wave_interfaces/msg/ComplexSpectrum'](real=np.ones(2), imag=np.zeros(2))
    meas = o[HUB_FORCE_SPECTRUM](header=header, frequencies_hz=np.array([10.0, 20.0]), total_n=zero,
                                 contact_patch_n=zero, free_belt_n=zero, free_acoustic_n=zero,
                                 forced_acoustic_n=zero, circumferential_n=zero)
    for name in ('first', 'second'):
        bag = tmp_path / name
        with Writer(bag, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
            d = writer.add_connection(INPUT, DISPLACEMENT_SPECTRUM, typestore=odd)
            m = writer.add_connection('/hub/force_spectrum_measured', HUB_FORCE_SPECTRUM, typestore=ours)
            writer.write(d, 1, odd.serialize_cdr(disp, DISPLACEMENT_SPECTRUM))
            writer.write(m, 1, ours.serialize_cdr(meas, HUB_FORCE_SPECTRUM))
        line = _fails(capsys, 'validate', bag, '--out', tmp_path / f'o_{name}', '--no-plots',
                      '--measured-topic', '/hub/force_spectrum_measured')
        assert str(bag) in line and 'conflicts with another topic' in line and 'ComplexSpectrum' in line, line


# ---- point 13 (replay side)

@pytest.mark.parametrize('rate', ['1e-300', '1e300'])
def test_replay_rate_out_of_range_is_refused(tmp_path, rate, capsys):
    bag = make_bag(tmp_path / 'bag', 'sqlite3', messages=3, bins=16)
    line = _fails(capsys, 'replay', bag, '--rate', rate, '--wait', '0')
    assert f'--rate {float(rate):g} is out of range' in line and '0.001' in line and '1000' in line


@pytest.mark.parametrize('command', ['replay', 'validate'])
def test_bag_listing_more_messages_than_readable_is_refused(tmp_path, command, capsys):
    bag = make_bag(tmp_path / 'bag', 'sqlite3', messages=40, bins=16)
    meta_path = bag / 'metadata.yaml'
    meta = yaml.safe_load(meta_path.read_text())
    info = meta['rosbag2_bagfile_information']
    for t in info['topics_with_message_count']:
        if t['topic_metadata']['name'] == INPUT:
            t['message_count'] = 400
    meta_path.write_text(yaml.safe_dump(meta))
    args = ('--wait', '0') if command == 'replay' else ('--out', tmp_path / 'o')
    line = _fails(capsys, command, bag, *args)
    assert f'topic {INPUT}: 40 messages could be read but the bag lists 400' in line
