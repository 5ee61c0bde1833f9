"""The report of ``tyre-wave validate``: ``messages.csv``, ``bands.csv``, ``report.json``, ``report.md`` and plots.

:func:`write_report` writes the files of a :class:`.results.ValidationResult`
(the figures through :mod:`.plots`); :func:`messages_csv` gives the text of
``messages.csv`` exactly as ``csv.writer`` writes it, faster.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .outputs import PREDICTED_TOPIC
from .results import MessageRow, ValidationResult, level_db, level_diff_db

__all__ = ['MESSAGES_CSV_HEADER', 'format_value', 'level_cells', 'messages_csv', 'write_report']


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


def write_report(result: ValidationResult, out_dir: Path, plots: bool = True) -> list[Path]:
    """Write ``report.md``, ``report.json``, ``messages.csv``, ``bands.csv`` and the PNG plots; return the paths."""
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
                    'level_diff_db'])
        for i, name in enumerate(bands.nominal):
            d = float(level_diff_db(result.band_pred[i], result.band_meas[i])) if result.band_meas is not None \
                else math.nan
            w.writerow([name, f'{bands.centre_hz[i]:.4f}', f'{bands.lower_hz[i]:.4f}', f'{bands.upper_hz[i]:.4f}',
                        format_value(band_pred_db[i]), format_value(band_meas_db[i]), format_value(d)])
    written.append(path)
    overall = result.overall()
    counts = result.counts()
    figures: list[str] = []
    if plots:
        from .plots import plot_validation

        figures = [p.name for p in plot_validation(result, out_dir)]
    summary = {
        'bag': result.bag, 'topic': result.topic, 'measured_topic': result.measured_topic, 'tyre': result.tyre,
        'predictions_bag': result.predictions_bag, 'counts': counts, 'overall': overall,
        'definitions': 'dB, prediction minus measurement, of total_n; levels 10 log10(sum |F|^2 / 1 N^2) over the '
                       'bins inside the third-octave bands 20 Hz .. 3.15 kHz (IEC 61260-1 base 10)',
        'files': ['report.md', 'report.json', 'messages.csv', 'bands.csv'] + figures,
    }
    path = out_dir / 'report.json'
    path.write_text(json.dumps(summary, indent=2) + '\n', encoding='utf-8')
    written.append(path)
    path = out_dir / 'report.md'
    path.write_text(_markdown(result, overall, counts, figures), encoding='utf-8')
    written.append(path)
    return written + [out_dir / f for f in figures]


def _markdown(result: ValidationResult, overall: dict[str, Any], counts: dict[str, int], figures: list[str]) -> str:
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
