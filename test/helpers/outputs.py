"""Helpers of the output tests: folder snapshots, small inputs, the CLI under a file-size limit or on a small tmpfs.

A failed write is made real, never simulated: either the CLI runs as a
subprocess under ``RLIMIT_FSIZE`` (with ``SIGXFSZ`` ignored, so a write past the
limit fails with ``EFBIG`` instead of killing the process), which works
everywhere, or its output goes to a small tmpfs (``ENOSPC``) or a read-only one
(``EROFS``), which needs root and the right to mount (skipped otherwise).
"""

from __future__ import annotations

import hashlib
import os
import resource
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from helpers.paths import REPO

#: ``tyre-wave ARGS`` as a subprocess (not ``python -m``: see helpers.bag.run_cli).
CLI_CODE = 'import sys; from tyre_wave_ros.cli.main import main; sys.exit(main(sys.argv[1:]))'


def snapshot(root: Path) -> dict[str, str]:
    """Every path below ``root`` (hidden ones too): a hash of a file's bytes, ``dir``, or a link's target."""
    if not root.exists():
        return {}
    out = {}
    for p in sorted(root.rglob('*')):
        key = str(p.relative_to(root))
        if p.is_symlink():
            out[key] = f'link -> {os.readlink(p)}'
        elif p.is_file():
            out[key] = hashlib.sha256(p.read_bytes()).hexdigest()
        else:
            out[key] = 'dir'
    return out


def cli_command(*args: object) -> list[str]:
    """Return the argv of ``tyre-wave ARGS`` run by this interpreter."""
    return [sys.executable, '-c', CLI_CODE, *(str(a) for a in args)]


def run_limited(*args: object, file_size_bytes: int, timeout: float = 180.0) -> subprocess.CompletedProcess:
    """Run ``tyre-wave ARGS`` with no file larger than ``file_size_bytes`` (RLIMIT_FSIZE; SIGXFSZ ignored)."""

    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (file_size_bytes, file_size_bytes))

    return subprocess.run(cli_command(*args), capture_output=True, text=True, cwd=REPO, timeout=timeout,
                          env=dict(os.environ), preexec_fn=limit)


@contextmanager
def tmpfs(mount: Path, size: str, read_only: bool = False) -> Iterator[Path]:
    """Mount a tmpfs of ``size`` (``'3m'``) at ``mount`` (read-only if asked); skip the test where that is refused."""
    mount.mkdir(parents=True, exist_ok=True)
    done = subprocess.run(['mount', '-t', 'tmpfs', '-o', f'size={size}', 'tmpfs', str(mount)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here: {done.stderr.decode().strip()}')
    try:
        if read_only:
            subprocess.run(['mount', '-o', 'remount,ro', str(mount)], check=True, capture_output=True)
        yield mount
    finally:
        subprocess.run(['umount', str(mount)], check=True)


def error_line(result: subprocess.CompletedProcess) -> str:
    """Assert exit code 2 and one ``tyre-wave ...: error: ...`` line (warnings before it allowed); return it."""
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    assert 'Traceback' not in result.stderr and 'internal error' not in result.stderr, result.stderr
    assert lines and lines[-1].startswith('tyre-wave ') and ': error: ' in lines[-1], result.stderr
    assert all(': warning: ' in line or line.startswith('warning: ') for line in lines[:-1]), result.stderr
    return lines[-1]


def write_samples_csv(path: Path, seconds: float = 20.0, rate_hz: float = 4096.0, seed: int = 3) -> Path:
    """Write a CSV ``time_s,displacement_m`` of white noise (what ``tyre-wave estimate`` reads)."""
    n = int(seconds * rate_hz)
    x = np.random.default_rng(seed).normal(scale=1e-3, size=n)
    t = np.arange(n) / rate_hz
    np.savetxt(path, np.column_stack([t, x]), delimiter=',', header='time_s,displacement_m', comments='',
               fmt='%.17g')
    return path


def write_samples_bag(path: Path, seconds: float = 20.0, rate_hz: float = 4096.0, chunk: int = 4096) -> Path:
    """Write a bag of DisplacementSamples (``/contact_patch/displacement_samples``, frame ``w``) with rosbags."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from tyre_wave_ros.bag.messages import header_message
    from tyre_wave_ros.bag.typestore import DISPLACEMENT_SAMPLES, typestore

    store = typestore()
    x = np.random.default_rng(5).normal(scale=1e-3, size=int(seconds * rate_hz))
    with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conn = writer.add_connection('/contact_patch/displacement_samples', DISPLACEMENT_SAMPLES, typestore=store)
        for i in range(0, x.size, chunk):
            stamp = 10**18 + int(round(i / rate_hz * 1e9))
            msg = store.types[DISPLACEMENT_SAMPLES](header=header_message(store, stamp, 'w'), sample_rate_hz=rate_hz,
                                                    displacement_m=x[i:i + chunk])
            writer.write(conn, stamp, store.serialize_cdr(msg, DISPLACEMENT_SAMPLES))
    return path


def wait_for(condition: Callable[[], bool], proc: subprocess.Popen, timeout_s: float = 90.0, what: str = '') -> None:
    """Poll ``condition`` until true; fail if ``proc`` exits first or ``timeout_s`` passes."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(f'exited {proc.returncode} before {what}: {out} {err}')
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f'timed out waiting for {what}')
        time.sleep(0.01)
