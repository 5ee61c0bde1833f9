"""What a child process that does not exit was doing: its threads' stacks, for the failure message.

conftest.py sets ``PYTHONFAULTHANDLER=1`` for every test process, and child
processes inherit it: a Python child that gets SIGABRT then writes the
traceback of every thread to its stderr before it dies.  A test that waits
for a node to exit and times out calls :func:`abort_for_stacks`: the stacks
land in the node's log, which the failure message shows, so a hang seen once
on a loaded machine says where it hung (an rclpy call, a DDS clean-up, a lock).
"""

from __future__ import annotations

import signal
import subprocess

__all__ = ['abort_for_stacks']


def abort_for_stacks(proc: subprocess.Popen, wait_s: float = 10.0) -> None:
    """Send ``proc`` SIGABRT (its Python stacks go to its stderr), wait ``wait_s``, then kill it if still there."""
    if proc.poll() is not None:
        return
    proc.send_signal(signal.SIGABRT)
    try:
        proc.wait(wait_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
