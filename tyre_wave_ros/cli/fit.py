"""``tyre-wave fit --starts K``: the multi-start options and their report (the fits run in campaign.fits).

The K fits are independent Dask tasks, on a LocalCluster of ``--workers``
processes or on an existing cluster (``--scheduler``), like ``tyre-wave
campaign``.  The start points and so the result depend only on ``--seed``,
not on the number of workers or the order in which the fits finish.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import TYPE_CHECKING

from .arguments import CliError, positive_int

if TYPE_CHECKING:   # imported when used, so that `tyre-wave --help` does not load scipy.stats
    from ..model.fitting import Measurement
    from ..model.multistart import MultiStartResult
    from ..model.parameters import TyreParameters

__all__ = ['add_arguments', 'bounds_from_args', 'print_multistart', 'run_multistart_cli', 'wants_multistart']


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add ``--starts``, ``--seed``, ``--bound`` and ``--workers | --scheduler`` to the ``fit`` parser."""
    p.add_argument('--starts', type=positive_int, default=1, metavar='K',
                   help='multi-start: K fits, from the --config values and K-1 seeded Latin-hypercube points over '
                        'the parameter bounds, in parallel on Dask; keeps the best and reports the spread of the '
                        'fitted values across the starts that reach the best cost (default: 1, a single fit)')
    p.add_argument('--seed', type=int, default=0, metavar='S', help='seed of the start points (default: 0)')
    p.add_argument('--bound', nargs=3, action='append', metavar=('NAME', 'LOW', 'HIGH'),
                   help='narrow the allowed range of a fitted parameter (and so the region of the starts), in its '
                        'unit; repeatable (default: the schema range, see "tyre-wave params")')
    g = p.add_mutually_exclusive_group()
    g.add_argument('--workers', type=positive_int, metavar='N',
                   help='with --starts: local Dask worker processes (default: the number of CPUs)')
    g.add_argument('--scheduler', metavar='ADDRESS',
                   help='with --starts: an existing Dask cluster, e.g. tcp://host:8786')


def bounds_from_args(args: argparse.Namespace) -> dict[str, tuple[float, float]] | None:
    """Return ``{name: (low, high)}`` from ``--bound`` options, checked (CliError names the bad one)."""
    if not args.bound:
        return None
    out: dict[str, tuple[float, float]] = {}
    for name, low, high in args.bound:
        try:
            lo, hi = float(low), float(high)
        except ValueError:
            raise CliError(f'--bound {name} {low} {high}: LOW and HIGH must be numbers') from None
        if not (lo < hi):
            raise CliError(f'--bound {name} {low} {high}: needs LOW < HIGH')
        if name not in args.parameter:
            raise CliError(f'--bound {name}: not one of the fitted parameters ({", ".join(args.parameter)})')
        out[name] = (lo, hi)
    return out


def wants_multistart(args: argparse.Namespace) -> bool:
    """Return True when the options ask for the Dask multi-start driver."""
    return args.starts > 1 or args.workers is not None or args.scheduler is not None


def run_multistart_cli(args: argparse.Namespace, tyre: TyreParameters, measurements: Sequence[Measurement],
                       sources: Sequence[str]) -> int:
    """Run ``tyre-wave fit --starts K`` and print the best fit and the spread; return the exit code."""
    from ..campaign.engine import EngineError
    from ..campaign.fits import run_multistart_on_dask
    from ..model.fitting import FitError
    from ..model.parameters import ParameterError, dump_tyre_yaml
    from ..model.quantities import QuantityError

    bounds = bounds_from_args(args)
    try:
        result = run_multistart_on_dask(tyre, measurements, args.parameter, starts=args.starts, seed=args.seed,
                                        bounds=bounds, phase_weight=args.phase_weight,
                                        max_evaluations=args.max_evaluations, workers=args.workers,
                                        scheduler=args.scheduler, quiet=args.quiet)
    except EngineError as exc:
        raise CliError(str(exc)) from None
    except (FitError, ParameterError, QuantityError) as exc:
        raise CliError(str(exc)) from None
    print_multistart(result, args.parameter)
    if args.out:
        best = result.result
        header = (f'Fitted by tyre-wave fit --starts {args.starts} --seed {args.seed} from '
                  f'{args.config or "the default tyre"} to ' + ', '.join(sources)
                  + f'\nbest start {result.best.index}, rms level error {best.rms_level_error_db:.3f} dB; fitted: '
                  + ', '.join(args.parameter))
        try:
            dump_tyre_yaml(best.tyre, args.out, header=header)
        except OSError as exc:
            raise CliError(f'cannot write {args.out}: {exc.strerror or exc}') from None
        print(f'wrote {args.out}')
    return 0


def print_multistart(result: MultiStartResult, names: Sequence[str]) -> None:
    """Print every start, the best fit and the spread of the starts that reach the best cost (stdout)."""
    failed = [o for o in result.outcomes if o.result is None]
    print(f'multi-start: {len(result.outcomes)} starts, {len(result.outcomes) - len(failed)} fitted, '
          f'{len(failed)} failed')
    print('  start  rms_db        evaluations  ' + '  '.join(f'{n:>14}' for n in names) + '   (fitted values)')
    for o in result.outcomes:
        if o.result is None:
            print(f'  {o.index:5d}  failed: {o.error}')
            continue
        r = o.result
        mark = '*' if o.index in result.at_best else ' '
        print(f'{mark} {o.index:5d}  {r.rms_level_error_db:12.6g}  {r.evaluations:11d}  '
              + '  '.join(f'{r.fitted[n]:14.6g}' for n in names))
    best = result.result
    print(f'best: start {result.best.index}, rms level error {best.initial_rms_level_error_db:.3f} dB -> '
          f'{best.rms_level_error_db:.3f} dB after {best.evaluations} evaluations ({best.message})')
    for name in names:
        print(f'  {name}: {result.best.start[name]:.6g} -> {best.fitted[name]:.6g}')
    if len(best.per_measurement_rms_db) > 1:
        for label, rms in best.per_measurement_rms_db.items():
            print(f'  rms level error of {label}: {rms:.3f} dB')
    print(f'identifiability: {len(result.at_best)} of {len(result.outcomes)} starts (marked *) within '
          f'{result.tolerance_db:.3g} dB of the best cost; their fitted values:')
    for name in names:
        s = result.spread[name]
        print(f'  {name}: {s["min"]:.6g} .. {s["max"]:.6g} (spread {100 * s["relative"]:.3g} % of the best)')
    if len(result.at_best) == 1:
        print('  (only the best start reached that cost: no evidence on identifiability either way; try more '
              '--starts or narrower --bound ranges)')
