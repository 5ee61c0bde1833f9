"""A child process that draws the plots of ``tyre-wave validate`` while the parent reads and predicts the bag.

Importing matplotlib and its first drawing (the font manager, the fonts) take
a good part of a validate with plots, and a thread cannot overlap them with
the work (the import holds the GIL).  :class:`PlotWorker` forks a child at the
start of ``validate_bag`` that imports matplotlib (Agg), draws a small figure
into memory to load the fonts, and waits; at the end the parent sends it
:func:`.plots.plot_data` (a pipe, pickled numpy arrays) and the staging folder,
the child draws the PNGs there with :func:`.plots.draw_validation` (the same
code as in-process drawing, so the same pictures) and answers with their names.

The parent waits at most :data:`DRAW_TIMEOUT_S`.  A child that fails (crashes,
cannot import matplotlib, raises, times out) is killed, one warning line is
given, and the parent draws in-process as without a child: the same outputs,
or the same error as without one.  The child ignores SIGINT (Ctrl-C of the
terminal reaches the whole process group): the parent is interrupted, and kills
and reaps the child on its way out (:meth:`PlotWorker.close`); a child whose
parent died reads the end of the pipe and exits.
"""

from __future__ import annotations

import contextlib
import io
import multiprocessing
import os
import pickle
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .plots import DPI, PLOT_MODULES, draw_validation, plot_names

__all__ = ['DRAW_TIMEOUT_S', 'HELPER_PLOT', 'PlotWorker', 'worthwhile']

#: The PNG a second process (forked by the child when the data comes) draws meanwhile, the longest to draw.
HELPER_PLOT = 'third_octave.png'
_STARTED: list[int] = []       # the pids of the children started by this process (see worthwhile)
#: Longest wait for the child's plots, from sending it the data (s); then it is killed and the parent draws.
DRAW_TIMEOUT_S = 120.0


def worthwhile() -> bool:
    """Whether a child pays and is safe: matplotlib not imported yet (a campaign worker has it), ``fork``, one thread.

    Only the first validate of a process: one that validates bag after bag
    (a loop over ``validate_bag``) would otherwise import matplotlib once per
    bag in a new child; from its second bag it draws in-process. A process with
    other threads (a Dask worker of an existing cluster) is not forked: a lock
    another thread holds would stay locked in the child.
    """
    return (not _STARTED and not all(m in sys.modules for m in PLOT_MODULES) and threading.active_count() == 1
            and 'fork' in multiprocessing.get_all_start_methods())


def _child(conn: Any, parent_end: Any) -> None:
    """Run the child: import and warm up matplotlib, draw what the parent sends, answer with names or an error."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent_end.close()
    try:
        from .plots import warm_up

        warm_up()
    except BaseException as exc:  # noqa: BLE001 -- reported to the parent, which draws in-process
        with contextlib.suppress(Exception):
            conn.send(('error', f'{type(exc).__name__}: {exc}'))
        return
    try:
        data, out_dir = conn.recv()
    except (EOFError, OSError):
        return                                           # the parent is gone, or closed the pipe
    try:
        conn.send(('ok', _draw_in_two(data, Path(out_dir), conn)))
    except BaseException as exc:  # noqa: BLE001
        with contextlib.suppress(Exception):
            conn.send(('error', f'{type(exc).__name__}: {exc}'))


def _draw_in_two(data: dict[str, Any], out_dir: Path, conn: Any) -> list[str]:
    """Draw ``data``'s PNGs into ``out_dir``, the third-octave one in a forked helper; return their names.

    The helper draws into memory and sends the PNG bytes through a pipe (the
    child writes every file, so a killed child leaves no writer behind); if it
    fails the child draws its part too.
    """
    names = plot_names(data)
    theirs = [n for n in names if n == HELPER_PLOT]
    if len(names) < 2 or not theirs:
        return [p.name for p in draw_validation(data, out_dir)]
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:                                         # the helper
        code = 1
        try:
            os.close(read_fd)
            conn.close()
            pngs: dict[str, bytes] = {}

            def keep(fig: Any, path: Path) -> Path:
                buffer = io.BytesIO()
                fig.savefig(buffer, format='png', dpi=DPI)
                pngs[path.name] = buffer.getvalue()
                return path

            draw_validation(data, out_dir, only=theirs, save=keep)
            with os.fdopen(write_fd, 'wb') as fh:
                pickle.dump(pngs, fh)
            code = 0
        finally:
            os._exit(code)
    os.close(write_fd)
    draw_validation(data, out_dir, only=[n for n in names if n not in theirs])
    with os.fdopen(read_fd, 'rb') as fh:
        answer = fh.read()
    _, status = os.waitpid(pid, 0)
    pngs = pickle.loads(answer) if status == 0 and answer else {}
    for name in theirs:
        if name in pngs:
            (out_dir / name).write_bytes(pngs[name])
        else:
            draw_validation(data, out_dir, only=[name])
    return names


class PlotWorker:
    """A forked child that draws the validation plots; :meth:`draw` is a :data:`.plots.DRAWER`."""

    def __init__(self, warn: Callable[[str], None]) -> None:
        self._warn = warn
        context = multiprocessing.get_context('fork')
        self._conn, child_end = context.Pipe()
        self._process = context.Process(target=_child, args=(child_end, self._conn), daemon=True,
                                        name='tyre-wave-plots')
        self._process.start()
        _STARTED.append(self._process.pid or 0)
        child_end.close()

    def draw(self, data: dict[str, Any], out_dir: Path) -> list[Path]:
        """Have the child draw ``data`` into ``out_dir``; on its failure warn once and draw here."""
        try:
            reason = self._ask(data, out_dir)
        except BaseException:
            self.close()      # Ctrl-C, SIGTERM: no child may write into the staging folder once it is removed
            raise
        if isinstance(reason, list):
            return [out_dir / name for name in reason]
        self.close()
        self._warn(f'warning: the plotting process failed ({reason}); drawing the plots in this one')
        return draw_validation(data, out_dir)

    def _ask(self, data: dict[str, Any], out_dir: Path) -> list[str] | str:
        try:
            if self._conn.poll(0):                       # an early answer is an error (the import failed)
                return str(self._conn.recv()[1])
            self._conn.send((data, str(out_dir)))
            if not self._conn.poll(DRAW_TIMEOUT_S):
                return f'no answer within {DRAW_TIMEOUT_S:g} s'
            status, value = self._conn.recv()
        except (EOFError, OSError) as exc:
            code = self._process.exitcode
            return f'exit code {code}' if code is not None else type(exc).__name__
        return value if status == 'ok' else str(value)

    def close(self) -> None:
        """Kill the child if it still runs and reap it (idempotent)."""
        if self._process.is_alive():
            with contextlib.suppress(OSError):
                os.kill(self._process.pid, signal.SIGKILL)
        self._process.join()
        with contextlib.suppress(OSError):
            self._conn.close()
