"""The base of every exception the package raises on purpose.

``except TyreWaveError`` catches them all: bad parameters, quantities,
frequencies, files, bags, spectra, signals, campaigns, command-line use.  Each
subclass that is also a ``ValueError`` (a bad value) stays one, so existing
``except ValueError`` clauses keep working.
"""

from __future__ import annotations

__all__ = ['TyreWaveError']


class TyreWaveError(Exception):
    """An expected failure of this package, with a message meant for the user (one line)."""
