"""What every ``tyre-wave`` subcommand shares: the one-line error, the parser class, argument types.

Imports only the standard library (and, once ``--workers`` is parsed, the CPU count of
:mod:`tyre_wave_ros.campaign.engine`), so a subcommand module can import it without the others.
"""

from __future__ import annotations

import argparse
import re
from collections.abc import Callable

from ..core.errors import TyreWaveError

__all__ = ['EXIT_INTERNAL', 'EXIT_USAGE', 'MAX_SEED', 'MAX_WAIT_S', 'ArgumentParser', 'CliError', 'check_out_folder',
           'local_workers', 'one_line', 'positive_int', 'seconds', 'whole_number']

EXIT_USAGE = 2
#: Exit code of an unexpected failure (a bug: please report it with TYRE_WAVE_TRACEBACK=1 output).
EXIT_INTERNAL = 1
#: Longest error line printed, characters (user text is echoed in messages: never without bound).
MAX_MESSAGE_CHARS = 2000


#: Every character str.splitlines() breaks at (\n, \r, \v, \f, \x1c-\x1e, \x85, \u2028, \u2029).
_LINE_BREAKS = re.compile('[\n\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029]')


def one_line(text: str, limit: int = MAX_MESSAGE_CHARS) -> str:
    """Return ``text`` as one line (line breaks escaped as in repr) of at most ``limit`` characters."""
    text = _LINE_BREAKS.sub(lambda m: repr(m.group())[1:-1], str(text))
    return text if len(text) <= limit else text[:limit] + f'... ({len(text)} characters)'


class CliError(TyreWaveError):
    """An expected failure: bad arguments, a bad config or input file; printed as one line."""


#: Longest wait any subcommand accepts (``--timeout``, ``--wait``, ``--answer-timeout``), seconds: one day.
MAX_WAIT_S = 86_400.0
#: Largest ``--seed``: numpy's generators take any whole number >= 0; this is the largest of 64 bits.
MAX_SEED = 2**64 - 1


def whole_number(low: int, high: int, why: str = '') -> Callable[[str], int]:
    """Return an argparse ``type``: a whole number from ``low`` to ``high``; ``why`` explains the upper bound.

    Bounds keep an absurd count (a billion fit starts, more worker processes
    than the machine can run) from starting work that fills the memory or
    never ends: it is refused while the arguments are parsed, with the range.
    """
    allowed = f'allowed: {low} to {high}{f", {why}" if why else ""}'

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'expected a whole number >= {low}, got {text!r} ({allowed})') from None
        if value < low:
            raise argparse.ArgumentTypeError(f'expected a whole number >= {low}, got {text} ({allowed})')
        if value > high:
            raise argparse.ArgumentTypeError(f'expected a whole number <= {high}, got {text} ({allowed})')
        return value

    parse.__name__ = 'whole number'
    return parse


def seconds(high: float = MAX_WAIT_S, *, zero: bool = True, why: str = 'one day') -> Callable[[str], float]:
    """Return an argparse ``type``: a number of seconds, finite, >= 0 (> 0 unless ``zero``) and <= ``high``."""
    low = '>= 0' if zero else '> 0'

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'expected a number of seconds {low}, got {text!r}') from None
        if not (value >= 0 if zero else value > 0) or not value <= high:
            raise argparse.ArgumentTypeError(f'expected a number of seconds {low} and <= {high:g} ({why}), got '
                                             f'{text}')
        return value

    parse.__name__ = 'seconds'
    return parse


def local_workers(text: str) -> int:
    """Parse ``--workers``: a whole number from 1 to :func:`~tyre_wave_ros.campaign.engine.max_local_workers`."""
    from ..campaign.engine import MAX_WORKERS_PER_CPU, cpu_count, max_local_workers

    return whole_number(1, max_local_workers(), f'{MAX_WORKERS_PER_CPU} per CPU, {cpu_count()} CPUs here')(text)


def positive_int(text: str) -> int:
    """Return ``text`` as a whole number >= 1 (an argparse ``type`` for counts: messages, bins, workers, starts)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a whole number >= 1, got {text!r}') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'expected a whole number >= 1, got {text}')
    return value


def check_out_folder(path: str, option: str = '--out') -> None:
    """Refuse an output folder ``path`` that exists and is not a folder (:class:`CliError` naming ``option``)."""
    import os

    if os.path.lexists(path) and not os.path.isdir(path):
        raise CliError(f'{option} {path} exists and is not a folder; give a folder (created if needed)')


class ArgumentParser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line and exit code 2."""

    def error(self, message: str) -> None:  # noqa: D102 (argparse API)
        self.exit(EXIT_USAGE, one_line(f'{self.prog}: error: {message} (see {self.prog} --help)') + '\n')


