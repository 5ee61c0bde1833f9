"""Drop-behind of long outputs (bag/drop_behind.py): the page cache keeps only the window behind the writer.

What is cached is read with :func:`~tyre_wave_ros.bag.drop_behind.cached_bytes`
(``mincore(2)`` of a private mapping: mapping a file does not read it).  Each residency check has its control: the
same bytes written without the advice stay cached, so the check can fail.  On
tmpfs the pages are the file and cannot be dropped: those checks are skipped.
"""

from __future__ import annotations

import os
import platform
import threading
from pathlib import Path

import numpy as np
import pytest

from tyre_wave_ros.bag import drop_behind
from tyre_wave_ros.bag.drop_behind import THREAD_NAME, DropBehind, cached_bytes

MB = 1024 * 1024
LINUX = platform.system() == 'Linux'


def _fs_type(path: Path) -> str:
    """Return the file system type of ``path`` (its longest mount point in /proc/self/mountinfo)."""
    best, kind = '', ''
    target = str(path.resolve())
    for line in Path('/proc/self/mountinfo').read_text().splitlines():
        fields = line.split()
        point = fields[4]
        dash = fields.index('-')
        if (target == point or target.startswith(point.rstrip('/') + '/')) and len(point) >= len(best):
            best, kind = point, fields[dash + 1]
    return kind


@pytest.fixture
def disk_dir(tmp_path: Path) -> Path:
    """``tmp_path`` where written pages can leave the page cache (Linux, not tmpfs/ramfs)."""
    if not LINUX:
        pytest.skip('posix_fadvise write-back and mincore residency are checked on Linux')
    kind = _fs_type(tmp_path)
    if kind in {'tmpfs', 'ramfs'}:
        pytest.skip(f'{tmp_path} is on {kind}: its pages are the file and stay')
    return tmp_path


def _threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == THREAD_NAME and t.is_alive()]


def _write_chunks(path: Path, chunks: int, window_bytes: int | None, use: bool) -> None:
    block = np.arange(MB // 8, dtype=np.float64).tobytes()
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    drop = DropBehind(fd, window_bytes) if use else None
    try:
        for i in range(chunks):
            os.write(fd, block)
            if drop is not None:
                drop.written(i * MB, MB)
    finally:
        if drop is not None:
            drop.close()
        os.close(fd)


def test_only_the_window_stays_cached(disk_dir: Path) -> None:
    dropped, kept = disk_dir / 'dropped.bin', disk_dir / 'kept.bin'
    _write_chunks(dropped, 64, 8 * MB, use=True)
    _write_chunks(kept, 64, None, use=False)
    assert dropped.stat().st_size == kept.stat().st_size == 64 * MB
    # Window 8 MB; up to 4x that for pages still being written back at the last call.
    assert cached_bytes(dropped) <= 32 * MB
    assert cached_bytes(kept) >= 56 * MB                       # the control: without advice they stay
    assert not _threads()
    assert dropped.read_bytes() == kept.read_bytes()             # the advice changes nothing written


def _write_bag(path: Path, messages: int) -> Path:
    from tyre_wave_ros.bag.typestore import HUB_FORCE_SPECTRUM, typestore
    from tyre_wave_ros.bag.writer import BagWriter

    data = [np.full(100_000 // 8, i, dtype=np.float64).tobytes() for i in range(messages)]
    path.parent.mkdir(parents=True)
    writer = BagWriter(path, version=9, storage_plugin=_mcap())
    writer.open()
    conn = writer.add_connection('/hub/force_spectrum_predicted', HUB_FORCE_SPECTRUM, typestore=typestore())
    for start in range(0, messages, 32):
        chunk = range(start, min(start + 32, messages))
        writer.write_many(conn, [1_000_000 * (i + 1) for i in chunk], [data[i] for i in chunk])
    writer.close()
    return next(path.glob('*.mcap'))


def _mcap():
    from rosbags.rosbag2 import StoragePlugin

    return StoragePlugin.MCAP


def test_bag_writer_drops_behind_and_writes_the_same_bytes(disk_dir: Path, monkeypatch) -> None:
    monkeypatch.setattr(drop_behind, 'WINDOW_BYTES', 4 * MB)
    monkeypatch.setenv(drop_behind.ENVIRONMENT_VARIABLE, '1')      # whatever the caller's environment says
    on = _write_bag(disk_dir / 'on' / 'bag', 240)                 # 24 MB of messages
    assert not _threads()                                         # stopped by close()
    monkeypatch.setenv(drop_behind.ENVIRONMENT_VARIABLE, '0')
    off = _write_bag(disk_dir / 'off' / 'bag', 240)
    assert on.stat().st_size > 24_000_000
    assert cached_bytes(on) <= 16 * MB
    assert cached_bytes(off) >= 22 * MB                         # the control (22.9 MiB written)
    assert on.read_bytes() == off.read_bytes()                    # the same bag (read last: reading caches it)


def test_abort_stops_the_thread(tmp_path: Path) -> None:
    from tyre_wave_ros.bag.typestore import HUB_FORCE_SPECTRUM, typestore
    from tyre_wave_ros.bag.writer import BagWriter

    writer = BagWriter(tmp_path / 'aborted', version=9, storage_plugin=_mcap())
    writer.open()
    conn = writer.add_connection('/x', HUB_FORCE_SPECTRUM, typestore=typestore())
    writer.write_many(conn, [1, 2], [b'\0' * 64, b'\0' * 64])
    assert len(_threads()) == (1 if drop_behind.enabled() else 0)
    writer.abort()
    assert not _threads()


def test_switched_off_by_the_environment(monkeypatch) -> None:
    monkeypatch.setenv(drop_behind.ENVIRONMENT_VARIABLE, '0')
    assert not drop_behind.enabled()
    assert DropBehind.start(0) is None
    monkeypatch.setenv(drop_behind.ENVIRONMENT_VARIABLE, '1')
    assert drop_behind.enabled() == hasattr(os, 'posix_fadvise')


@pytest.mark.skipif(not hasattr(os, 'posix_fadvise'), reason='no posix_fadvise')
def test_an_advice_error_switches_the_advice_off() -> None:
    read_end, write_end = os.pipe()
    try:
        drop = DropBehind(write_end, 0)
        drop.written(0, 4096)                                     # ESPIPE: a pipe has no page cache
        drop.written(4096, 4096)
        drop.close()
        drop.close()                                              # idempotent
        assert drop.error is not None
        assert not _threads()
    finally:
        os.close(read_end)
        os.close(write_end)


def test_window_must_not_be_negative() -> None:
    with pytest.raises(ValueError, match='window_bytes must be >= 0'):
        DropBehind(0, -1)


def test_step_must_not_be_negative() -> None:
    with pytest.raises(ValueError, match='step_bytes must be >= 0'):
        DropBehind(0, MB, -1)


def _advice(monkeypatch, tmp_path: Path, window_bytes: int, step_bytes: int | None,
            ranges: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Return the ``(offset, length)`` of every ``posix_fadvise`` call for chunks ``ranges`` (no real advice)."""
    calls: list[tuple[int, int]] = []
    monkeypatch.setattr(os, 'posix_fadvise', lambda fd, offset, length, advice: calls.append((offset, length)),
                        raising=False)
    monkeypatch.setattr(drop_behind, '_wait_written', lambda fd, end: None)
    fd = os.open(tmp_path / 'advised.bin', os.O_WRONLY | os.O_CREAT, 0o644)
    try:
        drop = DropBehind(fd, window_bytes, step_bytes)
        for offset, length in ranges:
            drop.written(offset, length)
        drop.close()
    finally:
        os.close(fd)
    return calls


def test_chunks_are_advised_in_steps(monkeypatch, tmp_path: Path) -> None:
    chunks = [(i * MB, MB) for i in range(64)]
    calls = _advice(monkeypatch, tmp_path, 8 * MB, None, chunks)       # the default step: half the window
    # 16 steps of 4 MB, not 64 chunks; once more than the window (8 MB, two steps) is behind, everything
    # before it is dropped from byte 0 right after the step that pushed it out.
    expected: list[tuple[int, int]] = []
    for k in range(16):
        expected.append((k * 4 * MB, 4 * MB))
        if k >= 2:
            expected.append((0, (k - 1) * 4 * MB))
    assert calls == expected


def test_a_gap_or_close_advises_what_was_gathered(monkeypatch, tmp_path: Path) -> None:
    calls = _advice(monkeypatch, tmp_path, 32 * MB, None, [(0, MB), (MB, MB), (5 * MB, MB)])
    assert calls == [(0, 2 * MB), (5 * MB, MB)]                         # the gap first, close() the rest
    calls = _advice(monkeypatch, tmp_path, 32 * MB, 0, [(0, MB), (MB, MB)])
    assert calls == [(0, MB), (MB, MB)]                                  # step 0: every chunk as it comes
