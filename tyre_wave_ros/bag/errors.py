"""The exceptions of the bag tools, and SIGTERM turned into one."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

__all__ = ['BagError', 'Terminated', 'sigterm_raises']


class BagError(Exception):
    """A bag, topic or message cannot be used; the text names the bag, the topic and the message index.

    The ``tyre-wave`` bag subcommands print it as one line and exit with code 2.
    """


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

    def handler(signum: int, frame: object) -> None:
        raise Terminated

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
