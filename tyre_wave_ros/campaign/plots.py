"""PNG plots of a campaign (matplotlib, Agg canvas): drawing only, the numbers come from :mod:`.campaign`.

Drawn as the validation plots are (:func:`..bag.plots.figure`): figures on an
Agg canvas without :mod:`matplotlib.pyplot`, with fixed margins in inches
instead of ``tight_layout`` or the constrained layout (both draw a figure once
more to measure it); the left margin is sized from the longest bag name.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np

from ..bag.plots import DPI, figure

__all__ = ['PlotCall', 'draw', 'plot_bands', 'plot_calls', 'plot_campaign', 'plot_level_error']

#: Width of one character of the bag names (8 pt tick labels), inches: sizes the left margin.
_NAME_CHAR_IN = 0.075


def _name_margin_in(names: Sequence[str]) -> float:
    """Return the left margin, inches, that holds the longest of ``names`` as 8 pt tick labels."""
    return 0.3 + _NAME_CHAR_IN * max((len(n) for n in names), default=4)


def _save(fig: Any, path: Path) -> Path:
    """Save through a temporary file and a rename, so a PNG is never half-written."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f'.{path.stem}.', suffix='.png')
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=DPI, format='png')
        os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)
    return path


#: One drawing: a function of this module and its arguments; it returns the PNG written, or None.
PlotCall = tuple[Callable[..., Path | None], tuple[Any, ...]]


def plot_calls(rows: Sequence[dict[str, Any]], band_names: Sequence[str], band_db: np.ndarray,
               out_dir: Path) -> list[PlotCall]:
    """Return the drawings of :func:`plot_campaign`, to run here (:func:`draw`) or one by one elsewhere.

    A campaign runs them as tasks on its workers, side by side.
    """
    return [(plot_level_error, (rows, out_dir)), (plot_bands, (rows, band_names, band_db, out_dir))]


def draw(calls: Sequence[PlotCall]) -> list[Path]:
    """Run ``calls`` (:func:`plot_calls`) in this process; return the PNGs written."""
    return [path for fn, args in calls if (path := fn(*args)) is not None]


def plot_campaign(rows: Sequence[dict[str, Any]], band_names: Sequence[str], band_db: np.ndarray,
                  out_dir: Path) -> list[Path]:
    """Write ``campaign_level_error.png`` (per bag) and ``campaign_bands.png`` (heat map and box plot).

    ``band_db`` has shape ``(len(rows), len(band_names))``: the band level
    errors of each bag in dB, NaN where a bag has none (failed, no bins).
    """
    return draw(plot_calls(rows, band_names, band_db, out_dir))


def plot_level_error(rows: Sequence[dict[str, Any]], out_dir: Path) -> Path:
    """Write ``campaign_level_error.png``: the overall level error of each bag, failed bags marked."""
    names = [r['output'] for r in rows]
    level = np.array([np.nan if r.get('overall_level_error_db') is None else r['overall_level_error_db']
                      for r in rows], dtype=float)
    failed = np.array([bool(r['error']) for r in rows])
    y = np.arange(len(rows))
    left_in = _name_margin_in(names)
    fig, ax = figure(left_in + 6.0, max(2.5, 0.28 * len(rows) + 1.2), left_in=left_in, right_in=0.3,
                     bottom_in=0.6, top_in=0.4)
    ax.barh(y[~failed], np.nan_to_num(level[~failed]), color='tab:blue')
    for i in y[failed]:
        ax.text(0.0, i, ' failed (see campaign.md)', va='center', color='tab:red', fontsize=8)
    ax.axvline(0.0, color='k', lw=0.8)
    ax.set_yticks(y)
    ax.set_yticklabels(names, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel('overall level error, predicted - measured (dB)')
    ax.set_title(f'Level error of total_n per bag ({int((~failed).sum())} validated, {int(failed.sum())} failed)')
    ax.grid(True, axis='x', alpha=0.3)
    return _save(fig, out_dir / 'campaign_level_error.png')


def _box_plot(ax: Any, columns: Sequence[np.ndarray], positions: np.ndarray, width: float) -> None:
    """Draw box plots of ``columns`` at ``positions`` as ``Axes.boxplot`` does, as four line collections and a line.

    The statistics are matplotlib's own (:func:`matplotlib.cbook.boxplot_stats`: quartiles, whiskers
    at the last point within 1.5 times the interquartile range, the points beyond as fliers), and so
    are the styles (``boxplot.*`` of ``rcParams``).  ``Axes.boxplot`` makes seven lines per box,
    each with its own transforms and draw call, which cost most of the figure.
    """
    from matplotlib import cbook, rcParams
    from matplotlib.collections import LineCollection

    rc = cast(Mapping[str, Any], rcParams)       # looked up by composed names below
    stats = cbook.boxplot_stats(list(columns), whis=rc['boxplot.whiskers'])
    half, cap = width / 2.0, width / 4.0
    boxes, whiskers, caps, medians, fliers = [], [], [], [], []
    for x, s in zip(positions, stats, strict=True):
        boxes.append([(x - half, s['q1']), (x + half, s['q1']), (x + half, s['q3']), (x - half, s['q3']),
                      (x - half, s['q1'])])
        medians.append([(x - half, s['med']), (x + half, s['med'])])
        whiskers += [[(x, s['q1']), (x, s['whislo'])], [(x, s['q3']), (x, s['whishi'])]]
        caps += [[(x - cap, s['whislo']), (x + cap, s['whislo'])], [(x - cap, s['whishi']), (x + cap, s['whishi'])]]
        fliers += [(x, y) for y in s['fliers']]
    for segments, part in ((whiskers, 'whiskerprops'), (caps, 'capprops'), (boxes, 'boxprops'),
                           (medians, 'medianprops')):
        ax.add_collection(LineCollection(segments, colors=rc[f'boxplot.{part}.color'],
                                         linewidths=rc[f'boxplot.{part}.linewidth'],
                                         linestyles=rc[f'boxplot.{part}.linestyle']), autolim=True)
    if fliers:
        fx, fy = zip(*fliers, strict=True)
        ax.plot(fx, fy, linestyle='none', **{key: rc[f'boxplot.flierprops.{key}'] for key in (
            'marker', 'markersize', 'markerfacecolor', 'markeredgecolor', 'markeredgewidth')})
    ax.autoscale_view()


def plot_bands(rows: Sequence[dict[str, Any]], band_names: Sequence[str], band_db: np.ndarray,
               out_dir: Path) -> Path | None:
    """Write ``campaign_bands.png`` (heat map of the bags' band errors and a box plot across them).

    Returns None, drawing nothing, if no bag has a band error.
    """
    names = [r['output'] for r in rows]
    failed = np.array([bool(r['error']) for r in rows], dtype=bool)
    ok = ~failed & np.isfinite(band_db).any(axis=1)
    if not ok.any():
        return None
    m = band_db[ok]
    x = np.arange(len(band_names))
    kept = [n for n, keep in zip(names, ok, strict=True) if keep]
    left_in = _name_margin_in(kept)
    map_in, box_in = max(0.28 * len(m), 1.2), 2.4
    width_in, height_in = left_in + 8.6, 0.5 + map_in + 0.5 + box_in + 1.1
    fig, (ax1, ax2) = figure(width_in, height_in, left_in=left_in, right_in=1.6, bottom_in=1.1, top_in=0.5,
                             hspace=0.5 / ((map_in + box_in) / 2), nrows=2, ncols=1, sharex=True,
                             gridspec_kw={'height_ratios': [map_in, box_in]})
    limit = float(np.nanmax(np.abs(m))) or 1.0
    image = ax1.imshow(m, aspect='auto', cmap='RdBu_r', vmin=-limit, vmax=limit, interpolation='nearest')
    ax1.set_yticks(np.arange(len(m)))
    ax1.set_yticklabels(kept, fontsize=8)
    ax1.set_title('Third-octave band level error per bag (dB, predicted - measured)')
    bar = fig.add_axes((1.0 - 1.35 / width_in, 1.1 / height_in, 0.2 / width_in,
                        (height_in - 1.6) / height_in))
    fig.colorbar(image, cax=bar, label='band level error (dB)')
    columns = [m[:, i][np.isfinite(m[:, i])] for i in range(len(band_names))]
    present = [i for i, c in enumerate(columns) if c.size]
    _box_plot(ax2, [columns[i] for i in present], x[present], width=0.6)
    ax2.set_xlim(-0.5, len(band_names) - 0.5)
    ax2.axhline(0.0, color='k', lw=0.8)
    ax2.set_ylabel('band level error (dB)')
    ax2.set_title(f'Across {len(m)} bags')
    ax2.grid(True, alpha=0.3)
    ax2.set_xticks(x)
    ax2.set_xticklabels(band_names, rotation=60)
    ax2.set_xlabel('third-octave band, nominal centre (Hz)')
    return _save(fig, out_dir / 'campaign_bands.png')
