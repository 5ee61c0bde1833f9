"""The report of ``tyre-wave validate``: ``messages.csv``, ``bands.csv``, ``report.json``, ``report.md`` and plots.

:func:`write_report` writes the files of a :class:`.results.ValidationResult`
(the figures through :mod:`.plots`); :func:`messages_csv` gives the text of
``messages.csv`` exactly as ``csv.writer`` writes it, faster.

With ``validate --uncertainty FITTED.yaml``, :func:`validation_bands` gives the
bands of the predicted levels from the covariance of a fit
(:class:`ValidationBands`): a bin's predicted energy, summed over the messages,
scales with ``|H|^2`` of the tyre's transfer, so the bands of every band level
and of the overall level follow from the transfer's level on each grid
(:func:`~tyre_wave_ros.model.prediction_bands.energy_band_limits`), without
reading the bag again; they become columns of ``bands.csv``, a section of the
report and shaded bands in the plots.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .outputs import PREDICTED_TOPIC
from .results import MessageRow, ValidationResult, level_db, level_diff_db

__all__ = ['MESSAGES_CSV_HEADER', 'ValidationBands', 'format_value', 'level_cells', 'messages_csv',
           'validation_bands', 'write_report']


def format_value(value: float | None) -> str:
    """Return ``value`` with 4 decimals, as the report's CSV files give a number; '' for None, NaN and infinities."""
    return f'{value:.4f}' if value is not None and -math.inf < value < math.inf else ''


_SIX = ','.join(['%.4f'] * 6)


def level_cells(r: MessageRow) -> list[str]:
    """Return the six level cells of ``r`` in messages.csv, each as :func:`format_value` writes it.

    One format operation for the six when all are finite.
    """
    return _cells_text(r).split(',')


def _cells_text(r: MessageRow) -> str:
    """Return the six level cells of ``r``, comma-separated (:func:`level_cells` joined)."""
    v = (r.level_pred_db, r.level_meas_db, r.level_diff_db, r.band_mean_diff_db, r.band_rms_diff_db,
         r.band_max_abs_diff_db)
    if None not in v and -math.inf < v[0] + v[1] + v[2] + v[3] + v[4] + v[5] < math.inf:  # NaN or inf: not
        return _SIX % v
    return ','.join([format_value(x) for x in v])


MESSAGES_CSV_HEADER = ('index', 'record_time_ns', 'stamp_ns', 'frame_id', 'status', 'level_pred_db', 'level_meas_db',
                       'level_diff_db', 'band_mean_diff_db', 'band_rms_diff_db', 'band_max_abs_diff_db', 'reason')
_LINE = '%s,%s,%s,%s,%s,%s,%s\r\n'


def _plain(text: str) -> bool:
    """Return True if ``csv.writer`` writes ``text`` unquoted (no comma, double quote, CR or LF)."""
    return not (',' in text or '"' in text or '\r' in text or '\n' in text)


def messages_csv(rows: Sequence[MessageRow]) -> str:
    """Return the text of messages.csv, exactly as ``csv.writer`` writes it (header, one line a row, CRLF).

    One format operation a row; a row whose frame id or reason ``csv`` would quote goes through ``csv``.
    """
    out = io.StringIO(newline='')
    writer = csv.writer(out)
    writer.writerow(MESSAGES_CSV_HEADER)
    parts = [out.getvalue()]
    for r in rows:
        if _plain(r.frame_id) and _plain(r.reason):
            parts.append(_LINE % (r.index, r.timestamp_ns, r.stamp_ns, r.frame_id, r.status, _cells_text(r),
                                  r.reason))
        else:
            out.seek(0)
            out.truncate()
            writer.writerow([r.index, r.timestamp_ns, r.stamp_ns, r.frame_id, r.status, *level_cells(r), r.reason])
            parts.append(out.getvalue())
    return ''.join(parts)


@dataclass
class ValidationBands:
    """Bands of a validation's predicted levels (dB re 1 N^2) at a confidence, from a fit's covariance."""

    #: What the bands are (file, method, confidence, parameters ...), for report.json.
    summary: dict[str, Any]
    band_lower_db: np.ndarray
    band_upper_db: np.ndarray
    overall_level_db: float
    overall_lower_db: float
    overall_upper_db: float
    #: Per grid (by the key of ``ValidationResult.grids``): the change (dB) of each bin's level at the lower
    #: and upper band, about the prediction.
    spectrum: dict[bytes, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()


def validation_bands(result: ValidationResult, tyre: Any, uncertainty: Any, confidence: float, *,
                     monte_carlo: Callable[[Any], Any] | None = None,
                     summary: dict[str, Any] | None = None) -> ValidationBands:
    """Return the bands of ``result``'s predicted band and overall levels (see the module docstring).

    ``tyre`` is the validated tyre, ``uncertainty`` the fit's
    :class:`~tyre_wave_ros.model.uncertainty.ParameterUncertainty`; ``monte_carlo(response)`` (Monte Carlo)
    returns the drawn tyres' responses, else the delta method.

    Raises
    ------
    UncertaintyError
        The model has no answer at a perturbed tyre.
    """
    from ..model.prediction_bands import (
        QuantityResponse,
        delta_bands,
        energy_band_limits,
        linearise,
        monte_carlo_bands,
    )

    grids = [(key, g) for key, g in result.grids.items() if g.count]
    bands = result.bands
    if not grids:
        empty = np.full(bands.centre_hz.size, np.nan)
        return ValidationBands(summary or {}, empty, empty.copy(), math.nan, math.nan, math.nan)
    f = np.concatenate([g.frequency_hz for _, g in grids])
    energy = np.concatenate([g.sum_pred for _, g in grids])
    response = QuantityResponse('hub_force_per_displacement', f)
    lin = linearise(response, tyre, uncertainty)
    per_bin = delta_bands(response, tyre, uncertainty, confidence, frequency_hz=f, linearisation=lin)
    samples = monte_carlo(response) if monte_carlo is not None else None
    if samples is not None:
        per_bin = monte_carlo_bands(samples, lin.values, confidence, uncertainty=uncertainty, delta=per_bin,
                                    frequency_hz=f)
    members, start = [[] for _ in range(bands.centre_hz.size)], 0
    for _, g in grids:
        for b, (lo, hi) in enumerate(zip(bands.lower_hz, bands.upper_hz, strict=True)):
            members[b].append(start + np.nonzero((g.frequency_hz >= lo) & (g.frequency_hz < hi))[0])
        start += g.frequency_hz.size
    groups = [np.concatenate(m) for m in members]
    groups.append(np.concatenate(groups))                          # the overall level: every bin of every band
    nominal, lower, upper = energy_band_limits(lin, uncertainty, confidence, energy, groups, samples)
    spectrum, start = {}, 0
    for key, g in grids:
        part = slice(start, start + g.frequency_hz.size)
        spectrum[key] = (per_bin.level_lower_db[part] - per_bin.level_db[part],
                         per_bin.level_upper_db[part] - per_bin.level_db[part])
        start += g.frequency_hz.size
    return ValidationBands(summary or {}, lower[:-1], upper[:-1], float(nominal[-1]), float(lower[-1]),
                           float(upper[-1]), spectrum, per_bin.warnings)


def _bands_json(bands: ValidationBands, result: ValidationResult, overall: dict[str, Any]) -> dict[str, Any]:
    def value(x: float) -> float | None:
        return float(x) if math.isfinite(x) else None

    names = result.bands.nominal
    out = dict(bands.summary)
    out.update({
        'overall_level_pred_db': value(bands.overall_level_db),
        'overall_level_pred_lower_db': value(bands.overall_lower_db),
        'overall_level_pred_upper_db': value(bands.overall_upper_db),
        'band_level_pred_lower_db': {name: value(bands.band_lower_db[i]) for i, name in enumerate(names)},
        'band_level_pred_upper_db': {name: value(bands.band_upper_db[i]) for i, name in enumerate(names)},
        'warnings': list(bands.warnings),
    })
    if overall.get('compared_messages'):
        shift = overall['level_diff_db'] - bands.overall_level_db
        out['level_diff_lower_db'] = value(bands.overall_lower_db + shift)
        out['level_diff_upper_db'] = value(bands.overall_upper_db + shift)
    return out


def write_report(result: ValidationResult, out_dir: Path, plots: bool = True,
                 limits: ValidationBands | None = None) -> list[Path]:
    """Write ``report.md``, ``report.json``, ``messages.csv``, ``bands.csv`` and the PNG plots; return the paths.

    ``limits`` (``validate --uncertainty``): the prediction bands, as columns ``level_pred_lower_db`` and
    ``level_pred_upper_db`` of ``bands.csv``, an ``uncertainty`` entry of ``report.json``, a section of
    ``report.md`` and shaded bands in the plots.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    rows = result.rows
    path = out_dir / 'messages.csv'
    with path.open('w', newline='', encoding='utf-8') as fh:
        fh.write(messages_csv(rows))
    written.append(path)
    bands = result.bands
    band_pred_db = level_db(result.band_pred) if result.band_pred is not None else np.full(bands.centre_hz.size, np.nan)
    band_meas_db = level_db(result.band_meas) if result.band_meas is not None else np.full(bands.centre_hz.size, np.nan)
    path = out_dir / 'bands.csv'
    with path.open('w', newline='', encoding='utf-8') as fh:
        w = csv.writer(fh)
        w.writerow(['nominal_centre_hz', 'centre_hz', 'lower_hz', 'upper_hz', 'level_pred_db', 'level_meas_db',
                    'level_diff_db'] + (['level_pred_lower_db', 'level_pred_upper_db'] if limits else []))
        for i, name in enumerate(bands.nominal):
            d = float(level_diff_db(result.band_pred[i], result.band_meas[i])) if result.band_meas is not None \
                else math.nan
            w.writerow([name, f'{bands.centre_hz[i]:.4f}', f'{bands.lower_hz[i]:.4f}', f'{bands.upper_hz[i]:.4f}',
                        format_value(band_pred_db[i]), format_value(band_meas_db[i]), format_value(d)]
                       + ([format_value(limits.band_lower_db[i]), format_value(limits.band_upper_db[i])]
                          if limits else []))
    written.append(path)
    overall = result.overall()
    counts = result.counts()
    figures: list[str] = []
    if plots:
        from .plots import plot_validation

        figures = [p.name for p in plot_validation(result, out_dir, limits)]
    summary = {
        'bag': result.bag, 'topic': result.topic, 'measured_topic': result.measured_topic, 'tyre': result.tyre,
        'predictions_bag': result.predictions_bag, 'counts': counts, 'overall': overall,
        'definitions': 'dB, prediction minus measurement, of total_n; levels 10 log10(sum |F|^2 / 1 N^2) over the '
                       'bins inside the third-octave bands 20 Hz .. 3.15 kHz (IEC 61260-1 base 10)',
        'files': ['report.md', 'report.json', 'messages.csv', 'bands.csv'] + figures,
    }
    if limits is not None:
        summary['uncertainty'] = _bands_json(limits, result, overall)
    path = out_dir / 'report.json'
    path.write_text(json.dumps(summary, indent=2) + '\n', encoding='utf-8')
    written.append(path)
    path = out_dir / 'report.md'
    path.write_text(_markdown(result, overall, counts, figures, summary.get('uncertainty')), encoding='utf-8')
    written.append(path)
    return written + [out_dir / f for f in figures]


def _markdown(result: ValidationResult, overall: dict[str, Any], counts: dict[str, int], figures: list[str],
              uncertainty: dict[str, Any] | None = None) -> str:
    lines = [
        '# Hub-force validation report', '',
        f'- bag: `{result.bag}`, displacement topic `{result.topic}`',
        f'- measured topic: `{result.measured_topic}`' if result.measured_topic else
        '- measured topic: none (predictions only)',
        f'- tyre: {result.tyre}',
        f'- predictions bag: `{result.predictions_bag}` (topic `{PREDICTED_TOPIC}`, header stamps of the inputs)',
        f'- messages: {counts["inputs"]} read, {counts["compared"]} compared with a measurement, '
        f'{counts["predicted_only"]} predicted without one, {counts["skipped"]} skipped (malformed); '
        f'measured: {counts["skipped_measured"]} skipped, {counts["unpaired_measured"]} without an input', '',
        'Errors in dB, prediction minus measurement, of `total_n`; level = 10 log10(sum |F|^2 / 1 N^2) over the '
        'bins inside the third-octave bands of nominal centre 20 Hz to 3.15 kHz.', '',
    ]
    if overall.get('compared_messages'):
        lines += [
            '## Overall', '',
            f'- level difference (energy average over messages): {overall["level_diff_db"]:+.3f} dB',
            f'- per message: mean {overall["message_level_diff_mean_db"]:+.3f} dB, std '
            f'{overall["message_level_diff_std_db"]:.3f} dB, rms {overall["message_level_diff_rms_db"]:.3f} dB, '
            f'max |.| {overall["message_level_diff_max_abs_db"]:.3f} dB',
        ]
        if overall.get('band_diff_rms_db') is not None:
            lines.append(f'- third-octave bands: mean {overall["band_diff_mean_db"]:+.3f} dB, rms '
                         f'{overall["band_diff_rms_db"]:.3f} dB')
        lines += ['', '| band (Hz) | difference (dB) |', '|---:|---:|']
        for name, value in overall['band_diff_db'].items():
            lines.append(f'| {name} | {"" if value is None else f"{value:+.3f}"} |')
        lines.append('')
    else:
        lines += ['No message could be compared with a measurement.', '']
    if uncertainty is not None:
        lines += _uncertainty_markdown(uncertainty, result)
    skipped = [r for r in result.rows if r.status == 'skipped']
    if skipped:
        lines += ['## Skipped messages', '']
        lines += [f'- message {r.index}: {r.reason}' for r in skipped[:50]]
        if len(skipped) > 50:
            lines.append(f'- ... {len(skipped) - 50} more in messages.csv')
        lines.append('')
    lines += ['## Files', '', '- `messages.csv`: per-message levels and errors',
              '- `bands.csv`: third-octave band levels and differences (energy average)']
    lines += [f'- `{name}`' for name in figures]
    lines.append('')
    return '\n'.join(lines)


def _uncertainty_markdown(u: dict[str, Any], result: ValidationResult) -> list[str]:
    """Return the report's section on the prediction bands (``validate --uncertainty``)."""
    def db(x: float | None, sign: str = '') -> str:
        return '' if x is None else f'{x:{sign}.3f}'

    method = 'delta method' if u.get('method') == 'delta' else f'Monte Carlo, {u.get("samples")} tyres'
    lines = ['## Prediction uncertainty', '',
             f'- {100 * u["confidence"]:g} % bands ({method}) from the covariance of the fit in `{u["file"]}`: '
             f'{", ".join(u["parameters"])}',
             f'- predicted overall level: {db(u["overall_level_pred_db"])} dB re 1 N^2, band '
             f'{db(u["overall_level_pred_lower_db"])} .. {db(u["overall_level_pred_upper_db"])} dB']
    if 'level_diff_lower_db' in u:
        lines.append(f'- overall level difference: band {db(u["level_diff_lower_db"], "+")} .. '
                     f'{db(u["level_diff_upper_db"], "+")} dB (the measurement as it is)')
    if u['not_determined']:
        lines.append(f'- not determined by the fit\'s data: {", ".join(u["not_determined"])}')
    lines += [f'- warning: {w}' for w in u['warnings']]
    lines += ['', '| band (Hz) | predicted (dB) | lower (dB) | upper (dB) |', '|---:|---:|---:|---:|']
    pred = level_db(result.band_pred) if result.band_pred is not None else np.full(len(result.bands.nominal), np.nan)
    for i, name in enumerate(result.bands.nominal):
        lines.append(f'| {name} | {format_value(float(pred[i]))} | {db(u["band_level_pred_lower_db"][name])} | '
                     f'{db(u["band_level_pred_upper_db"][name])} |')
    lines.append('')
    return lines
