"""The ``tyre-wave`` command: model, ROS client and bag tools as subcommands.

Subcommands live in small modules, each with a ``register(subparsers)``
function (see :data:`SUBCOMMAND_MODULES`); this module only assembles them and
turns every expected failure into one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

__all__ = ['CliError', 'ArgumentParser', 'build_parser', 'main']

#: Modules contributing subcommands, in help order.  A module that cannot be
#: imported (for example the bag tools without rosbags) is skipped.
SUBCOMMAND_MODULES = (
    'tyre_wave_ros.cli_model',
    'tyre_wave_ros.cli_ros',
    'tyre_wave_ros.bag.cli',
)

EXIT_USAGE = 2


class CliError(Exception):
    """An expected failure: bad arguments, a bad config or input file; printed as one line."""


class ArgumentParser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line and exit code 2."""

    def error(self, message: str) -> None:  # noqa: D102 (argparse API)
        self.exit(EXIT_USAGE, f'{self.prog}: error: {message} (see {self.prog} --help)\n')


def build_parser() -> ArgumentParser:
    """Return the ``tyre-wave`` parser with every available subcommand."""
    parser = ArgumentParser(
        prog='tyre-wave',
        description="Pinnington's wave model of a pneumatic tyre: side-wall and hub-force "
                    'transfer functions, the paper\'s figures, and ROS 2 / bag tools.',
        epilog='Run "tyre-wave SUBCOMMAND --help" for the options of each subcommand.')
    sub = parser.add_subparsers(dest='command', metavar='SUBCOMMAND', parser_class=ArgumentParser)
    sub.required = True
    for module_name in SUBCOMMAND_MODULES:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name and module_name.startswith(exc.name):
                continue  # that group of subcommands is not part of this installation
            raise
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``tyre-wave``; return the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except CliError as exc:
        print(f'tyre-wave {args.command}: error: {exc}', file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f'tyre-wave {args.command}: interrupted', file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == '__main__':
    # Run the package's copy of this module, not __main__'s: subcommand modules raise
    # tyre_wave_ros.cli.CliError, which a second copy of the class would not catch.
    from tyre_wave_ros.cli import main as _package_main

    sys.exit(_package_main())
