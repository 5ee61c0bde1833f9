"""The exception of the bag tools (SIGTERM's :class:`..shutdown_signals.Terminated` lives beside the signals)."""

from __future__ import annotations

from ..core.errors import TyreWaveError

__all__ = ['BagError']


class BagError(TyreWaveError):
    """A bag, topic or message cannot be used; the text names the bag, the topic and the message index.

    The ``tyre-wave`` bag subcommands print it as one line and exit with code 2.
    """
