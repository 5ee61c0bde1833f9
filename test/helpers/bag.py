"""Helpers of the bag tests: small example bags, the CLI in-process and as a subprocess, independent readers.

The readers here use rosbags' ``AnyReader`` without any typestore (the
definitions embedded in the bag) and plain numpy, so that the tests check the
bag tools against an independent path.
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np

from helpers.paths import REPO

#: The documented perturbation of the synthetic "measured" tyre (docs/bags.md), as literal values.
PERTURBED = {'pressure_pa': 2.0e5 * 1.15, 'sidewall__shear_modulus_pa': 2.5e6 * 1.20}


def run_cli(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    """Run ``tyre-wave ARGS`` in a subprocess (real exit code and stderr).

    Not ``python -m tyre_wave_ros.cli``: that runs the module twice (as ``__main__`` and as imported by the
    subcommand modules), with two distinct ``CliError`` classes.
    """
    code = 'import sys; from tyre_wave_ros.cli.main import main; sys.exit(main(sys.argv[1:]))'
    return subprocess.run([sys.executable, '-c', code, *args], capture_output=True, text=True,
                          cwd=REPO, timeout=timeout, env=dict(os.environ))


def run_cli_here(*args: str) -> subprocess.CompletedProcess:
    """Run ``tyre-wave ARGS`` in this process: the exit code, stdout and stderr that :func:`run_cli` gives.

    For refusals of bad input, which happen in Python before any process-level behaviour matters, without
    the cost of starting an interpreter.  Warnings are shown as a fresh ``tyre-wave`` process shows them (not
    raised, as pytest's filters here would).  Signals, a process's own exit and what C code writes to the
    file descriptor: :func:`run_cli`.
    """
    from tyre_wave_ros.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with warnings.catch_warnings(), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        warnings.resetwarnings()
        for category in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
            warnings.simplefilter('ignore', category)
        try:
            rc = main([str(a) for a in args])
        except SystemExit as exc:          # argparse's refusals
            rc = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
    return subprocess.CompletedProcess(['tyre-wave', *args], rc, out.getvalue(), err.getvalue())


def cli(*args: str) -> int:
    """Run ``tyre-wave ARGS`` in this process; return its exit code."""
    from tyre_wave_ros.cli.main import main

    return main([str(a) for a in args])


def make_bag(path: Path, storage: str = 'sqlite3', messages: int = 12, bins: int = 1024) -> Path:
    """Write a small synthetic example bag with the CLI."""
    rc = cli('make-example-bag', path, '--storage', storage, '--messages', str(messages), '--bins', str(bins))
    assert rc == 0
    return path


def read_topic(path: Path, topic: str) -> list[tuple[int, object]]:
    """Return ``[(record time ns, message)]`` of a topic, read with AnyReader and the bag's own definitions."""
    from rosbags.highlevel import AnyReader

    with AnyReader([Path(path)]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        assert conns, f'{topic} not in {[c.topic for c in reader.connections]}'
        return [(t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages(connections=conns)]


def stamp(msg: object) -> int:
    """Return the header stamp in ns."""
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def cplx(spectrum: object) -> np.ndarray:
    """Return a ComplexSpectrum as a complex array."""
    return np.asarray(spectrum.real) + 1j * np.asarray(spectrum.imag)


def third_octave_edges() -> tuple[np.ndarray, np.ndarray]:
    """Band edges of the base-10 third-octave bands of nominal centre 20 Hz .. 3.15 kHz (IEC 61260-1)."""
    centre = 1000.0 * 10.0 ** (np.arange(-17, 6) / 10.0)
    return centre * 10 ** (-0.05), centre * 10 ** 0.05


def one_line_error(stderr: str) -> str:
    """Assert ``stderr`` ends in one ``tyre-wave ...: error: ...`` line, only warnings before it; return it."""
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert 'Traceback' not in stderr
    assert lines and lines[-1].startswith('tyre-wave ') and ': error: ' in lines[-1], stderr
    assert all(line.startswith('warning: ') for line in lines[:-1]), stderr
    return lines[-1]


def write_bag(path: Path, topic: str, msgtype: str, messages: list[tuple[int, object]], storage: str = 'sqlite3',
              store: object | None = None) -> Path:
    """Write ``[(record time ns, rosbags message)]`` to a new bag with plain rosbags."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from tyre_wave_ros.bag.typestore import typestore

    store = store or typestore()
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conn = writer.add_connection(topic, msgtype, typestore=store)
        for t, msg in messages:
            writer.write(conn, t, store.serialize_cdr(msg, msgtype))
    return path
