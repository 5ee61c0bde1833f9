"""What a child process that does not exit was doing: its threads' stacks, for the failure message.

conftest.py sets ``PYTHONFAULTHANDLER=1`` for every test process, and child
processes inherit it: a Python child that gets SIGABRT then writes the
traceback of every thread to its stderr before it dies.  A test that waits
for a node to exit and times out calls :func:`abort_for_stacks`: first the
native stacks (gdb, where there is one and it may attach; a hang inside Fast
DDS or at the interpreter's exit has no Python frame to show), then the Python
ones land in the node's log, which the failure message shows, so a hang seen
once on a loaded machine says where it hung.
"""

from __future__ import annotations

import shutil
import signal
import subprocess

__all__ = ['abort_for_stacks']

#: Frames per thread of the native stacks, and the seconds gdb may take.
NATIVE_FRAMES = 25
GDB_TIMEOUT_S = 30.0


def native_stacks(pid: int) -> str:
    """Return every thread's native stack of process ``pid`` as gdb prints it, or why there is none."""
    gdb = shutil.which('gdb')
    if gdb is None:
        return '(no gdb for the native stacks)'
    try:
        out = subprocess.run([gdb, '-p', str(pid), '-batch', '-nx', '-ex', f'thread apply all bt {NATIVE_FRAMES}'],
                             capture_output=True, text=True, timeout=GDB_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return f'(gdb took over {GDB_TIMEOUT_S:g} s)'
    lines = [line[:200] for line in out.stdout.splitlines() if line.startswith(('Thread ', '#'))]
    return '\n'.join(lines) if lines else f'(gdb could not attach: {out.stderr.strip()[-300:]})'


def abort_for_stacks(proc: subprocess.Popen, wait_s: float = 10.0) -> str:
    """Return ``proc``'s native stacks, then send it SIGABRT (its Python stacks go to its stderr) and reap it.

    After ``wait_s`` without an exit it is killed.  Returns '' if it had already exited.
    """
    if proc.poll() is not None:
        return ''
    native = native_stacks(proc.pid)
    proc.send_signal(signal.SIGABRT)
    try:
        proc.wait(wait_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    return f'native stacks of {proc.pid}:\n{native}'
