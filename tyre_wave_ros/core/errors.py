"""The base of every exception the package raises on purpose.

``except TyreWaveError`` catches them all: bad parameters, quantities,
frequencies, files, bags, spectra, signals, campaigns, command-line use.  Each
subclass that is also a ``ValueError`` (a bad value) stays one, so existing
``except ValueError`` clauses keep working.
"""

from __future__ import annotations

__all__ = ['TyreWaveError', 'short_reason']


class TyreWaveError(Exception):
    """An expected failure of this package, with a message meant for the user (one line)."""


def short_reason(exc: BaseException, limit: int = 300) -> str:
    """Return ``exc``'s message on one line (runs of white space as one space) of at most ``limit`` characters.

    An exception without a message gives its class name; a longer message is
    cut and ends in ``...``.  Used wherever a library error is quoted inside
    one of this package's own messages.
    """
    text = ' '.join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= limit else text[:limit - 3] + '...'
