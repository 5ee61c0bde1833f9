"""Ratio benchmarks: a subject and its floor timed in alternation in one run, their ratio reported.

The machine's speed moves by tens of per cent within minutes, so an absolute
time says little; the ratio of a subject to a floor measured in the same run
(the same work done the cheapest way the platform allows, or the previous
implementation) carries over.  :func:`compare` times two callables, and
:func:`compare_commands` two commands as fresh processes, alternating
subject, floor, subject, floor ... for at least :data:`MIN_PAIRS` pairs after
untimed warm-up pairs, so that a change of speed hits both sides alike.
A :class:`Comparison` holds the times and gives min/median/max of each side
and the median of the per-pair ratios (subject / floor): one printed line per
comparison (:meth:`Comparison.line`) and, with ``--json FILE``, a JSON list
(:func:`write_json`).

Used by the ``bench/bench_*.py`` scripts (``sys.path`` has ``bench/`` first when
one of them runs): ``from ratio import add_ratio_arguments, compare, write_json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ['MIN_PAIRS', 'Comparison', 'add_ratio_arguments', 'compare', 'compare_commands', 'write_json']

#: Fewest timed pairs a comparison accepts: a median of fewer says little on a shared machine.
MIN_PAIRS = 5

Timer = Callable[[], float]


def _span(values: Sequence[float]) -> tuple[float, float, float]:
    return min(values), statistics.median(values), max(values)


def _unit(seconds: float) -> tuple[str, float]:
    """Return the unit (s, ms or us) that shows ``seconds`` with a few digits, and its factor."""
    if seconds >= 1.0:
        return 's', 1.0
    if seconds >= 1e-3:
        return 'ms', 1e3
    return 'us', 1e6


@dataclass(frozen=True)
class Comparison:
    """The timed pairs of one comparison, in seconds, in the order they ran (warm-up left out)."""

    label: str
    subject: str
    floor: str
    subject_s: tuple[float, ...]
    floor_s: tuple[float, ...]

    @property
    def pairs(self) -> int:
        """Timed pairs."""
        return len(self.subject_s)

    @property
    def ratios(self) -> tuple[float, ...]:
        """Subject / floor of each pair."""
        return tuple(s / f for s, f in zip(self.subject_s, self.floor_s, strict=True))

    @property
    def subject_span_s(self) -> tuple[float, float, float]:
        """Min, median, max of the subject's times, s."""
        return _span(self.subject_s)

    @property
    def floor_span_s(self) -> tuple[float, float, float]:
        """Min, median, max of the floor's times, s."""
        return _span(self.floor_s)

    @property
    def ratio_span(self) -> tuple[float, float, float]:
        """Min, median, max of the per-pair ratios (the median is the figure to report)."""
        return _span(self.ratios)

    @property
    def median_ratio(self) -> float:
        """Median of the per-pair ratios subject / floor."""
        return self.ratio_span[1]

    def line(self) -> str:
        """One line: min/median/max of both sides and the median per-pair ratio with its min and max."""
        unit, factor = _unit(self.floor_span_s[1])

        def times(span: tuple[float, float, float]) -> str:
            return '/'.join(f'{v * factor:.4g}' for v in span)

        lo, mid, hi = self.ratio_span
        return (f'{self.label}: {self.subject} {times(self.subject_span_s)} {unit}, {self.floor} '
                f'{times(self.floor_span_s)} {unit} (min/median/max); {self.subject} / {self.floor} = {mid:.3g}x '
                f'median of {self.pairs} alternating pairs (min {lo:.3g}x, max {hi:.3g}x)')

    def as_dict(self) -> dict[str, Any]:
        """Return the comparison as JSON-ready values (times in s)."""
        s_lo, s_mid, s_hi = self.subject_span_s
        f_lo, f_mid, f_hi = self.floor_span_s
        r_lo, r_mid, r_hi = self.ratio_span
        return {'label': self.label, 'subject': self.subject, 'floor': self.floor, 'pairs': self.pairs,
                'subject_s': list(self.subject_s), 'floor_s': list(self.floor_s), 'ratios': list(self.ratios),
                'subject_min_s': s_lo, 'subject_median_s': s_mid, 'subject_max_s': s_hi,
                'floor_min_s': f_lo, 'floor_median_s': f_mid, 'floor_max_s': f_hi,
                'ratio_min': r_lo, 'ratio_median': r_mid, 'ratio_max': r_hi}


def _check_counts(pairs: int, warmup: int) -> None:
    if pairs < MIN_PAIRS:
        raise ValueError(f'pairs = {pairs}; a ratio needs at least {MIN_PAIRS} alternating pairs')
    if warmup < 0:
        raise ValueError(f'warmup = {warmup}; it must be >= 0 pairs')


def _alternate(label: str, subject: Callable[[], object], floor: Callable[[], object], pairs: int, warmup: int,
               timer: Timer, names: tuple[str, str]) -> Comparison:
    _check_counts(pairs, warmup)
    subject_s: list[float] = []
    floor_s: list[float] = []
    for k in range(warmup + pairs):
        for run, times in ((subject, subject_s), (floor, floor_s)):
            start = timer()
            run()
            elapsed = timer() - start
            if k >= warmup:
                times.append(elapsed)
    if min(floor_s) <= 0:
        raise ValueError(f'{label}: the floor took {min(floor_s)!r} s by this timer; give it more work '
                         'or a finer timer')
    return Comparison(label, names[0], names[1], tuple(subject_s), tuple(floor_s))


def compare(label: str, subject: Callable[[], object], floor: Callable[[], object], *, pairs: int = MIN_PAIRS,
            warmup: int = 1, timer: Timer = time.perf_counter, subject_name: str = 'subject',
            floor_name: str = 'floor') -> Comparison:
    """Time ``subject()`` and ``floor()`` alternately in this process: ``warmup`` untimed pairs, then ``pairs``.

    ``timer`` is read before and after each call (``time.process_time`` counts
    this process's CPU time only, which other jobs on the machine disturb less
    than the wall clock).  Raises ``ValueError`` for fewer than
    :data:`MIN_PAIRS` pairs or a floor that took no time.
    """
    return _alternate(label, subject, floor, pairs, warmup, timer, (subject_name, floor_name))


def compare_commands(label: str, subject: Sequence[str], floor: Sequence[str], *, pairs: int = MIN_PAIRS,
                     warmup: int = 1, timer: Timer = time.perf_counter, subject_name: str = 'subject',
                     floor_name: str = 'floor', env: Mapping[str, str] | None = None,
                     cwd: str | Path | None = None) -> Comparison:
    """Run the commands ``subject`` and ``floor`` alternately, each time as a fresh process, and time them.

    The output of both is discarded; a command that fails stops the comparison
    (``subprocess.CalledProcessError``).  Otherwise as :func:`compare`.
    """
    def runner(command: Sequence[str]) -> Callable[[], object]:
        return lambda: subprocess.run(list(command), check=True, stdout=subprocess.DEVNULL,
                                      env=None if env is None else dict(env), cwd=cwd)

    return _alternate(label, runner(subject), runner(floor), pairs, warmup, timer, (subject_name, floor_name))


def add_ratio_arguments(parser: argparse.ArgumentParser, pairs: int = 7) -> None:
    """Add ``--pairs`` (timed alternating pairs, default ``pairs``) and ``--json FILE`` to a benchmark's parser."""
    parser.add_argument('--pairs', type=int, default=pairs,
                        help=f'timed alternating pairs per comparison, >= {MIN_PAIRS} (default {pairs}), '
                             'after one untimed warm-up pair')
    parser.add_argument('--json', metavar='FILE',
                        help="also write the comparisons as a JSON list to FILE ('-' for standard output)")


def write_json(comparisons: Sequence[Comparison], path: str | None) -> None:
    """Write ``comparisons`` as a JSON list to ``path`` (``'-'``: standard output; ``None``: nothing)."""
    if path is None:
        return
    text = json.dumps([c.as_dict() for c in comparisons], indent=1) + '\n'
    if path == '-':
        sys.stdout.write(text)
    else:
        Path(path).write_text(text)
