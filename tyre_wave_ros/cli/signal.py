"""Signal subcommands of ``tyre-wave``: ``road-psd``, ``force-psd`` (no ROS) and ``estimate`` (bags, no ROS graph).

The physics and signal processing are :mod:`tyre_wave_ros.signal` and
:mod:`tyre_wave_ros.model`; this module parses, checks and prints.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from ..core.outputs import check_outputs, write_staged
from ..signal.errors import SignalError
from .arguments import CliError, check_out_folder

__all__ = ['register']

KMH = 3.6
#: What ``force-psd --out DIR`` writes into DIR.
FORCE_PSD_FILES = ('force_psd.csv', 'bands.csv', 'force_psd.json', 'force_psd.png')
#: Default grid of ``force-psd --road-class``: 1 Hz steps covering the third-octave bands 20 Hz .. 3.15 kHz.
DEFAULT_ROAD_GRID_HZ = (1.0, 3550.0, 1.0)


def _frequencies(args: argparse.Namespace, default: np.ndarray | None = None) -> np.ndarray:
    """Return ``--frequencies-hz`` or ``--log-range`` (> 0 Hz), or ``default``."""
    if getattr(args, 'log_range', None) is not None:
        start, stop, count = args.log_range
        if not (start > 0 and stop > start):
            raise CliError(f'--log-range START STOP COUNT needs 0 < START < STOP, got {start:g} {stop:g}')
        if not float(count).is_integer() or not 1 <= count <= 1_000_000:
            raise CliError(f'--log-range COUNT must be a whole number from 1 to 1000000, got {count:g}')
        return np.geomspace(start, stop, int(count))
    if getattr(args, 'frequencies_hz', None) is not None:
        f = np.asarray(args.frequencies_hz, dtype=float)
        bad = ~np.isfinite(f) | (f <= 0)
        if bad.any():
            i = int(np.argmax(bad))
            raise CliError(f'--frequencies-hz: value {i + 1} ({f[i]:g}) is not allowed; a road PSD needs finite '
                           'frequencies > 0 Hz')
        return f
    if default is None:
        raise CliError('give --frequencies-hz or --log-range')
    return default


def _speed_m_per_s(value_kmh: float) -> float:
    if not (np.isfinite(value_kmh) and 0 < value_kmh <= 1000):
        raise CliError(f'--speed-kmh {value_kmh:g} is not allowed; it must be > 0 and <= 1000 km/h')
    return value_kmh / KMH


def _road_psd(road_class: str, speed_kmh: float, waviness: float, f: np.ndarray) -> np.ndarray:
    from ..signal.iso8608 import road_psd_temporal

    try:
        return road_psd_temporal(f, _speed_m_per_s(speed_kmh), road_class, waviness=waviness)
    except SignalError as exc:
        raise CliError(str(exc)) from None


def _write_psd(f: np.ndarray, psd: np.ndarray, unit: str, name: str, fmt: str, out: TextIO) -> None:
    if fmt == 'json':
        json.dump({'frequencies_hz': f.tolist(), name: psd.tolist(), 'unit': unit}, out)
        out.write('\n')
    elif fmt == 'csv':
        out.write(f'frequency_hz,{name}\n')
        for a, b in zip(f, psd, strict=True):
            out.write(f'{a:.17g},{b:.17g}\n')          # round-trips exactly (force-psd --psd-csv)
    else:
        out.write(f'{"frequency_hz":>14} {name:>15}   [{unit}]\n')
        for a, b in zip(f, psd, strict=True):
            out.write(f'{a:14.6g} {b:15.6g}\n')


def _cmd_road_psd(args: argparse.Namespace) -> int:
    f = _frequencies(args)
    psd = _road_psd(args.road_class, args.speed_kmh, args.waviness, f)
    _write_psd(f, psd, 'm^2/Hz', 'psd_m2_per_hz', args.format, sys.stdout)
    return 0


def read_psd_csv(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Read a displacement PSD from CSV columns ``frequency_hz,psd_m2_per_hz`` (header line; extra columns ignored).

    Raises
    ------
    CliError
        Unreadable, missing columns, not a number, no rows, negative or
        non-finite values, or repeated frequencies; the message names the row.
    """
    import io

    from ..core.safe_files import InputFileError, read_text_file

    try:
        text = read_text_file(path, 'PSD CSV')
    except InputFileError as exc:
        raise CliError(str(exc)) from None
    try:
        reader = csv.DictReader(io.StringIO(text, newline=''))
        missing = {'frequency_hz', 'psd_m2_per_hz'} - set(reader.fieldnames or ())
        if missing:
            raise CliError(f'{path}: missing column(s) {", ".join(sorted(missing))}; expected a header line with '
                           'frequency_hz,psd_m2_per_hz (as "tyre-wave road-psd --format csv" writes)')
        rows = [(float(r['frequency_hz']), float(r['psd_m2_per_hz'])) for r in reader]
    except (TypeError, ValueError, csv.Error) as exc:
        raise CliError(f'{path}: not a number in the CSV ({" ".join(str(exc).split())[:200]})') from None
    if not rows:
        raise CliError(f'{path}: no data rows')
    f, s = (np.array(c) for c in zip(*rows, strict=True))
    bad = ~(np.isfinite(f) & (f >= 0) & np.isfinite(s) & (s >= 0))
    if bad.any():
        i = int(np.argmax(bad))
        raise CliError(f'{path}: row {i + 2} ({f[i]!r} Hz, {s[i]!r} m^2/Hz): frequencies and PSD values must be '
                       'finite and >= 0')
    order = np.argsort(f, kind='stable')
    f, s = f[order], s[order]
    if np.any(np.diff(f) == 0):
        raise CliError(f'{path}: frequency {f[np.argmax(np.diff(f) == 0)]:g} Hz appears twice')
    return f, s


def _cmd_force_psd(args: argparse.Namespace) -> int:
    from ..model.hubforce import hub_force_transfer
    from ..signal.bands import band_mean_square, bin_widths_hz, third_octave_bands
    from ..signal.force_psd import HUB_FORCE_PSD_COMPONENTS, hub_force_psd, level_db_re_1
    from .fit import band_config, band_options
    from .model import load_config

    if args.out:     # before any work: never into or over an input
        check_out_folder(args.out)
        check_outputs(args.out, [('--config', args.config), ('--psd-csv', args.psd_csv),
                                 ('--uncertainty', args.uncertainty)], names=FORCE_PSD_FILES)
    tyre = load_config(band_config(args))
    options = band_options(args, tyre)
    if args.psd_csv:
        if args.frequencies_hz is not None or args.log_range is not None:
            raise CliError('--frequencies-hz and --log-range are for --road-class; with --psd-csv the CSV gives them')
        if args.road_class or args.speed_kmh is not None:
            raise CliError('give either --psd-csv or --road-class with --speed-kmh, not both')
        f, s = read_psd_csv(args.psd_csv)
        source = f'displacement PSD {args.psd_csv}'
    else:
        if not args.road_class or args.speed_kmh is None:
            raise CliError('give --psd-csv FILE, or --road-class CLASS and --speed-kmh V')
        f = np.sort(_frequencies(args, np.arange(*DEFAULT_ROAD_GRID_HZ[:2], DEFAULT_ROAD_GRID_HZ[2])
                                 if args.log_range is None and args.frequencies_hz is None else None))
        s = _road_psd(args.road_class, args.speed_kmh, args.waviness, f)
        source = (f'ISO 8608 class {args.road_class.upper()} road at {args.speed_kmh:g} km/h '
                  f'(waviness {args.waviness:g})')
    from ..model.quantities import QuantityError, validate_frequencies

    try:
        validate_frequencies(f, 1_000_000, f'{args.psd_csv}: frequency_hz' if args.psd_csv else 'frequencies')
        forces = hub_force_psd(hub_force_transfer(tyre, f), s)
    except (SignalError, QuantityError) as exc:
        raise CliError(str(exc)) from None
    except (ValueError, ArithmeticError) as exc:   # the model has no answer for this tyre
        raise CliError(f'the model cannot compute the hub force for this tyre: {exc}') from None
    bands = third_octave_bands()
    band_ms = band_mean_square(f, forces['total'], bands)
    total_ms = float(np.sum(forces['total'] * bin_widths_hz(f)))
    rows = [(bands.nominal[i], bands.lower_hz[i], bands.upper_hz[i], band_ms[i]) for i in range(band_ms.size)]
    summary = {'source': source, 'tyre': tyre.name, 'unit': 'N^2/Hz', 'frequencies_hz': f.tolist(),
               'psd_m2_per_hz': s.tolist(), 'total_n2_per_hz': forces['total'].tolist(),
               'rms_n': total_ms ** 0.5, 'rms_range_hz': [float(f[0]), float(f[-1])],
               'bands': [{'nominal_hz': n, 'lower_hz': lo, 'upper_hz': hi,
                          'rms_n': None if not np.isfinite(ms) else ms ** 0.5,
                          'level_db': None if not np.isfinite(ms) or ms <= 0 else 10 * np.log10(ms)}
                         for n, lo, hi, ms in rows]}
    limits = None
    if options is not None:
        limits = _force_psd_limits(options, tyre, f, forces['total'], forces['total'] * bin_widths_hz(f), bands,
                                   band_ms)
        summary['uncertainty'] = options.summary() | {
            'warnings': limits['warnings'], 'total_level_lower_db': limits['total_level_lower_db'].tolist(),
            'total_level_upper_db': limits['total_level_upper_db'].tolist()}
        for band, lo, hi in zip(summary['bands'], limits['level_lower_db'], limits['level_upper_db'], strict=True):
            band['level_lower_db'] = float(lo) if np.isfinite(lo) else None
            band['level_upper_db'] = float(hi) if np.isfinite(hi) else None
    out = sys.stdout
    if args.format == 'json':
        json.dump(summary, out)
        out.write('\n')
    elif args.format == 'csv':
        _band_csv(rows, out, limits)
    else:
        out.write(f'# hub force of {tyre.name}, {source}\n')
        out.write(f'# rms over {f[0]:g} .. {f[-1]:g} Hz: {total_ms ** 0.5:.6g} N\n')
        if limits is not None:
            out.write(f'# {100 * options.confidence:g} % bands ({options.method}) of the band levels, from the fit '
                      f'in {options.path}\n')
        out.write(f'{"band_hz":>8} {"lower_hz":>9} {"upper_hz":>9} {"rms_n":>12} {"level_db":>9}'
                  + (f' {"lower_db":>9} {"upper_db":>9}' if limits is not None else '') + '   [N, dB re 1 N^2]\n')
        for i, (n, lo, hi, ms) in enumerate(rows):
            rms = f'{ms ** 0.5:12.6g}' if np.isfinite(ms) else f'{"":>12}'
            level = f'{10 * np.log10(ms):9.2f}' if np.isfinite(ms) and ms > 0 else f'{"":>9}'
            if limits is not None:
                level += ''.join(f' {v:9.2f}' if np.isfinite(v) else f' {"":>9}'
                                 for v in (limits['level_lower_db'][i], limits['level_upper_db'][i]))
            out.write(f'{n:>8} {lo:9.1f} {hi:9.1f} {rms} {level}\n')
    if args.out:
        written = _write_force_outputs(Path(args.out), f, s, forces, rows, summary, HUB_FORCE_PSD_COMPONENTS,
                                       level_db_re_1, limits)
        for path in written:
            print(path, file=sys.stderr)
    return 0


def _force_psd_limits(options: Any, tyre: Any, f: np.ndarray, psd_n2_per_hz: np.ndarray, energy_n2: np.ndarray,
                      bands: Any, band_ms: np.ndarray) -> dict[str, Any]:
    """Return the bands of ``force-psd --uncertainty``: of the total PSD's level per bin and of each band level.

    The PSD's level moves with ``20 log10 |H|`` of the total transfer (the displacement PSD is given); a band's
    level with the energy-weighted mean of its bins' (``energy_band_limits``).  Bands the grid does not cover
    stay empty (NaN).
    """
    from ..model.prediction_bands import QuantityResponse, energy_band_limits
    from ..model.uncertainty import UncertaintyError
    from ..signal.force_psd import level_db_re_1

    response = QuantityResponse('hub_force_per_displacement', f)
    lin = options.linearise(response, tyre)
    samples = options.monte_carlo(response, tyre) if options.method == 'montecarlo' else None
    per_bin = options.bands(response, tyre, f, linearisation=lin, samples=samples)
    members = [np.nonzero((f >= lo) & (f < hi))[0] if np.isfinite(ms) else np.zeros(0, dtype=np.intp)
               for lo, hi, ms in zip(bands.lower_hz, bands.upper_hz, band_ms, strict=True)]
    try:
        _, lower, upper = energy_band_limits(lin, options.uncertainty, options.confidence, energy_n2, members, samples)
    except UncertaintyError as exc:
        raise CliError(str(exc)) from None
    total = level_db_re_1(psd_n2_per_hz)
    return {'warnings': list(per_bin.warnings),
            'total_level_lower_db': total + (per_bin.level_lower_db - per_bin.level_db),
            'total_level_upper_db': total + (per_bin.level_upper_db - per_bin.level_db),
            'level_lower_db': lower, 'level_upper_db': upper}


def _band_csv(rows: list, out: TextIO, limits: dict | None = None) -> None:
    out.write('nominal_hz,lower_hz,upper_hz,rms_n,level_db' + (',level_lower_db,level_upper_db' if limits else '')
              + '\n')
    for i, (n, lo, hi, ms) in enumerate(rows):
        rms = f'{ms ** 0.5:.10g}' if np.isfinite(ms) else ''
        level = f'{10 * np.log10(ms):.6f}' if np.isfinite(ms) and ms > 0 else ''
        if limits:
            level += ''.join(f',{v:.6f}' if np.isfinite(v) else ','
                             for v in (limits['level_lower_db'][i], limits['level_upper_db'][i]))
        out.write(f'{n},{lo:.4f},{hi:.4f},{rms},{level}\n')


def _write_force_outputs(out: Path, f: np.ndarray, s: np.ndarray, forces: dict, rows: list, summary: dict,
                         components: tuple[str, ...], level_db, limits: dict | None = None) -> list[Path]:
    """Write :data:`FORCE_PSD_FILES` into ``out``: all of them, or (a failed write, SIGTERM) none.

    ``limits`` (``--uncertainty``): the bands, as columns of ``force_psd.csv`` and ``bands.csv`` and shaded
    in the plot.
    """
    def write(folder: Path) -> None:
        paths = [folder / name for name in FORCE_PSD_FILES]
        with paths[0].open('w', encoding='utf-8') as fh:
            fh.write('frequency_hz,psd_m2_per_hz,' + ','.join(f'{c}_n2_per_hz' for c in components)
                     + ',total_level_db' + (',total_level_lower_db,total_level_upper_db' if limits else '') + '\n')
            levels = level_db(forces['total'])
            for i in range(f.size):
                more = (f',{limits["total_level_lower_db"][i]:.6f},{limits["total_level_upper_db"][i]:.6f}'
                        if limits else '')
                fh.write(f'{f[i]:.10g},{s[i]:.10g},' + ','.join(f'{forces[c][i]:.10g}' for c in components)
                         + f',{levels[i]:.6f}{more}\n')
        with paths[1].open('w', encoding='utf-8') as fh:
            _band_csv(rows, fh, limits)
        paths[2].write_text(json.dumps(summary) + '\n', encoding='utf-8')
        _plot_force_psd(paths[3], f, forces, rows, summary, limits)

    return write_staged(out, 'force-psd', FORCE_PSD_FILES, write)


def _plot_force_psd(path: Path, f: np.ndarray, forces: dict, rows: list, summary: dict,
                    limits: dict | None = None) -> None:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 7), constrained_layout=True)
    with np.errstate(divide='ignore'):
        ax1.semilogx(f[f > 0], 10 * np.log10(forces['total'][f > 0]), label='total')
        if limits:
            u = summary['uncertainty']
            ax1.fill_between(f[f > 0], limits['total_level_lower_db'][f > 0], limits['total_level_upper_db'][f > 0],
                             alpha=0.3, lw=0, label=f'total, {100 * u["confidence"]:g} % band ({u["method"]})')
        for name in ('contact_patch', 'free_belt', 'free_acoustic', 'forced_acoustic'):
            ax1.semilogx(f[f > 0], 10 * np.log10(forces[name][f > 0]), lw=0.8, label=name)
    ax1.set_xlabel('frequency (Hz)')
    ax1.set_ylabel('hub-force PSD (dB re 1 N²/Hz)')
    ax1.set_title(summary['source'], fontsize=9)
    ax1.legend(fontsize=8, loc='best')
    ax1.grid(True, which='both', alpha=0.3)
    names = [r[0] for r in rows]
    levels = [10 * np.log10(r[3]) if np.isfinite(r[3]) and r[3] > 0 else np.nan for r in rows]
    ax2.bar(range(len(names)), levels)
    if limits:
        lo, hi = np.asarray(limits['level_lower_db']), np.asarray(limits['level_upper_db'])
        mid = np.asarray(levels, dtype=float)
        ax2.errorbar(range(len(names)), mid, yerr=[mid - lo, hi - mid], fmt='none', ecolor='k', capsize=3,
                     label=f'{100 * summary["uncertainty"]["confidence"]:g} % band')
        ax2.legend(fontsize=8, loc='best')
    ax2.set_xticks(range(len(names)), names, rotation=60, fontsize=8)
    ax2.set_xlabel('third-octave band, nominal centre (Hz)')
    ax2.set_ylabel('band level (dB re 1 N²)')
    ax2.grid(True, axis='y', alpha=0.3)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _cmd_estimate(args: argparse.Namespace) -> int:
    from ..bag.errors import BagError
    from ..bag.estimate import estimate_file
    from ..signal.spectral import WelchSettings

    check_out_folder(args.out)
    try:
        settings = WelchSettings(segment_length=args.segment_length, overlap=args.overlap, averages=args.averages,
                                 window=args.window, detrend=args.detrend)
        result = estimate_file(args.input, args.out, settings, args.hop, topic=args.topic, frame_id=args.frame_id,
                               storage=args.storage, overwrite=args.overwrite, strict=args.strict)
    except (BagError, SignalError) as exc:
        raise CliError(str(exc)) from None
    except OSError as exc:
        raise CliError(f'cannot write into {args.out}: {exc.strerror or exc}') from None
    print(result.summary())
    for path in result.files:
        print(path)
    return 0


def _add_frequencies(p: argparse.ArgumentParser, required: bool) -> None:
    g = p.add_mutually_exclusive_group(required=required)
    g.add_argument('--frequencies-hz', nargs='+', type=float, metavar='F', help='frequencies in Hz (> 0)')
    g.add_argument('--log-range', nargs=3, type=float, metavar=('START', 'STOP', 'COUNT'),
                   help='COUNT log-spaced frequencies from START to STOP Hz')


def register(sub: argparse._SubParsersAction) -> None:
    """Add the signal subcommands to ``tyre-wave``."""
    from ..signal.spectral import DETRENDS, WINDOWS

    classes = tuple('ABCDEFGH') + tuple('abcdefgh')
    p = sub.add_parser(
        'road-psd', help='ISO 8608 road displacement PSD at a speed (m^2/Hz)',
        description='The ISO 8608 road displacement PSD seen at speed V: G(f) = G_d(f / V) / V with '
                    'G_d(n) = G_d(n0) (n / n0)^-w, n0 = 0.1 cycles/m, G_d(n0) the class geometric mean '
                    '(A 16e-6 ... H 262144e-6 m^3, a factor 4 per class). One-sided, m^2/Hz.')
    p.add_argument('--class', dest='road_class', required=True, choices=classes, metavar='A..H',
                   help='ISO 8608 road class, A (very good) .. H (very poor)')
    p.add_argument('--speed-kmh', type=float, required=True, metavar='V', help='vehicle speed, km/h (> 0)')
    _add_frequencies(p, True)
    p.add_argument('--waviness', type=float, default=2.0, metavar='W', help='exponent w (default 2, ISO 8608)')
    p.add_argument('--format', choices=('table', 'csv', 'json'), default='table',
                   help='output format (default: table); json has keys frequencies_hz, psd_m2_per_hz, unit; '
                        'csv has columns frequency_hz,psd_m2_per_hz (what force-psd --psd-csv reads)')
    p.set_defaults(handler=_cmd_road_psd)

    p = sub.add_parser(
        'force-psd', help='hub-force PSD and third-octave rms for a displacement PSD (a CSV or an ISO 8608 road)',
        description='The hub-force PSD |hub_force_per_displacement|^2 S_xx (N^2/Hz) of the tyre in --config for a '
                    'displacement PSD S_xx (m^2/Hz) from --psd-csv, or from an ISO 8608 road at a speed, and its '
                    'rms per third-octave band (IEC 61260-1, nominal 20 Hz .. 3.15 kHz): sqrt(sum S_FF df) over '
                    'the frequencies in the band. Prints the bands; --out DIR also writes force_psd.csv (every '
                    'component), bands.csv, force_psd.json and force_psd.png.')
    p.add_argument('--config', metavar='FILE', help='tyre parameter file; default: the embedded default tyre')
    p.add_argument('--psd-csv', metavar='FILE', help='displacement PSD, CSV columns frequency_hz,psd_m2_per_hz')
    p.add_argument('--road-class', choices=classes, metavar='A..H', help='ISO 8608 road class instead of --psd-csv')
    p.add_argument('--speed-kmh', type=float, metavar='V', help='speed for --road-class, km/h')
    p.add_argument('--waviness', type=float, default=2.0, metavar='W', help='ISO 8608 exponent w (default 2)')
    _add_frequencies(p, False)
    p.add_argument('--format', choices=('table', 'csv', 'json'), default='table',
                   help='output format of the band table (default: table); json adds the PSDs')
    p.add_argument('--out', metavar='DIR', help='also write CSV, JSON and a PNG plot into DIR')
    from .fit import add_band_arguments

    add_band_arguments(p)
    p.set_defaults(handler=_cmd_force_psd)

    p = sub.add_parser(
        'estimate', help='offline Welch PSD of recorded DisplacementSamples (bag) or a CSV time_s,displacement_m',
        description='Run the spectrum_estimator_node estimator offline over the DisplacementSamples of a bag (or a '
                    'CSV time_s,displacement_m): DIR/estimates is a bag with /contact_patch/displacement_psd and '
                    '/contact_patch/displacement_spectrum as the node would publish them; DIR/psd.csv and '
                    'DIR/psd.json hold the Welch PSD of the whole record. See docs/signal.md.')
    p.add_argument('input', metavar='BAG|CSV', help='rosbag2 bag (folder, .db3 or .mcap) or a .csv file')
    p.add_argument('--out', required=True, metavar='DIR', help='output folder (created if needed)')
    p.add_argument('--topic', default='/contact_patch/displacement_samples', metavar='T',
                   help='DisplacementSamples topic of the bag (default: /contact_patch/displacement_samples)')
    p.add_argument('--frame-id', default='', metavar='ID', help='frame id of the estimates of a CSV (default: none)')
    p.add_argument('--segment-length', type=int, default=4096, metavar='N', help='samples per segment (4096)')
    p.add_argument('--overlap', type=float, default=0.5, metavar='F', help='overlap fraction, 0 .. 0.95 (0.5)')
    p.add_argument('--averages', type=int, default=8, metavar='N', help='segments per streamed estimate (8)')
    p.add_argument('--hop', type=int, default=2048, metavar='N', help='samples between streamed estimates (2048)')
    p.add_argument('--window', choices=WINDOWS, default='hann', help='window (default: hann)')
    p.add_argument('--detrend', choices=DETRENDS, default='constant', help='detrending of segments (constant)')
    p.add_argument('--storage', choices=('sqlite3', 'mcap'), default='sqlite3', help='storage of DIR/estimates')
    p.add_argument('--overwrite', action='store_true', help='replace an existing DIR/estimates bag')
    p.add_argument('--strict', action='store_true', help='stop at the first malformed message (exit code 2)')
    p.set_defaults(handler=_cmd_estimate)
