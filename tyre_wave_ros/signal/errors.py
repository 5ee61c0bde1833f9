"""The exception of the signal-processing package."""

from __future__ import annotations

from ..core.errors import TyreWaveError

__all__ = ['SignalError']


class SignalError(TyreWaveError, ValueError):
    """Bad input to a signal-processing function; the message names the argument and its allowed range."""
