"""PNG plots of a campaign (matplotlib, Agg back end): drawing only, the numbers come from :mod:`.campaign`."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ['plot_campaign']


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    """Save through a temporary file and a rename, so a PNG is never half-written."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f'.{path.stem}.', suffix='.png')
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=110)
        os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)
    return path


def plot_campaign(rows: Sequence[dict[str, Any]], band_names: Sequence[str], band_db: np.ndarray,
                  out_dir: Path) -> list[Path]:
    """Write ``campaign_level_error.png`` (per bag) and ``campaign_bands.png`` (heat map and box plot).

    ``band_db`` has shape ``(len(rows), len(band_names))``: the band level
    errors of each bag in dB, NaN where a bag has none (failed, no bins).
    """
    plt = _pyplot()
    written = []
    names = [r['output'] for r in rows]
    level = np.array([np.nan if r.get('overall_level_error_db') is None else r['overall_level_error_db']
                      for r in rows], dtype=float)
    failed = np.array([bool(r['error']) for r in rows])
    y = np.arange(len(rows))
    height = max(2.5, 0.28 * len(rows) + 1.2)
    fig, ax = plt.subplots(figsize=(8, height))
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
    fig.tight_layout()
    written.append(_save(fig, out_dir / 'campaign_level_error.png'))
    plt.close(fig)

    ok = ~failed & np.isfinite(band_db).any(axis=1)
    if ok.any():
        m = band_db[ok]
        x = np.arange(len(band_names))
        fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(10, height + 4), sharex=True, layout='constrained',
                                       gridspec_kw={'height_ratios': [max(len(m), 3), 4]})
        limit = float(np.nanmax(np.abs(m))) or 1.0
        image = ax1.imshow(m, aspect='auto', cmap='RdBu_r', vmin=-limit, vmax=limit, interpolation='nearest')
        ax1.set_yticks(np.arange(len(m)))
        ax1.set_yticklabels([n for n, keep in zip(names, ok, strict=True) if keep], fontsize=8)
        ax1.set_title('Third-octave band level error per bag (dB, predicted - measured)')
        fig.colorbar(image, ax=[ax1, ax2], label='band level error (dB)', shrink=0.6)
        columns = [m[:, i][np.isfinite(m[:, i])] for i in range(len(band_names))]
        present = [i for i, c in enumerate(columns) if c.size]
        ax2.boxplot([columns[i] for i in present], positions=x[present], widths=0.6)
        ax2.axhline(0.0, color='k', lw=0.8)
        ax2.set_ylabel('band level error (dB)')
        ax2.set_title(f'Across {len(m)} bags')
        ax2.grid(True, alpha=0.3)
        ax2.set_xticks(x)
        ax2.set_xticklabels(band_names, rotation=60)
        ax2.set_xlabel('third-octave band, nominal centre (Hz)')
        written.append(_save(fig, out_dir / 'campaign_bands.png'))
        plt.close(fig)
    return written
