"""The exceptions of the bag tools, and SIGTERM turned into one (:mod:`..shutdown_signals`)."""

from __future__ import annotations

from ..shutdown_signals import Terminated, sigterm_raises

__all__ = ['BagError', 'Terminated', 'sigterm_raises']


class BagError(Exception):
    """A bag, topic or message cannot be used; the text names the bag, the topic and the message index.

    The ``tyre-wave`` bag subcommands print it as one line and exit with code 2.
    """
