"""``tyre-wave fit``: its multi-start and uncertainty options and reports, and the ``--uncertainty`` band options.

The K fits of ``--starts K`` are independent Dask tasks, on a LocalCluster of
``--workers`` processes or on an existing cluster (``--scheduler``), like
``tyre-wave campaign``.  The start points and so the result depend only on
``--seed``, not on the number of workers or the order in which the fits finish.

Every fit reports the covariance of its parameters (:mod:`tyre_wave_ros.model.uncertainty`)
and ``--out`` keeps it in the params file; ``tyre-wave stiffness``, ``force-psd`` and
``validate`` read it back with ``--uncertainty FITTED.yaml`` and give prediction bands
(:mod:`tyre_wave_ros.model.prediction_bands`; Monte Carlo on Dask in
:mod:`tyre_wave_ros.campaign.uncertainty`).  The options and their checks shared by
those commands are here.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .arguments import MAX_SEED, CliError, local_workers, whole_number

if TYPE_CHECKING:   # imported when used, so that `tyre-wave --help` does not load scipy.stats
    from ..model.fitting import Measurement
    from ..model.multistart import MultiStartResult
    from ..model.parameters import TyreParameters
    from ..model.prediction_bands import Linearisation, MonteCarloSamples, PredictionBands
    from ..model.uncertainty import ParameterUncertainty

__all__ = ['BandOptions', 'add_arguments', 'add_band_arguments', 'band_config', 'band_options', 'bounds_from_args',
           'print_multistart', 'print_uncertainty', 'run_multistart_cli', 'wants_multistart', 'warn',
           'write_tyre_file']

#: Most ``--samples`` of a Monte Carlo band: each is one evaluation of the model, held in memory.
MAX_SAMPLES = 1_000_000
#: ``--samples`` unless told otherwise.
DEFAULT_SAMPLES = 1000

#: Most ``--starts``: each start is a whole fit, and the start points are made together in memory.
MAX_STARTS = 10_000


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add ``--starts``, ``--seed``, ``--bound`` and ``--workers | --scheduler`` to the ``fit`` parser."""
    p.add_argument('--starts', type=whole_number(1, MAX_STARTS), default=1, metavar='K',
                   help='multi-start: K fits, from the --config values and K-1 seeded Latin-hypercube points over '
                        'the parameter bounds, in parallel on Dask; keeps the best and reports the spread of the '
                        'fitted values across the starts that reach the best cost (default: 1, a single fit; at '
                        f'most {MAX_STARTS})')
    p.add_argument('--seed', type=whole_number(0, MAX_SEED), default=0, metavar='S',
                   help='seed of the start points, a whole number >= 0 (default: 0)')
    p.add_argument('--bound', nargs=3, action='append', metavar=('NAME', 'LOW', 'HIGH'),
                   help='narrow the allowed range of a fitted parameter (and so the region of the starts), in its '
                        'unit; repeatable (default: the schema range, see "tyre-wave params")')
    g = p.add_mutually_exclusive_group()
    g.add_argument('--workers', type=local_workers, metavar='N',
                   help='with --starts: local Dask worker processes, at most two per CPU (default: the number of '
                        'CPUs)')
    g.add_argument('--scheduler', metavar='ADDRESS',
                   help='with --starts: an existing Dask cluster, e.g. tcp://host:8786')
    p.add_argument('--confidence', type=_confidence, default=0.95, metavar='C',
                   help='confidence of the reported parameter intervals, between 0 and 1 (default: 0.95)')
    p.add_argument('--averages', type=whole_number(1, 10**9), metavar='N',
                   help='number of averages n_d behind a measurement\'s "coherence" column (one value for '
                        'every file without an "averages" column): its standard errors are then '
                        'sqrt(1 - coherence) / (sqrt(coherence) sqrt(2 n_d)) (Bendat & Piersol), in dB '
                        '(docs/uncertainty.md)')


def _confidence(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number between 0 and 1, e.g. 0.95, got {text!r}') from None
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f'expected a number between 0 and 1 (exclusive), e.g. 0.95, got {text}')
    return value


def print_uncertainty(unc: ParameterUncertainty, confidence: float,
                      spread: dict[str, dict[str, float]] | None = None) -> None:
    """Print the covariance of a fit: intervals, standard deviations, correlations, condition, what is not seen.

    ``spread`` (multi-start): the fitted values of the starts at the best cost, printed beside.
    """
    names = unc.names
    sd, rel = unc.standard_deviations, unc.relative_standard_deviations
    intervals = unc.intervals(confidence)
    if unc.absolute_errors:
        basis = 'absolute: the residuals were divided by the measurements\' standard errors'
    else:
        basis = (f'scaled by the residual variance, {unc.residual_variance:.4g} (weighted dB^2), from '
                 f'{unc.degrees_of_freedom} degrees of freedom')
    print(f'uncertainty (delta method on the Jacobian at the optimum; {basis}):')
    width = max(len(n) for n in names)
    for j, name in enumerate(names):
        lo, hi = intervals[name]
        if unc.unseen[j]:
            text = 'not determined: the data do not change along it (unbounded)'
        else:
            text = (f'standard deviation {sd[j]:.4g} ({100 * rel[j]:.3g} %), {100 * confidence:g} % interval '
                    f'{lo:.6g} .. {hi:.6g}')
            if not unc.determined[j]:
                text += ' - not determined by the data'
        if unc.at_bound[j]:
            text += ' (on a bound of its range)'
        if spread is not None:
            text += f'; starts at the best cost: {spread[name]["min"]:.6g} .. {spread[name]["max"]:.6g}'
        print(f'  {name:<{width}}  {text}')
    print(f'  condition number of the Jacobian: {unc.condition_number:.4g}')
    if len(names) > 1:
        corr = unc.correlation
        print('  correlation:')
        print('  ' + ' ' * width + ''.join(f'  {f"[{j + 1}]":>7}' for j in range(len(names))))
        for i, name in enumerate(names):
            cells = ''.join(f'  {corr[i, j]:7.3f}' if np.isfinite(corr[i, j]) else f'  {"-":>7}'
                            for j in range(len(names)))
            print(f'  {name:<{width}}{cells}  [{i + 1}]')
    if unc.not_determined:
        print(f'  not determined by the data: {", ".join(unc.not_determined)} (fix them, narrow them with --bound, '
              'or add measurements that see them)')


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
    from ..model.parameters import ParameterError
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
    print_multistart(result, args.parameter, args.confidence)
    if args.out:
        best = result.result
        header = (f'Fitted by tyre-wave fit --starts {args.starts} --seed {args.seed} from '
                  f'{args.config or "the default tyre"} to ' + ', '.join(sources)
                  + f'\nbest start {result.best.index}, rms level error {best.rms_level_error_db:.3f} dB; fitted: '
                  + ', '.join(args.parameter))
        write_tyre_file(best.tyre, args.out, header, best.uncertainty)
        print(f'wrote {args.out}')
    return 0


def write_tyre_file(tyre: TyreParameters, path: str, header: str,
                    uncertainty: ParameterUncertainty | None = None) -> None:
    """Write ``tyre`` as a params file at ``path``, complete or not at all (``fit --out``).

    With ``uncertainty``, its block (:func:`~tyre_wave_ros.model.uncertainty.uncertainty_yaml`) follows the
    tyre's.  The file is written beside ``path`` under a hidden name and renamed over
    it, so a failed write (a full disk, a file-size limit) or SIGTERM leaves
    an earlier file of that name as it was and no partial one.
    """
    import os
    import secrets

    from ..core.outputs import WRITE_ERRORS, write_failed
    from ..model.parameters import dump_tyre_yaml
    from ..model.uncertainty import uncertainty_yaml

    target = Path(path)
    tmp = target.with_name(f'.{target.name}.partial-{secrets.token_hex(6)}')
    try:
        dump_tyre_yaml(tyre, tmp, header=header)
        if uncertainty is not None:
            with tmp.open('a', encoding='utf-8') as stream:
                stream.write(uncertainty_yaml(uncertainty))
        os.replace(tmp, target)
    except WRITE_ERRORS as exc:
        raise write_failed(exc, target.parent, f'the fitted tyre {target.name}') from None
    finally:
        tmp.unlink(missing_ok=True)


def print_multistart(result: MultiStartResult, names: Sequence[str], confidence: float = 0.95) -> None:
    """Print every start, the best fit, the spread of the starts at the best cost and the uncertainty beside it.

    The uncertainty is the best fit's delta-method covariance (stdout).
    """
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
    if best.uncertainty is not None:
        print_uncertainty(best.uncertainty, confidence, spread=result.spread)


# --- --uncertainty FITTED.yaml: prediction bands of stiffness, force-psd and validate -----------------------------

def add_band_arguments(p: argparse.ArgumentParser, dask: bool = True) -> None:
    """Add ``--uncertainty``, ``--confidence``, ``--uncertainty-method``, ``--samples``, ``--seed`` (and Dask)."""
    g = p.add_argument_group('prediction bands (docs/uncertainty.md)')
    g.add_argument('--uncertainty', metavar='FITTED.yaml',
                   help='params file written by "tyre-wave fit --out": adds lower/upper bands from the covariance of '
                        'its fitted parameters; the tyre is --config (its fitted values must be those of the file) '
                        'or, without --config, the file\'s own')
    g.add_argument('--confidence', type=_confidence, default=0.95, metavar='C',
                   help='confidence of the bands, between 0 and 1 (default: 0.95)')
    g.add_argument('--uncertainty-method', choices=('delta', 'montecarlo'), default='delta',
                   help='delta: linearised (J Sigma J^T, fast; warns where the model is not near-linear); '
                        'montecarlo: quantiles of --samples tyres drawn from the covariance (default: delta)')
    g.add_argument('--samples', type=whole_number(2, MAX_SAMPLES), default=DEFAULT_SAMPLES, metavar='N',
                   help=f'Monte Carlo: tyres drawn (default: {DEFAULT_SAMPLES}, at most {MAX_SAMPLES})')
    g.add_argument('--seed', dest='band_seed', type=whole_number(0, MAX_SEED), default=0, metavar='S',
                   help='Monte Carlo: seed of the draws; the same seed gives the same bands anywhere (default: 0)')
    if dask:
        w = g.add_mutually_exclusive_group()
        w.add_argument('--workers', type=local_workers, metavar='N',
                       help='Monte Carlo on a local Dask cluster of N processes (default: in this process)')
        w.add_argument('--scheduler', metavar='ADDRESS',
                       help='Monte Carlo on an existing Dask cluster, e.g. tcp://host:8786')


class BandOptions:
    """The checked band options of one command: the uncertainty read back and how to make the bands."""

    def __init__(self, args: argparse.Namespace, uncertainty: ParameterUncertainty) -> None:
        self.path = str(args.uncertainty)
        self.uncertainty = uncertainty
        self.confidence = float(args.confidence)
        self.method = str(args.uncertainty_method)
        self.samples = int(args.samples)
        self.seed = int(args.band_seed)
        self.workers = getattr(args, 'workers', None)
        self.scheduler = getattr(args, 'scheduler', None)
        self.quiet = bool(getattr(args, 'quiet', False))

    def summary(self) -> dict[str, Any]:
        """Return what the bands are, for JSON outputs and reports."""
        unc = self.uncertainty
        out: dict[str, Any] = {'file': self.path, 'method': self.method, 'confidence': self.confidence,
                               'parameters': list(unc.names), 'not_determined': list(unc.not_determined)}
        if self.method == 'montecarlo':
            out |= {'samples': self.samples, 'seed': self.seed}
        return out

    def monte_carlo(self, response: Callable[[TyreParameters], Any], tyre: TyreParameters) -> MonteCarloSamples:
        """Draw and evaluate the Monte Carlo tyres: in this process, or on Dask with ``--workers``/``--scheduler``."""
        from ..model.prediction_bands import run_monte_carlo
        from ..model.uncertainty import UncertaintyError

        try:
            if self.workers is None and self.scheduler is None:
                return run_monte_carlo(response, tyre, self.uncertainty, self.samples, self.seed)
            from ..campaign.engine import EngineError
            from ..campaign.uncertainty import run_monte_carlo_on_dask

            try:
                return run_monte_carlo_on_dask(response, tyre, self.uncertainty, self.samples, self.seed,
                                               workers=self.workers, scheduler=self.scheduler, quiet=self.quiet)
            except EngineError as exc:
                raise CliError(str(exc)) from None
        except UncertaintyError as exc:
            raise CliError(str(exc)) from None

    def linearise(self, response: Callable[[TyreParameters], Any], tyre: TyreParameters) -> Linearisation:
        """Return the response at the fitted values and its derivatives (:func:`~..prediction_bands.linearise`)."""
        from ..model.prediction_bands import linearise
        from ..model.uncertainty import UncertaintyError

        try:
            return linearise(response, tyre, self.uncertainty)
        except UncertaintyError as exc:
            raise CliError(str(exc)) from None

    def bands(self, response: Callable[[TyreParameters], Any], tyre: TyreParameters, frequency_hz: np.ndarray, *,
              linearisation: Linearisation | None = None, samples: MonteCarloSamples | None = None) -> PredictionBands:
        """Return the bands of ``response`` (delta, or Monte Carlo compared with delta) and print their warnings.

        ``linearisation`` and ``samples`` (Monte Carlo), when the caller has them already, are not made again.
        """
        from ..model.prediction_bands import delta_bands, monte_carlo_bands
        from ..model.uncertainty import UncertaintyError

        lin = linearisation or self.linearise(response, tyre)
        try:
            delta = delta_bands(response, tyre, self.uncertainty, self.confidence, frequency_hz=frequency_hz,
                                linearisation=lin)
            if self.method == 'delta':
                result = delta
            else:
                mc = samples or self.monte_carlo(response, tyre)
                result = monte_carlo_bands(mc, lin.values, self.confidence, uncertainty=self.uncertainty,
                                           delta=delta, frequency_hz=frequency_hz)
        except UncertaintyError as exc:
            raise CliError(str(exc)) from None
        warn(result.warnings)
        return result


def warn(lines: Sequence[str]) -> None:
    """Print each warning as one ``warning: ...`` line on stderr."""
    for line in lines:
        print(f'warning: {line}', file=sys.stderr)


def band_config(args: argparse.Namespace) -> str | None:
    """Return the params file of the tyre: ``--config``, or without one the ``--uncertainty`` file (or None)."""
    return args.config if args.config is not None or args.uncertainty is None else str(args.uncertainty)


def band_options(args: argparse.Namespace, tyre: TyreParameters) -> BandOptions | None:
    """Return the checked band options (None without ``--uncertainty``) for ``tyre``, read from :func:`band_config`.

    Raises
    ------
    CliError
        An unreadable or malformed uncertainty file, band options without ``--uncertainty``, or a
        ``--config`` whose values of the fitted parameters are not the file's.
    """
    workers = getattr(args, 'workers', None) is not None or getattr(args, 'scheduler', None) is not None
    if args.uncertainty is None:
        given = [o for o, v in (('--uncertainty-method', args.uncertainty_method != 'delta'),
                                ('--workers', getattr(args, 'workers', None) is not None),
                                ('--scheduler', getattr(args, 'scheduler', None) is not None)) if v]
        if given:
            raise CliError(f'{given[0]} needs --uncertainty FITTED.yaml (the file "tyre-wave fit --out" wrote)')
        return None
    from ..model.uncertainty import UncertaintyError, read_uncertainty

    if args.uncertainty_method == 'delta' and workers:
        raise CliError('--workers and --scheduler are for --uncertainty-method montecarlo')
    try:
        unc = read_uncertainty(args.uncertainty)
    except UncertaintyError as exc:
        raise CliError(str(exc)) from None
    wrong = unc.mismatches(tyre)
    if wrong:
        raise CliError(f'--config {args.config}: {wrong[0]} (--uncertainty {args.uncertainty}); the bands are about '
                       f'the fitted values: give --config {args.uncertainty} or leave --config out')
    return BandOptions(args, unc)
