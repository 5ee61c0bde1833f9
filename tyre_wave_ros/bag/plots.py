"""PNG plots of a validation (matplotlib, Agg canvas): drawing only, the numbers come from :mod:`.results`.

The figures are :class:`matplotlib.figure.Figure` objects on an Agg canvas,
without :mod:`matplotlib.pyplot` (its import and its figure manager cost more
than the drawing), with fixed margins instead of ``tight_layout`` (which draws
every figure once more to measure its labels) and legends in fixed corners
(``loc='best'`` tests every plotted point).  Each point of the per-message
error plot is drawn, as one marker path per series.
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from contextvars import ContextVar
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ['DPI', 'DRAWER', 'PLOT_MODULES', 'draw_validation', 'figure', 'plot_data', 'plot_names',
           'plot_validation', 'warm_up']

#: Resolution of every PNG, dots per inch.
DPI = 110
#: The modules the figures import (a campaign's workers import them before their first task).
PLOT_MODULES = ('matplotlib.figure', 'matplotlib.backends.backend_agg')
#: Draws :func:`plot_data`'s data into a folder instead of :func:`draw_validation` (set by ``validate_bag``).
DRAWER: ContextVar[Callable[[dict[str, Any], Path], list[Path]] | None] = ContextVar('DRAWER', default=None)


def figure(width_in: float, height_in: float, left_in: float = 0.85, right_in: float = 0.15,
           bottom_in: float = 0.6, top_in: float = 0.4, hspace: float = 0.2, **subplots: Any) -> tuple[Any, Any]:
    """Return a figure on an Agg canvas and its axes, with fixed margins in inches (``subplots``: of ``subplots``)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=DPI)
    FigureCanvasAgg(fig)
    fig.subplots_adjust(left=left_in / width_in, right=1.0 - right_in / width_in, bottom=bottom_in / height_in,
                        top=1.0 - top_in / height_in, hspace=hspace)
    return fig, fig.subplots(**subplots)


def warm_up() -> None:
    """Import matplotlib's figure and Agg canvas and load the font manager and the font, drawing nothing.

    What a process's first drawing costs besides the drawing: the plotting child of
    ``validate`` (:mod:`.plot_worker`) pays it ahead, while its parent validates.
    """
    import io

    fig, ax = figure(2.0, 2.0)
    ax.set_title('0')
    fig.savefig(io.BytesIO(), format='png')


def _write(fig: Any, path: Path) -> Path:
    fig.savefig(path, dpi=DPI)
    return path


def _db(energy: np.ndarray) -> np.ndarray:
    with np.errstate(divide='ignore'):
        return 10.0 * np.log10(energy)


def _band_label(limits: Any) -> str:
    u = limits.summary
    return f'predicted, {100 * u.get("confidence", 0.95):g} % band ({u.get("method", "delta")})'


def plot_data(result: Any, limits: Any = None) -> dict[str, Any]:
    """Return what :func:`draw_validation` draws, from a result and its ``limits``: numpy arrays, strings, flags.

    Plain picklable values, so that another process can draw them (:mod:`.plot_worker`).
    """
    measured = result.measured_topic is not None and any(r.status == 'compared' for r in result.rows)
    data: dict[str, Any] = {'measured': measured, 'band_label': _band_label(limits) if limits is not None else ''}
    grids = [(key, g) for key, g in result.grids.items() if g.count]
    if grids:
        key, g = max(grids, key=lambda item: item[1].count)
        order = np.argsort(g.frequency_hz)
        data['spectrum'] = {
            'frequency_hz': g.frequency_hz[order], 'count': g.count, 'bins': g.frequency_hz.size,
            'predicted': _db(g.sum_pred[order] / g.count),
            'measured': _db(g.sum_meas[order] / g.count) if measured else None,
            'change': (tuple(change[order] for change in limits.spectrum[key])
                       if limits is not None and key in limits.spectrum else None),
        }
    data['bands'] = {'nominal': list(result.bands.nominal), 'pred': _db(result.band_pred),
                     'meas': _db(result.band_meas),
                     'limits': (limits.band_lower_db, limits.band_upper_db) if limits is not None else None}
    if measured:
        rows = [r for r in result.rows if r.status == 'compared']
        t0 = rows[0].timestamp_ns
        data['messages'] = {
            't': np.array([(r.timestamp_ns - t0) * 1e-9 for r in rows]),
            'level_diff_db': np.array([r.level_diff_db for r in rows], dtype=float),
            'band_rms_diff_db': np.array([r.band_rms_diff_db for r in rows], dtype=float),
        }
    return data


def plot_validation(result: Any, out_dir: Path, limits: Any = None) -> list[Path]:
    """Write ``spectrum.png``, ``third_octave.png`` and (with measurements) ``level_difference.png``.

    ``limits`` (a :class:`.report.ValidationBands`, ``validate --uncertainty``) adds the prediction bands,
    shaded, to the first two.  Drawn by the function set in :data:`DRAWER` (:mod:`.plot_worker`: in a
    child process) if one is, else here (:func:`draw_validation`).
    """
    data = plot_data(result, limits)
    drawer = DRAWER.get()
    return drawer(data, out_dir) if drawer is not None else draw_validation(data, out_dir)


def plot_names(data: dict[str, Any]) -> list[str]:
    """Return the names of the PNGs :func:`draw_validation` draws of ``data``, in its order."""
    return ((['spectrum.png'] if 'spectrum' in data else []) + ['third_octave.png']
            + (['level_difference.png'] if data['measured'] else []))


def draw_validation(data: dict[str, Any], out_dir: Path, only: Collection[str] | None = None,
                    save: Callable[[Any, Path], Path] | None = None) -> list[Path]:
    """Draw the PNGs of :func:`plot_data`'s ``data`` into ``out_dir``; return their paths.

    ``only``: the PNGs of these names (:func:`plot_names`); ``save(figure, path)``: instead of writing the file.
    """
    from matplotlib.ticker import LogFormatter

    _save = save or _write
    written: list[Path] = []
    measured = data['measured']
    names = set(plot_names(data) if only is None else only)
    if 'spectrum.png' in names:
        s = data['spectrum']
        f = s['frequency_hz']
        keep = f > 0
        fig, ax = figure(8.0, 4.5, left_in=0.75)
        predicted = s['predicted']
        ax.semilogx(f[keep], predicted[keep], label='predicted (model)', lw=1.2)
        if s['change'] is not None:
            lo, hi = s['change']
            ax.fill_between(f[keep], (predicted + lo)[keep], (predicted + hi)[keep], alpha=0.3, lw=0,
                            label=data['band_label'])
        if measured:
            ax.semilogx(f[keep], s['measured'][keep], label='measured', lw=1.0, alpha=0.8)
        ax.set_xlabel('frequency (Hz)')
        # Decades as plain numbers (10, 100, 1000), not as 10^n: no mathtext parser to build in a fresh process.
        ax.xaxis.set_major_formatter(LogFormatter(labelOnlyBase=True))
        ax.set_ylabel('mean of |F|^2 over messages (dB re 1 N^2)')
        ax.set_title(f'Hub force total_n, {s["count"]} messages ({s["bins"]} bins)')
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(loc='upper right')
        written.append(_save(fig, out_dir / 'spectrum.png'))

    if 'third_octave.png' in names:
        written.append(_save(_third_octave(data), out_dir / 'third_octave.png'))
    if 'level_difference.png' in names:
        m = data['messages']
        t = m['t']
        fig, ax = figure(8.0, 3.5, left_in=0.75, right_in=0.15)
        ax.plot(t, m['level_diff_db'], '.', ms=3, label='level difference')
        ax.plot(t, m['band_rms_diff_db'], '.', ms=3, label='rms of band differences')
        ax.axhline(0.0, color='k', lw=0.8)
        ax.set_xlabel('record time since first message (s)')
        ax.set_ylabel('dB (predicted - measured)')
        ax.set_title('Per-message error', loc='left')
        ax.grid(True, alpha=0.3)
        ax.legend(loc='lower right', bbox_to_anchor=(1.0, 1.0), ncols=2, borderaxespad=0.1, frameon=False)
        written.append(_save(fig, out_dir / 'level_difference.png'))
    return written


def _third_octave(data: dict[str, Any]) -> Any:
    measured = data['measured']
    b = data['bands']
    pred = b['pred']
    meas = b['meas']
    x = np.arange(len(b['nominal']))
    nrows = 2 if measured else 1
    fig, axes = figure(9.0, 6.0 if measured else 4.0, left_in=0.85, bottom_in=1.05, hspace=0.12, nrows=nrows,
                       ncols=1, sharex=True, squeeze=False)
    ax = axes[0, 0]
    ax.step(x, np.where(np.isfinite(pred), pred, np.nan), where='mid', label='predicted (model)')
    if b['limits'] is not None:
        ax.fill_between(x, b['limits'][0], b['limits'][1], step='mid', alpha=0.3, lw=0,
                        label=data['band_label'])
    if measured:
        ax.step(x, np.where(np.isfinite(meas), meas, np.nan), where='mid', label='measured')
    ax.set_ylabel('band level (dB re 1 N)')
    ax.set_title('Third-octave band levels of total_n, energy average over messages')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='upper right')
    if measured:
        with np.errstate(invalid='ignore'):
            diff = np.where(np.isfinite(pred) & np.isfinite(meas), pred - meas, np.nan)
        axes[1, 0].bar(x, diff, color='tab:red')
        axes[1, 0].axhline(0.0, color='k', lw=0.8)
        axes[1, 0].set_ylabel('predicted - measured (dB)')
        axes[1, 0].grid(True, alpha=0.3)
    last = axes[-1, 0]
    last.set_xticks(x)
    last.set_xticklabels(b['nominal'], rotation=60)
    last.set_xlabel('third-octave band, nominal centre (Hz)')
    return fig
