"""A one-line progress bar on stderr (no extra dependency)."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ['Progress']


class Progress:
    """Redraw ``label [####....] done/total extra, elapsed`` at most ``rate_hz`` times a second.

    Drawn only when ``enabled`` (the tools enable it when stderr is a terminal,
    or on ``--progress``); :meth:`close` ends the line.
    """

    def __init__(self, label: str, total: int, enabled: bool, stream: TextIO | None = None,
                 rate_hz: float = 8.0, width: int = 30) -> None:
        self.label = label
        self.total = max(int(total), 0)
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.width = width
        self._period = 1.0 / rate_hz
        self._start = time.monotonic()
        self._last = -1.0
        self._drawn = False

    @property
    def elapsed_s(self) -> float:
        """Seconds since the bar was created."""
        return time.monotonic() - self._start

    def update(self, done: int, extra: str = '', force: bool = False) -> None:
        """Redraw with ``done`` items finished (throttled unless ``force``)."""
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self._last < self._period:
            return
        self._last = now
        frac = min(done / self.total, 1.0) if self.total else 1.0
        filled = int(round(frac * self.width))
        bar = '#' * filled + '.' * (self.width - filled)
        extra = f' {extra}' if extra else ''
        self.stream.write(f'\r{self.label} [{bar}] {done}/{self.total}{extra}, {now - self._start:.1f} s ')
        self.stream.flush()
        self._drawn = True

    def close(self, done: int, extra: str = '') -> None:
        """Draw the final state and end the line."""
        if not self.enabled:
            return
        self.update(done, extra, force=True)
        if self._drawn:
            self.stream.write('\n')
            self.stream.flush()
