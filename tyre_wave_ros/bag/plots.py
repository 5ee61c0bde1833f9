"""PNG plots of a validation (matplotlib, Agg back end): drawing only, the numbers come from :mod:`.results`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = ['plot_validation']


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def _db(energy: np.ndarray) -> np.ndarray:
    with np.errstate(divide='ignore'):
        return 10.0 * np.log10(energy)


def _band_label(limits: Any) -> str:
    u = limits.summary
    return f'predicted, {100 * u.get("confidence", 0.95):g} % band ({u.get("method", "delta")})'


def plot_validation(result: Any, out_dir: Path, limits: Any = None) -> list[Path]:
    """Write ``spectrum.png``, ``third_octave.png`` and (with measurements) ``level_difference.png``.

    ``limits`` (a :class:`.report.ValidationBands`, ``validate --uncertainty``) adds the prediction bands,
    shaded, to the first two.
    """
    plt = _pyplot()
    written: list[Path] = []
    measured = result.measured_topic is not None and any(r.status == 'compared' for r in result.rows)
    grids = [(key, g) for key, g in result.grids.items() if g.count]
    if grids:
        key, g = max(grids, key=lambda item: item[1].count)
        order = np.argsort(g.frequency_hz)
        f = g.frequency_hz[order]
        keep = f > 0
        fig, ax = plt.subplots(figsize=(8, 4.5))
        predicted = _db(g.sum_pred[order] / g.count)
        ax.semilogx(f[keep], predicted[keep], label='predicted (model)', lw=1.2)
        if limits is not None and key in limits.spectrum:
            lo, hi = (change[order] for change in limits.spectrum[key])
            ax.fill_between(f[keep], (predicted + lo)[keep], (predicted + hi)[keep], alpha=0.3, lw=0,
                            label=_band_label(limits))
        if measured:
            ax.semilogx(f[keep], _db(g.sum_meas[order] / g.count)[keep], label='measured', lw=1.0, alpha=0.8)
        ax.set_xlabel('frequency (Hz)')
        ax.set_ylabel('mean of |F|^2 over messages (dB re 1 N^2)')
        ax.set_title(f'Hub force total_n, {g.count} messages ({g.frequency_hz.size} bins)')
        ax.grid(True, which='both', alpha=0.3)
        ax.legend()
        fig.tight_layout()
        path = out_dir / 'spectrum.png'
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    bands = result.bands
    pred = _db(result.band_pred)
    meas = _db(result.band_meas)
    x = np.arange(bands.centre_hz.size)
    nrows = 2 if measured else 1
    fig, axes = plt.subplots(nrows, 1, figsize=(9, 6 if measured else 4), sharex=True, squeeze=False)
    ax = axes[0, 0]
    ax.step(x, np.where(np.isfinite(pred), pred, np.nan), where='mid', label='predicted (model)')
    if limits is not None:
        ax.fill_between(x, limits.band_lower_db, limits.band_upper_db, step='mid', alpha=0.3, lw=0,
                        label=_band_label(limits))
    if measured:
        ax.step(x, np.where(np.isfinite(meas), meas, np.nan), where='mid', label='measured')
    ax.set_ylabel('band level (dB re 1 N)')
    ax.set_title('Third-octave band levels of total_n, energy average over messages')
    ax.grid(True, alpha=0.3)
    ax.legend()
    if measured:
        with np.errstate(invalid='ignore'):
            diff = np.where(np.isfinite(pred) & np.isfinite(meas), pred - meas, np.nan)
        axes[1, 0].bar(x, diff, color='tab:red')
        axes[1, 0].axhline(0.0, color='k', lw=0.8)
        axes[1, 0].set_ylabel('predicted - measured (dB)')
        axes[1, 0].grid(True, alpha=0.3)
    last = axes[-1, 0]
    last.set_xticks(x)
    last.set_xticklabels(bands.nominal, rotation=60)
    last.set_xlabel('third-octave band, nominal centre (Hz)')
    fig.tight_layout()
    path = out_dir / 'third_octave.png'
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)

    if measured:
        rows = [r for r in result.rows if r.status == 'compared']
        t0 = rows[0].timestamp_ns
        t = np.array([(r.timestamp_ns - t0) * 1e-9 for r in rows])
        fig, ax = plt.subplots(figsize=(8, 3.5))
        ax.plot(t, [r.level_diff_db for r in rows], '.', ms=3, label='level difference')
        ax.plot(t, [r.band_rms_diff_db for r in rows], '.', ms=3, label='rms of band differences')
        ax.axhline(0.0, color='k', lw=0.8)
        ax.set_xlabel('record time since first message (s)')
        ax.set_ylabel('dB (predicted - measured)')
        ax.set_title('Per-message error')
        ax.grid(True, alpha=0.3)
        ax.legend()
        fig.tight_layout()
        path = out_dir / 'level_difference.png'
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written
