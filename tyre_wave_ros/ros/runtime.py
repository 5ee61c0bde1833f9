"""Run-time helpers of ``tyre_wave_node`` (no ROS imports): echo limits, refusals, finiteness, input gaps.

* :func:`clip` bounds every client string the node echoes (quantity names,
  ``frame_id``, ...) in logs, answers and ``/diagnostics``;
* :class:`Refused` is what the node's caches store for a (tyre, grid) that
  cannot be served, so a failing grid is computed once, not on every message;
* :func:`first_non_finite` finds the first frequency whose result is not a
  finite number, so the node refuses it instead of publishing inf/NaN;
* :class:`SequenceGaps` counts input messages lost before the node could take
  them, from the publication sequence numbers DDS hands to the callback.

No physics here.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

__all__ = ['ECHO_LIMIT', 'TEXT_LIMIT', 'Refused', 'SequenceGaps', 'clip', 'first_non_finite']

#: Characters of a client string (quantity name, frame_id, ...) echoed in logs, answers and diagnostics.
ECHO_LIMIT = 200
#: Characters of any one text the node publishes (an answer's message, ``last_error``, a log line).
TEXT_LIMIT = 2000


def clip(text: object, limit: int = ECHO_LIMIT) -> str:
    """Return ``str(text)`` cut to ``limit`` characters, saying how long it was when it is cut.

    ``clip('x' * 8_000_000)`` is ``'xxx…x… (8000000 characters)'`` with 200 ``x``.
    """
    text = str(text)
    if len(text) <= limit:
        return text
    return f'{text[:limit]}... ({len(text)} characters)'


def quoted(text: str, limit: int = ECHO_LIMIT) -> str:
    """Return ``repr(text)`` of at most about ``limit`` characters (the repr of the clipped text)."""
    if len(text) <= limit:
        return repr(text)
    return f'{text[:limit]!r}... ({len(text)} characters)'


@dataclass(frozen=True)
class Refused:
    """A cached refusal: the (tyre, grid) cannot be served, and why.

    ``internal`` is true when the model raised something other than a
    documented refusal (a bug to report, logged as an error once per grid).
    """

    reason: str
    internal: bool = False


def first_non_finite(arrays: Iterable[np.ndarray]) -> int | None:
    """Return the first index at which any of ``arrays`` (same length) is inf or NaN, or None if all are finite."""
    first = None
    for a in arrays:
        bad = ~np.isfinite(a)
        if bad.any():
            i = int(np.argmax(bad))
            first = i if first is None else min(first, i)
    return first


class SequenceGaps:
    """Count messages missing from the publication sequence numbers of the messages taken.

    DDS numbers each writer's samples 1, 2, 3, ...; rclpy hands the number to a
    subscription callback that takes ``(msg, message_info)`` as
    ``message_info['publication_sequence_number']``, but not the writer's
    identity.  So the messages are sorted into *streams* (one per publisher, in
    practice): a number that continues a stream (``last + 1``) extends it; a
    larger number extends the stream with the nearest smaller last number and
    counts the skipped numbers as lost; a number not larger than any stream's
    last opens a new stream (a new or restarted publisher).  With one publisher
    per topic (one DAQ bridge per wheel) the count is exact; with several it
    is exact as long as no two of them are within a gap of each other.  At most
    ``max_streams`` streams are tracked, least recently extended out first.

    A reader whose KEEP_LAST history overflows drops the oldest samples and
    keeps the newest, so a loss is seen at the next message taken.
    """

    def __init__(self, max_streams: int = 64) -> None:
        self.max_streams = max_streams
        self._last: OrderedDict[int, int] = OrderedDict()   # stream id -> last sequence number
        self._next_id = 0
        self.lost = 0

    def add(self, sequence_number: int | None) -> int:
        """Account for one taken message; return how many messages were found missing before it."""
        if not sequence_number or sequence_number < 0:   # None or 0: the middleware gives no number
            return 0
        best, best_last = None, -1
        for stream, last in self._last.items():
            if last == sequence_number - 1:
                best, best_last = stream, last
                break
            if best_last < last < sequence_number:
                best, best_last = stream, last
        missing = 0
        if best is None:
            best = self._next_id
            self._next_id += 1
        else:
            missing = sequence_number - best_last - 1
        self._last[best] = sequence_number
        self._last.move_to_end(best)
        while len(self._last) > self.max_streams:
            self._last.popitem(last=False)
        self.lost += missing
        return missing
