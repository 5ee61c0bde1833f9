"""Model subcommands of ``tyre-wave``: ``stiffness``, ``figures`` and ``params`` (no ROS needed)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TextIO

import numpy as np

from ..core.errors import short_reason
from ..model import quantities, surrogate
from ..model.parameters import PARAMETER_SPECS, ParameterError, TyreParameters, dump_tyre_yaml, load_tyre_yaml
from .arguments import CliError, positive_int

__all__ = ['format_values', 'frequencies_from_args', 'load_config', 'register']

DEFAULT_CONFIG = 'config/default_tyre.yaml'


def load_config(path: str | None) -> TyreParameters:
    """Load ``--config``; without one, the embedded default tyre (the schema defaults)."""
    if path is None:
        return TyreParameters.from_flat({})
    try:
        return load_tyre_yaml(path)
    except ParameterError as exc:
        raise CliError(str(exc)) from None


def frequencies_from_args(args: argparse.Namespace) -> np.ndarray:
    """Return the frequencies of ``--frequencies-hz`` or ``--log-range``, validated.

    Both follow :func:`~tyre_wave_ros.model.quantities.validate_frequencies`: 0 Hz or
    a frequency in the model's range; ``--log-range`` is checked before the grid is made.
    """
    if args.log_range is not None:
        start, stop, count = args.log_range
        lo, hi = quantities.MIN_FREQUENCY_HZ, quantities.MAX_FREQUENCY_HZ
        if not (lo <= start < stop <= hi):
            raise CliError(f'--log-range START STOP COUNT needs {lo:g} <= START < STOP <= {hi:g} Hz '
                           f'(0 < START < STOP within the model range), got {start:g} {stop:g}')
        if not float(count).is_integer() or not 1 <= count <= 1_000_000:
            raise CliError(f'--log-range COUNT must be a whole number from 1 to 1000000, got {count:g}')
        f = np.geomspace(start, stop, int(count))
        field = '--log-range'
    else:
        f = np.asarray(args.frequencies_hz, dtype=float)
        field = '--frequencies-hz'
    try:
        return quantities.validate_frequencies(f, field=field)
    except quantities.QuantityError as exc:
        raise CliError(str(exc)) from None


def format_values(frequency_hz: np.ndarray, values: np.ndarray, unit: str, fmt: str, out: TextIO,
                  extra: dict | None = None) -> None:
    """Write ``values(frequency_hz)`` as a table, CSV or JSON to ``out`` (``extra`` keys are added to JSON)."""
    if fmt == 'json':
        json.dump({'frequencies_hz': frequency_hz.tolist(), 'real': values.real.tolist(),
                   'imag': values.imag.tolist(), 'unit': unit} | (extra or {}), out)
        out.write('\n')
        return
    if fmt == 'csv':
        out.write('frequency_hz,real,imag,modulus,phase_rad,unit\n')
        for f, v in zip(frequency_hz, values, strict=True):
            out.write(f'{f:.10g},{v.real:.10g},{v.imag:.10g},{abs(v):.10g},{np.angle(v):.10g},{unit}\n')
        return
    out.write(f'{"frequency_hz":>14} {"real":>14} {"imag":>14} {"modulus":>14} {"phase_deg":>10}   [{unit}]\n')
    for f, v in zip(frequency_hz, values, strict=True):
        out.write(f'{f:14.6g} {v.real:14.6g} {v.imag:14.6g} {abs(v):14.6g} {np.degrees(np.angle(v)):10.2f}\n')


def _quantity_help() -> str:
    rows = []
    for name in quantities.names():
        q = quantities.get(name)
        rows.append(f'  {name} [{q.unit}]: {q.description}')
    return 'quantities:\n' + '\n'.join(rows)


#: Help of ``--frequencies-hz`` and ``--log-range`` (also used by ``call-stiffness``).
FREQUENCIES_HELP = f'frequencies in Hz: {quantities.FREQUENCY_RANGE_TEXT}'
LOG_RANGE_HELP = (f'COUNT log-spaced frequencies from START to STOP Hz, {quantities.MIN_FREQUENCY_HZ:g} <= START '
                  f'< STOP <= {quantities.MAX_FREQUENCY_HZ:g}')


def _cmd_stiffness(args: argparse.Namespace) -> int:
    tyre = load_config(args.config)
    f = frequencies_from_args(args)
    try:
        quantities.get(args.quantity)
        if args.method == 'auto':
            try:
                with np.errstate(all='ignore'):
                    surrogate.auto_build(tyre, args.quantity, f)
            except (ValueError, ArithmeticError):
                pass            # the surrogate cannot be built for this tyre: auto answers exactly (or says why)
        result = quantities.evaluate_detailed(args.quantity, tyre, f, method=args.method)
    except (quantities.QuantityError, surrogate.SurrogateError) as exc:
        raise CliError(str(exc)) from None
    extra = {'method': result.method}
    if result.error_bound is not None:
        extra['error_bound'] = result.error_bound
    format_values(f, result.values, result.unit, args.format, sys.stdout, extra)
    return 0


def _cmd_figures(args: argparse.Namespace) -> int:
    tyre = load_config(args.config)
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f'cannot create output folder {out}: {exc.strerror}') from None
    from ..plotting import figure_makers

    makers = figure_makers(args.only)
    if not makers:
        raise CliError('no figure makers are installed')

    def progress(message: str) -> None:
        if not args.quiet:
            print(message, file=sys.stderr, flush=True)

    written: list[Path] = []
    for maker in makers:
        try:
            written.extend(maker(tyre, out, progress=progress))
        except (ValueError, ArithmeticError) as exc:   # the model has no answer for this tyre (LinAlgError too)
            raise CliError(f'the model cannot draw the figures for this tyre: {short_reason(exc, 200)}') from None
    for path in written:
        print(path)
    return 0


def _cmd_params(args: argparse.Namespace) -> int:
    tyre = load_config(args.config)
    values = tyre.to_flat()
    for spec in PARAMETER_SPECS:
        value = values[spec.name]
        print(f'{spec.name} = {value!r}  [{spec.unit}]  ({spec.range_text()})')
        if args.verbose:
            print(f'    {spec.description}')
    return 0


def read_spectrum_csv(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Read a measured transfer function from CSV columns ``frequency_hz,real,imag`` (header line required).

    Extra columns (such as ``modulus`` or ``unit``, as ``tyre-wave stiffness --format csv`` writes) are ignored.
    """
    import csv
    import io

    from ..core.safe_files import InputFileError, read_text_file

    try:
        text = read_text_file(path, 'measurement CSV')
    except InputFileError as exc:
        raise CliError(str(exc)) from None
    try:
        reader = csv.DictReader(io.StringIO(text, newline=''))
        missing = {'frequency_hz', 'real', 'imag'} - set(reader.fieldnames or ())
        if missing:
            raise CliError(f'{path}: missing column(s) {", ".join(sorted(missing))}; '
                           'expected a header line with frequency_hz,real,imag')
        rows = [(float(r['frequency_hz']), complex(float(r['real']), float(r['imag']))) for r in reader]
    except (TypeError, ValueError, csv.Error) as exc:
        raise CliError(f'{path}: not a number in the CSV ({short_reason(exc, 200)})') from None
    if not rows:
        raise CliError(f'{path}: no data rows')
    f, v = zip(*rows, strict=True)
    try:
        f = quantities.validate_frequencies(f, field=f'{path}: frequency_hz')
    except quantities.QuantityError as exc:
        raise CliError(str(exc)) from None
    return f, np.array(v)


def check_output_file(path: str, option: str = '--out') -> Path:
    """Return ``path`` if a file can be written there: its folder exists, it is not a folder; else :class:`CliError`.

    Called before long computations, so a typo in the output path costs nothing.
    """
    import os

    out = Path(path)
    parent = out.parent if str(out.parent) else Path('.')
    if out.is_dir():
        raise CliError(f'{option} {path} is a folder; give a file name')
    if not parent.is_dir():
        raise CliError(f'{option} {path}: the folder {parent} does not exist; create it first')
    if not os.access(parent, os.W_OK):
        raise CliError(f'{option} {path}: the folder {parent} is not writable')
    return out


def _cmd_fit(args: argparse.Namespace) -> int:
    from ..model.fitting import FitError, Measurement, fit_tyre

    tyre = load_config(args.config)
    if len(args.measured) % 2:
        raise CliError('--measured takes pairs QUANTITY CSV')
    if args.out:
        check_output_file(args.out)
    measurements = []
    try:
        for quantity, path in zip(args.measured[::2], args.measured[1::2], strict=True):
            f, v = read_spectrum_csv(path)
            measurements.append(Measurement(quantity, f, v, label=f'{quantity} ({path})'))
    except (FitError, quantities.QuantityError) as exc:
        raise CliError(str(exc)) from None

    def progress(evaluations: int, rms_db: float) -> None:
        if not args.quiet:
            print(f'\rfit: {evaluations:4d} model evaluations, rms level error {rms_db:8.3f} dB',
                  end='', file=sys.stderr, flush=True)

    if not np.isfinite(args.phase_weight) or args.phase_weight < 0:
        raise CliError(f'--phase-weight must be a finite number >= 0 dB per radian, got {args.phase_weight:g}')
    from .fit import bounds_from_args, run_multistart_cli, wants_multistart

    if wants_multistart(args):
        return run_multistart_cli(args, tyre, measurements, args.measured[1::2])
    try:
        result = fit_tyre(tyre, measurements, args.parameter, max_evaluations=args.max_evaluations,
                          phase_weight=args.phase_weight, progress=progress, bounds=bounds_from_args(args))
    except (FitError, ParameterError, quantities.QuantityError) as exc:
        raise CliError(str(exc)) from None
    if not args.quiet:
        print(file=sys.stderr)
    print(f'rms level error: {result.initial_rms_level_error_db:.3f} dB -> {result.rms_level_error_db:.3f} dB '
          f'after {result.evaluations} evaluations ({result.message})')
    for name in args.parameter:
        print(f'  {name}: {result.initial[name]:.6g} -> {result.fitted[name]:.6g}')
    if len(measurements) > 1:
        for label, rms in result.per_measurement_rms_db.items():
            print(f'  rms level error of {label}: {rms:.3f} dB')
    if args.out:
        header = (f'Fitted by tyre-wave fit from {args.config or "the default tyre"} to '
                  + ', '.join(f'{m.quantity} ({p})' for m, p in zip(measurements, args.measured[1::2], strict=True))
                  + f'\nrms level error {result.rms_level_error_db:.3f} dB; fitted: ' + ', '.join(args.parameter))
        try:
            dump_tyre_yaml(result.tyre, args.out, header=header)
        except OSError as exc:
            raise CliError(f'cannot write {args.out}: {exc.strerror or exc}') from None
        print(f'wrote {args.out}')
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the model subcommands to ``tyre-wave``."""
    config_help = ('tyre parameter file (ROS 2 parameter YAML, "tyre_wave_node: ros__parameters:"); '
                   f'default: the embedded default tyre, as in {DEFAULT_CONFIG}')

    p = sub.add_parser(
        'stiffness', help='evaluate a model quantity (dynamic stiffness, hub force, mobility) over frequency',
        description='Evaluate one named model quantity at the given frequencies and print it. The names are '
                    'shared with the ROS service get_dynamic_stiffness.',
        epilog=_quantity_help(), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--config', metavar='FILE', help=config_help)
    p.add_argument('--quantity', required=True, metavar='NAME', help='quantity name (listed below)')
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument('--frequencies-hz', nargs='+', type=float, metavar='F', help=FREQUENCIES_HELP)
    g.add_argument('--log-range', nargs=3, type=float, metavar=('START', 'STOP', 'COUNT'),
                   help=LOG_RANGE_HELP)
    p.add_argument('--format', choices=('table', 'csv', 'json'), default='table',
                   help='output format (default: table); json has keys frequencies_hz, real, imag, unit, '
                        'method and, for the surrogate, error_bound (certified max relative error)')
    p.add_argument('--method', choices=quantities.METHODS, default='auto',
                   help='exact: the model itself; surrogate: the certified Chebyshev surrogate (built first, '
                        '~1 s; an error above surrogate.max_frequency_hz); auto (default, as the node): the '
                        f'surrogate for requests of at least {surrogate.AUTO_BUILD_MIN_FREQUENCIES} '
                        'frequencies inside its band, else exact')
    p.set_defaults(handler=_cmd_stiffness)

    p = sub.add_parser(
        'figures', help="reproduce the paper's figures from the model (PNG + CSV)",
        description="Write PNG plots reproducing the paper's figures from this model, with a CSV of every curve.")
    p.add_argument('--config', metavar='FILE', help=config_help)
    p.add_argument('--out', required=True, metavar='DIR', help='output folder (created if needed)')
    p.add_argument('--only', nargs='+', metavar='GROUP', choices=('sidewall', 'tyre'),
                   help='only these figure groups: sidewall (Figs. 2-12), tyre (Figs. 15-21)')
    p.add_argument('--quiet', action='store_true', help='no progress messages')
    p.set_defaults(handler=_cmd_figures)

    p = sub.add_parser(
        'fit', help='fit tyre parameters to measured transfer functions (Section 5)',
        description='Least-squares fit of float tyre parameters to one or more measured transfer functions, on '
                    'the level difference in dB (optionally also phase). Each measurement is a CSV with columns '
                    'frequency_hz,real,imag in the unit of its quantity.')
    p.add_argument('--config', metavar='FILE', help=config_help + ' (the start point)')
    p.add_argument('--measured', nargs='+', action='extend', required=True, metavar='QUANTITY CSV',
                   help='pairs of quantity name and CSV file, e.g. belt_radial_line_input_mobility fig15.csv; '
                        'repeatable: measurements of several runs are fitted together, one tyre to all')
    p.add_argument('--parameter', nargs='+', required=True, metavar='NAME',
                   help='float parameters to fit, e.g. sidewall.shear_modulus_pa belt.loss_factor_bending_shear')
    p.add_argument('--phase-weight', type=float, default=0.0, metavar='DB_PER_RAD',
                   help='weight of phase errors, dB per radian (default 0: levels only)')
    p.add_argument('--max-evaluations', type=positive_int, default=200, metavar='N',
                   help='model evaluation budget, a whole number >= 1 (default: 200)')
    p.add_argument('--out', metavar='FILE', help='write the fitted tyre as a params YAML file')
    p.add_argument('--quiet', action='store_true', help='no progress line')
    from .fit import add_arguments as add_multistart_arguments

    add_multistart_arguments(p)
    p.set_defaults(handler=_cmd_fit)

    p = sub.add_parser('params', help='list the tyre parameters with values, units and allowed ranges',
                       description='Print every tyre parameter of the schema with its value in --config.')
    p.add_argument('--config', metavar='FILE', help=config_help)
    p.add_argument('-v', '--verbose', action='store_true', help='also print each description')
    p.set_defaults(handler=_cmd_params)
