"""Full-tyre figures of Pinnington (2006), Section 5: Figs. 15-21 (predictions only).

No measurements exist in this project, so each figure shows the model's
prediction (and, where the paper's figure compares two things, the model's
parts).  Figs. 18-19 use the approximate cross-belt model of
:func:`~tyre_wave_ros.model.belt.belt_point_mobilities` (m <= 7, docs/belt.md).
Every PNG has a CSV beside it with the plotted numbers.
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..model.belt import (
    belt_foundation,
    belt_line_mobilities,
    belt_point_mobilities,
    ring_forced_response,
    ring_properties,
)
from ..model.hubforce import hub_force_transfer
from ..model.parameters import TyreParameters

__all__ = ['make_tyre_figures']

_F_MOB = np.geomspace(10.0, 3000.0, 1200)
_F_HUB = np.geomspace(10.0, 1000.0, 1000)


def _write_csv(path: Path, f: np.ndarray, columns: dict[str, np.ndarray]) -> None:
    with path.open('w', newline='', encoding='utf-8') as fh:
        writer = csv.writer(fh)
        header = ['frequency_hz']
        for name in columns:
            header += [f'{name}_real', f'{name}_imag', f'{name}_abs']
        writer.writerow(header)
        for i, fi in enumerate(f):
            row = [f'{fi:.10g}']
            for v in columns.values():
                row += [f'{v[i].real:.8e}', f'{v[i].imag:.8e}', f'{abs(v[i]):.8e}']
            writer.writerow(row)


def _plot(path: Path, f: np.ndarray, curves: list[tuple[str, np.ndarray, str]], title: str, ylabel: str,
          notes: str = '') -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.6), dpi=110)
    for label, values, style in curves:
        ax.loglog(f, np.abs(values), style, label=label, lw=1.3)
    ax.set_xlabel('Frequency (Hz)')
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8, loc='best')
    if notes:
        fig.text(0.01, 0.01, notes, fontsize=7, alpha=0.7)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    fig.savefig(path)
    plt.close(fig)


def make_tyre_figures(tyre: TyreParameters, out_dir: Path,
                      progress: Callable[[str], None] | None = None) -> list[Path]:
    """Draw Figs. 15, 16, 17, 20 and 21 for ``tyre`` into ``out_dir`` (PNG + CSV each); return the paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda message: None)
    written: list[Path] = []
    unit = 'line mobility |v/f| (m^2/(N s)), f per metre of belt width'
    tag = f'{tyre.name}; l_ct = {tyre.contact.length_m:g} m'

    say('tyre figures: belt line mobilities (Figs. 15-17)')
    found = belt_foundation(tyre, _F_MOB)
    mob = belt_line_mobilities(tyre, _F_MOB, found)
    k_r, k_c = found.per_area(tyre.belt.width_m)
    ring = ring_properties(tyre.belt, tyre.sidewall)
    inf = 2j * np.pi * _F_MOB * ring_forced_response(ring, _F_MOB, np.array([0.0]), k_r, k_c,
                                                     infinite=True).w_m[:, 0]
    specs = [
        ('fig15_radial_line_input_mobility', 'Fig. 15: radial line input mobility (predicted)',
         [('predicted (closed ring)', mob.radial_input, '-'), ('infinite belt, same foundation', inf, '--')],
         {'radial_input': mob.radial_input, 'infinite_belt_input': inf}),
        ('fig16_radial_line_transfer_mobility_180deg', 'Fig. 16: radial line transfer mobility to 180 deg (predicted)',
         [('predicted transfer 180 deg', mob.radial_transfer_180deg, '-'),
          ('side-wall |2 K_r / b| x 1e-11 (scaled, peaks = troughs)', 1e-11 * 2 * found.radial_input
           / tyre.belt.width_m, ':')],
         {'radial_transfer_180deg': mob.radial_transfer_180deg, 'sidewall_radial_input_n_per_m2': found.radial_input}),
        ('fig17_tangential_line_input_mobility', 'Fig. 17: tangential line input mobility (predicted)',
         [('predicted tangential input', mob.tangential_input, '-')],
         {'tangential_input': mob.tangential_input}),
    ]
    for stem, title, curves, columns in specs:
        png, csv_path = out_dir / f'{stem}.png', out_dir / f'{stem}.csv'
        _plot(png, _F_MOB, curves, title, unit, tag)
        _write_csv(csv_path, _F_MOB, columns)
        written += [png, csv_path]

    say('tyre figures: point mobilities, cross-belt modes m <= 7 (Figs. 18-19, approximate model)')
    point = belt_point_mobilities(tyre, _F_MOB, m_max=7, offset_fraction=0.1, foundation=found)
    line_b = 1.0 / tyre.belt.width_m
    punit = 'point mobility |v/F| (m/(N s))'
    note = tag + '; approximate cross-belt model (docs/belt.md), z = b/10'
    for stem, title, values, line in (
            ('fig18_radial_point_input_mobility', 'Fig. 18: radial point input mobility (predicted, m <= 7)',
             point.input, mob.radial_input),
            ('fig19_radial_point_transfer_mobility_180deg',
             'Fig. 19: radial point transfer mobility at 180 deg (predicted, m <= 7)',
             point.transfer_180deg, mob.radial_transfer_180deg)):
        png, csv_path = out_dir / f'{stem}.png', out_dir / f'{stem}.csv'
        curves = [('predicted, m <= 7', values, '-'), ('m = 0 only (line mobility / b)', line * line_b, '--')]
        _plot(png, _F_MOB, curves, title, punit, note)
        _write_csv(csv_path, _F_MOB, {'point_mobility': values, 'm0_only': line * line_b})
        written += [png, csv_path]

    say('tyre figures: hub force (Figs. 20-21)')
    hub = hub_force_transfer(tyre, _F_HUB)
    ylabel = 'hub force / contact displacement |F/w_0| (N/m)'
    png, csv_path = out_dir / 'fig20_hub_force_per_displacement.png', out_dir / 'fig20_hub_force_per_displacement.csv'
    _plot(png, _F_HUB, [('predicted total', hub.total, '-')], 'Fig. 20: hub force / input displacement (predicted)',
          ylabel, tag)
    _write_csv(csv_path, _F_HUB, {'total': hub.total})
    written += [png, csv_path]
    png, csv_path = out_dir / 'fig21_hub_force_components.png', out_dir / 'fig21_hub_force_components.csv'
    curves = [('total', hub.total, 'k-'), ('contact zone', hub.contact_patch, 'b--'),
              ('free belt', hub.free_belt, 'g-.'), ('free acoustic wave', hub.free_acoustic, 'r-'),
              ('forced acoustic wave', hub.forced_acoustic, 'm-'),
              ('circumferential term (not in total)' if not tyre.coupling.include_circumferential_term
               else 'circumferential term', hub.circumferential, 'c:')]
    _plot(png, _F_HUB, curves, 'Fig. 21: components of the hub force / input displacement', ylabel, tag)
    _write_csv(csv_path, _F_HUB, {'total': hub.total, 'contact_patch': hub.contact_patch,
                                  'free_belt': hub.free_belt, 'free_acoustic': hub.free_acoustic,
                                  'forced_acoustic': hub.forced_acoustic, 'circumferential': hub.circumferential})
    written += [png, csv_path]
    say(f'tyre figures: {len(written)} files in {out_dir}')
    return written
