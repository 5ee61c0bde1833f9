"""Model subcommands of ``tyre-wave``: ``stiffness``, ``figures`` and ``params`` (no ROS needed)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

import numpy as np

from ..core.errors import short_reason
from ..core.outputs import WRITE_ERRORS, Staging, check_outputs, write_failed
from ..model import quantities, surrogate
from ..model.parameters import PARAMETER_SPECS, ParameterError, TyreParameters, load_tyre_yaml
from .arguments import CliError, check_out_folder, whole_number

if TYPE_CHECKING:
    from ..model.fitting import Measurement

__all__ = ['format_values', 'frequencies_from_args', 'load_config', 'register']

DEFAULT_CONFIG = 'config/default_tyre.yaml'
#: Most ``fit --max-evaluations``: a fit that has not converged after this many is not going to.
MAX_EVALUATIONS = 100_000
#: Largest ``fit --phase-weight``: a radian of phase error then outweighs any level error in dB (far larger
#: weights only overflow the squared residuals).
MAX_PHASE_WEIGHT_DB_PER_RAD = 1000.0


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


#: Rows of a table or CSV formatted by one string operation (bounds the temporary strings).
FORMAT_BLOCK_ROWS = 4096


#: Columns of ``stiffness --uncertainty``, after the others (table: the phases in degrees).
BAND_COLUMNS = ('level_db', 'level_lower_db', 'level_upper_db', 'phase_lower_rad', 'phase_upper_rad')


def format_values(frequency_hz: np.ndarray, values: np.ndarray, unit: str, fmt: str, out: TextIO,
                  extra: dict | None = None, bands: dict[str, np.ndarray] | None = None) -> None:
    """Write ``values(frequency_hz)`` as a table, CSV or JSON to ``out`` (``extra`` keys are added to JSON).

    ``bands`` (``stiffness --uncertainty``): arrays by :data:`BAND_COLUMNS`, added as columns after the
    others (JSON: keys).  Table and CSV rows are formatted a block of rows at a time, byte for byte as one
    ``format`` per value would give them.  Raises ``ValueError`` (before writing anything) unless there is
    one value per frequency.
    """
    if fmt == 'json':
        more = {name: bands[name].tolist() for name in BAND_COLUMNS} if bands else {}
        json.dump({'frequencies_hz': frequency_hz.tolist(), 'real': values.real.tolist(),
                   'imag': values.imag.tolist(), 'unit': unit} | more | (extra or {}), out)
        out.write('\n')
        return
    frequency_hz, values = np.asarray(frequency_hz), np.asarray(values)
    if frequency_hz.shape != values.shape or values.ndim != 1:
        raise ValueError(f'{frequency_hz.shape} frequencies for {values.shape} values; one value per frequency')
    real, imag = np.real(values), np.imag(values)
    # hypot, not np.abs: abs() of one complex128 is libm's hypot, which numpy's vectorised abs differs from in
    # the last bit; arctan2 (np.angle) is the same loop for one value or many.  A modulus beyond 1.8e308 is
    # inf, silently, as abs() of one value gives it.
    with np.errstate(over='ignore'):
        columns = [frequency_hz, real, imag, np.hypot(real, imag), np.angle(values)]
    if fmt == 'csv':
        out.write('frequency_hz,real,imag,modulus,phase_rad,unit' + ''.join(f',{c}' for c in BAND_COLUMNS if bands)
                  + '\n')
        row = '%.10g,%.10g,%.10g,%.10g,%.10g,' + unit.replace('%', '%%') + (',%.10g' * 5 if bands else '') + '\n'
    else:
        band_head = (f' {"level_db":>10} {"lower_db":>10} {"upper_db":>10} {"phase_lo_deg":>12} {"phase_hi_deg":>12}'
                     if bands else '')
        out.write(f'{"frequency_hz":>14} {"real":>14} {"imag":>14} {"modulus":>14} {"phase_deg":>10}{band_head}   '
                  f'[{unit}]\n')
        row = '%14.6g %14.6g %14.6g %14.6g %10.2f' + (' %10.3f %10.3f %10.3f %12.2f %12.2f' if bands else '') + '\n'
        columns[4] = np.degrees(columns[4])
    if bands:
        scale = [1.0, 1.0, 1.0, 1.0 if fmt == 'csv' else 180.0 / np.pi, 1.0 if fmt == 'csv' else 180.0 / np.pi]
        columns += [np.asarray(bands[c], dtype=float) * k for c, k in zip(BAND_COLUMNS, scale, strict=True)]
    # one %-operation per block of rows on the interleaved columns: the formatting loop runs in C
    table = np.column_stack(columns)
    for first in range(0, len(table), FORMAT_BLOCK_ROWS):
        block = table[first:first + FORMAT_BLOCK_ROWS]
        out.write((row * len(block)) % tuple(block.ravel().tolist()))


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
    from .fit import band_config, band_options

    tyre = load_config(band_config(args))
    options = band_options(args, tyre)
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
    extra: dict = {'method': result.method}
    if result.error_bound is not None:
        extra['error_bound'] = result.error_bound
    columns = None
    if options is not None:
        from ..model.prediction_bands import QuantityResponse

        b = options.bands(QuantityResponse(args.quantity, f), tyre, f)
        # centred on the values printed (the surrogate's, with --method auto or surrogate)
        with np.errstate(divide='ignore', invalid='ignore'):
            level = 20.0 * np.log10(np.abs(result.values))
            turn = np.angle(result.values / 10.0 ** (b.level_db / 20.0) / np.exp(1j * b.phase_rad))
        phase = b.phase_rad + turn
        columns = {'level_db': level, 'level_lower_db': b.level_lower_db + (level - b.level_db),
                   'level_upper_db': b.level_upper_db + (level - b.level_db),
                   'phase_lower_rad': b.phase_lower_rad + (phase - b.phase_rad),
                   'phase_upper_rad': b.phase_upper_rad + (phase - b.phase_rad)}
        extra['uncertainty'] = options.summary() | {'warnings': list(b.warnings)}
        if args.format == 'table':
            print(f'# {100 * options.confidence:g} % bands ({options.method}) of the level (dB re 1 {result.unit}) '
                  f'and phase, from the fit in {options.path}')
    format_values(f, result.values, result.unit, args.format, sys.stdout, extra, bands=columns)
    return 0


def _cmd_figures(args: argparse.Namespace) -> int:
    check_out_folder(args.out)
    check_outputs(args.out, [('--config', args.config)], names=())   # the figures' own names: checked below
    tyre = load_config(args.config)
    out = Path(args.out)
    from ..plotting import figure_makers

    makers = figure_makers(args.only)
    if not makers:
        raise CliError('no figure makers are installed')

    def progress(message: str) -> None:
        if not args.quiet:
            print(message, file=sys.stderr, flush=True)

    # Drawn into a hidden folder and renamed into place together: a failed write or SIGTERM leaves none.
    staging = Staging(out, 'figures')
    try:
        try:
            staging.create()
        except OSError as exc:
            raise CliError(f'cannot create output folder {out}: {exc.strerror}') from None
        names: list[str] = []
        for maker in makers:
            try:
                names += [path.name for path in maker(tyre, staging.path, progress=progress)]
            except (ValueError, ArithmeticError) as exc:   # the model has no answer for this tyre (LinAlgError too)
                raise CliError(f'the model cannot draw the figures for this tyre: {short_reason(exc, 200)}') from None
        check_outputs(args.out, [('--config', args.config)], names=names)
        staging.commit(names)
    except WRITE_ERRORS as exc:
        raise write_failed(exc, out, 'the figures') from None
    finally:
        staging.cleanup()
    for name in names:
        print(out / name)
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
    f, v, _ = read_spectrum_columns(path)
    return f, v


def read_spectrum_columns(path: str,
                          optional: tuple[str, ...] = ()) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """Return what :func:`read_spectrum_csv` does and, of the ``optional`` columns the file has, each as floats.

    ``fit`` reads a measurement's ``std_db``, ``coherence`` and ``averages`` columns this way.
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
        present = [c for c in optional if c in (reader.fieldnames or ())]
        rows = []
        for number, r in enumerate(reader, start=2):
            try:
                rows.append((float(r['frequency_hz']), complex(float(r['real']), float(r['imag'])),
                             [float(r[c]) for c in present]))
            except (TypeError, ValueError) as exc:
                raise CliError(f'{path}: row {number}: not a number in the CSV ({short_reason(exc, 200)})') from None
    except csv.Error as exc:
        raise CliError(f'{path}: not a CSV file ({short_reason(exc, 200)})') from None
    if not rows:
        raise CliError(f'{path}: no data rows')
    f, v, more = zip(*rows, strict=True)
    try:
        f = quantities.validate_frequencies(f, field=f'{path}: frequency_hz')
    except quantities.QuantityError as exc:
        raise CliError(str(exc)) from None
    extra = {c: np.array([m[i] for m in more], dtype=float) for i, c in enumerate(present)}
    return f, np.array(v), extra


#: Optional columns of a measurement CSV for ``fit`` (``docs/uncertainty.md``).
STD_COLUMN, COHERENCE_COLUMN, AVERAGES_COLUMN = 'std_db', 'coherence', 'averages'


def read_measurement(quantity: str, path: str, averages: int | None) -> Measurement:
    """Read a measurement CSV (``frequency_hz,real,imag``, optionally ``std_db`` or ``coherence``) for ``fit``.

    ``std_db``: the standard error of the measured level per frequency, dB.  ``coherence``: the ordinary
    coherence gamma^2 per frequency, with the number of averages from an ``averages`` column or ``averages``
    (``--averages``); it gives the standard error by Bendat & Piersol.  Either makes the fit's covariance
    absolute (not scaled by the residual variance).

    Raises
    ------
    CliError
        A bad file (as :func:`read_spectrum_csv`), both error columns, a coherence without a number of
        averages, or a bad value (the file, the column and the row).
    """
    from ..model.fitting import FitError, Measurement
    from ..model.quantities import QuantityError
    from ..model.uncertainty import UncertaintyError, coherence_std_db

    f, v, extra = read_spectrum_columns(path, (STD_COLUMN, COHERENCE_COLUMN, AVERAGES_COLUMN))
    std = extra.get(STD_COLUMN)
    if std is not None and COHERENCE_COLUMN in extra:
        raise CliError(f'{path}: has both a {STD_COLUMN} and a {COHERENCE_COLUMN} column; keep one')
    if AVERAGES_COLUMN in extra and COHERENCE_COLUMN not in extra:
        raise CliError(f'{path}: has an {AVERAGES_COLUMN} column but no {COHERENCE_COLUMN} column to go with it')
    if COHERENCE_COLUMN in extra:
        n_d = extra.get(AVERAGES_COLUMN)
        if n_d is None and averages is None:
            raise CliError(f'{path}: a {COHERENCE_COLUMN} column needs the number of averages: an '
                           f'{AVERAGES_COLUMN} column or --averages N')
        try:
            std = coherence_std_db(extra[COHERENCE_COLUMN], n_d if n_d is not None else averages)
        except UncertaintyError as exc:
            raise CliError(f'{path}: {exc} (row {_row_of(exc)})') from None
    try:
        return Measurement(quantity, f, v, label=f'{quantity} ({path})', std_db=std)
    except (FitError, QuantityError) as exc:
        raise CliError(f'{path}: {exc}' if 'std_db' in str(exc) else str(exc)) from None


def _row_of(exc: Exception) -> str:
    """Return the CSV row (header = 1) of the first index ``[i]`` in an error message, for the user."""
    import re

    match = re.search(r'\[(\d+)\]', str(exc))
    return str(int(match.group(1)) + 2) if match else '?'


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
    from ..model.fitting import FitError, fit_tyre

    if len(args.measured) % 2:
        raise CliError('--measured takes pairs QUANTITY CSV')
    if args.out:       # before any work: a file name in a writable folder, never an input
        check_output_file(args.out)
        check_outputs(args.out, [('--config', args.config)] + [('--measured', p) for p in args.measured[1::2]])
    tyre = load_config(args.config)
    measurements = [read_measurement(quantity, path, args.averages)
                    for quantity, path in zip(args.measured[::2], args.measured[1::2], strict=True)]

    def progress(evaluations: int, rms_db: float) -> None:
        if not args.quiet:
            print(f'\rfit: {evaluations:4d} model evaluations, rms level error {rms_db:8.3f} dB',
                  end='', file=sys.stderr, flush=True)

    if not (np.isfinite(args.phase_weight) and 0 <= args.phase_weight <= MAX_PHASE_WEIGHT_DB_PER_RAD):
        raise CliError(f'--phase-weight must be a number from 0 to {MAX_PHASE_WEIGHT_DB_PER_RAD:g} dB per radian, got '
                       f'{args.phase_weight:g}')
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
    from .fit import print_uncertainty, write_tyre_file

    if result.uncertainty is not None:
        print_uncertainty(result.uncertainty, args.confidence)
    if args.out:
        header = (f'Fitted by tyre-wave fit from {args.config or "the default tyre"} to '
                  + ', '.join(f'{m.quantity} ({p})' for m, p in zip(measurements, args.measured[1::2], strict=True))
                  + f'\nrms level error {result.rms_level_error_db:.3f} dB; fitted: ' + ', '.join(args.parameter))
        write_tyre_file(result.tyre, args.out, header, result.uncertainty)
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
    from .fit import add_band_arguments

    add_band_arguments(p)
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
                   help='weight of phase errors, dB per radian, 0 to 1000 (default 0: levels only)')
    p.add_argument('--max-evaluations', type=whole_number(1, MAX_EVALUATIONS), default=200, metavar='N',
                   help=f'model evaluation budget, a whole number from 1 to {MAX_EVALUATIONS} (default: 200)')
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
