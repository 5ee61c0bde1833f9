"""What every ``tyre-wave`` subcommand shares: the one-line error, the parser class, argument types.

Imports only the standard library, so a subcommand module can import it without the others.
"""

from __future__ import annotations

import argparse
import re

from ..core.errors import TyreWaveError

__all__ = ['EXIT_INTERNAL', 'EXIT_USAGE', 'ArgumentParser', 'CliError', 'one_line', 'positive_int']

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


def positive_int(text: str) -> int:
    """Return ``text`` as a whole number >= 1 (an argparse ``type`` for counts: messages, bins, workers, starts)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a whole number >= 1, got {text!r}') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'expected a whole number >= 1, got {text}')
    return value


class ArgumentParser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line and exit code 2."""

    def error(self, message: str) -> None:  # noqa: D102 (argparse API)
        self.exit(EXIT_USAGE, one_line(f'{self.prog}: error: {message} (see {self.prog} --help)') + '\n')


