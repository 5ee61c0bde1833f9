"""SIGINT and SIGTERM (no ROS import): the node executables stop cleanly, never die of a second signal.

The ``tyre-wave`` commands that do not use ROS turn SIGTERM into :class:`Terminated`
(:func:`sigterm_raises`, installed by ``tyre_wave_ros.cli.main.main``), so their outputs are cleaned up as
on Ctrl-C.  For the node executables:

Before ``rclpy.init`` a signal stops the start-up (``KeyboardInterrupt``).
After it, rclpy's own handler shuts the context down, so ``spin`` returns,
and then passes the signal on to the Python handler: that one must not raise,
or a ``KeyboardInterrupt`` fires at whatever bytecode runs next (a
``Future.__del__``, ``destroy_node``), printed as a traceback. Once the node
shuts down, both signals are ignored: a terminal's Ctrl-C reaches every
process of the group and ``ros2 launch`` then signals each node again, and
the interpreter's exit resets a Python handler to the default, so that second
signal would kill the process ("process has died, exit code -2" under launch).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from types import FrameType

__all__ = ['ShutdownSignals', 'Terminated', 'sigterm_raises']

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@dataclass
class ShutdownSignals:
    """The handlers of one process; :meth:`install` before ``rclpy.init``, :meth:`initialised` right after it."""

    #: Set by the first SIGINT or SIGTERM.
    signalled: threading.Event = field(default_factory=threading.Event)
    _initialised: threading.Event = field(default_factory=threading.Event)

    def install(self) -> ShutdownSignals:
        """Install the handlers (rclpy.init, later, puts its own in front and passes signals on to them)."""
        for number in _SIGNALS:
            signal.signal(number, self._on_signal)
        return self

    def initialised(self) -> None:
        """Mark rclpy as initialised: from now on a signal only shuts rclpy down (its handler does that)."""
        self._initialised.set()

    @staticmethod
    def ignore() -> None:
        """Ignore both signals from now on (the clean-up and the interpreter's exit run to the end)."""
        for number in _SIGNALS:
            signal.signal(number, signal.SIG_IGN)

    def _on_signal(self, number: int, frame: FrameType | None) -> None:
        self.signalled.set()
        if not self._initialised.is_set():
            raise KeyboardInterrupt


class Terminated(BaseException):
    """SIGTERM arrived (see :func:`sigterm_raises`); like ``KeyboardInterrupt``, every ``finally`` runs."""


@contextlib.contextmanager
def sigterm_raises() -> Iterator[None]:
    """Turn SIGTERM into :class:`Terminated` while inside, so partial outputs are cleaned up as on Ctrl-C.

    Only in the main thread (where Python handles signals); elsewhere it does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        raise Terminated

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
