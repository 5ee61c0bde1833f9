"""The ``tyre-wave`` command: model, ROS client and bag tools as subcommands.

Subcommands live in small modules, each with a ``register(subparsers)``
function (see :data:`SUBCOMMAND_MODULES`); this module only assembles them and
turns every expected failure into one line on stderr and exit code 2.
"""

from __future__ import annotations

import importlib
import sys
import warnings
from collections.abc import Sequence

from ..core.errors import TyreWaveError
from ..process.allocator import keep_freed_memory
from ..process.shutdown_signals import Terminated, sigterm_raises
from .arguments import EXIT_INTERNAL, EXIT_USAGE, ArgumentParser, one_line

__all__ = ['build_parser', 'main']

#: Modules contributing subcommands, in help order.  A module that cannot be
#: imported (for example the bag tools without rosbags) is skipped.
SUBCOMMAND_MODULES = (
    'tyre_wave_ros.cli.model',
    'tyre_wave_ros.cli.signal',
    'tyre_wave_ros.cli.ros',
    'tyre_wave_ros.cli.param',
    'tyre_wave_ros.cli.bag',
    'tyre_wave_ros.cli.campaign',
    'tyre_wave_ros.cli.time_response',
    'tyre_wave_ros.cli.time',
)

def build_parser() -> ArgumentParser:
    """Return the ``tyre-wave`` parser with every available subcommand."""
    parser = ArgumentParser(
        prog='tyre-wave',
        description="Pinnington's wave model of a pneumatic tyre: side-wall and hub-force "
                    'transfer functions, the paper\'s figures, and ROS 2 / bag tools.',
        epilog='Run "tyre-wave SUBCOMMAND --help" for the options of each subcommand. Environment: '
               'TYRE_WAVE_TRACEBACK=1 prints the traceback of an unexpected failure; '
               'TYRE_WAVE_KEEP_FREED_MEMORY=0 leaves glibc malloc at its default (tyre-wave keeps freed '
               'memory for reuse, docs/node.md); TYRE_WAVE_DROP_BEHIND=0 keeps all of a written MCAP bag '
               'in the page cache (by default only its last 48 MiB or so stay, docs/bags.md).')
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
    """Run ``tyre-wave``; return the exit code.

    0 on success; 2 with one line on stderr for every expected failure (bad
    arguments, files or input, a model without a finite answer); 130 when
    interrupted (Ctrl-C), 143 when terminated (SIGTERM: a batch system,
    ``kill``; every ``finally`` runs, so partial outputs are removed as on
    Ctrl-C); 1 with one line for an unexpected failure (a bug; set
    ``TYRE_WAVE_TRACEBACK=1`` to see the traceback).  Warnings are printed as
    one line each, ``tyre-wave CMD: warning: ...``.

    SIGTERM is :class:`~tyre_wave_ros.process.shutdown_signals.Terminated`
    in every subcommand.  Those that talk to ROS
    (``set_defaults(ros_signals=True)``) run rclpy in a context of their own,
    for which rclpy installs no signal handler (its handlers come only with
    the default context), so Ctrl-C is Python's ``KeyboardInterrupt`` there
    too, and SIGTERM would otherwise kill them outright (``replay
    --record-out`` then left its hidden partial bag behind).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    prefix = f'tyre-wave {args.command}'
    keep_freed_memory()          # large numpy temporaries reused, not faulted in again each call (allocator.py)

    def show_warning(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ANN001
        print(one_line(f'{prefix}: warning: {message}'), file=sys.stderr)

    with warnings.catch_warnings():
        warnings.showwarning = show_warning
        try:
            with sigterm_raises():
                return int(args.handler(args) or 0)
        except Terminated:
            print(f'{prefix}: terminated', file=sys.stderr)
            return 143
        except TyreWaveError as exc:     # CliError and every other error of the package: one line
            print(one_line(f'{prefix}: error: {exc}'), file=sys.stderr)
            return EXIT_USAGE
        except KeyboardInterrupt:
            print(f'{prefix}: interrupted', file=sys.stderr)
            return 130
        except BrokenPipeError:
            return 0
        except MemoryError:
            print(f'{prefix}: error: out of memory (ask for fewer frequencies or messages)', file=sys.stderr)
            return EXIT_USAGE
        except Exception as exc:  # noqa: BLE001 - never a traceback unless asked for
            import os

            if os.environ.get('TYRE_WAVE_TRACEBACK'):
                raise
            print(one_line(f'{prefix}: internal error: {type(exc).__name__}: {exc} (a bug: please report it; '
                           'TYRE_WAVE_TRACEBACK=1 shows the traceback)'), file=sys.stderr)
            return EXIT_INTERNAL


