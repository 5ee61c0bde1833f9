"""Side-wall figures of Pinnington (2006): Figs. 2a-c, 3-8 and 10-12, from the model.

Computing and drawing are apart: :func:`sidewall_figure_data` returns the
curves (numbers only, from :mod:`tyre_wave_ros.model`), :func:`make_sidewall_figures`
draws each as a PNG (matplotlib, Agg) and writes a CSV with every curve beside it.
Line styles follow the paper's legends.  The comparison with the paper's
figures is in ``docs/sidewall.md``.
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..model.averaging import width_averaged_stiffness
from ..model.belt import belt_foundation
from ..model.parameters import TyreParameters
from ..model.sidewall import sidewall_moduli, sidewall_stiffness_matrices, sidewall_wavenumbers
from ..model.strip import (
    belt_wavenumber_modified_stiffness,
    free_shear_wavenumber,
    sidewall_circumferential_stiffness,
)
from ..model.wave_equation import amplitude_ratio_u_w, normalised_constants

__all__ = ['Curve', 'FigureData', 'make_sidewall_figures', 'sidewall_figure_data']

#: Frequency axis of the figures, Hz.
FREQUENCY_HZ = np.geomspace(10.0, 1e4, 1500)


@dataclass(frozen=True)
class Curve:
    """One plotted line: label, complex values (plotted as ``kind``), matplotlib style."""

    label: str
    values: np.ndarray
    style: str
    kind: str = 'abs'            # 'abs', 'real' or 'phase'


@dataclass(frozen=True)
class FigureData:
    """The numbers of one figure."""

    stem: str
    title: str
    ylabel: str
    curves: list[Curve]
    frequency_hz: np.ndarray = field(default_factory=lambda: FREQUENCY_HZ)
    yscale: str = 'log'
    note: str = ''


def _angle_variant(tyre: TyreParameters, phi_s: float) -> TyreParameters:
    """Return the side-wall of the same length subtending 2 phi_s, contact angle pi/2 - phi_s (Figs. 6-7)."""
    return tyre.replace(sidewall__half_angle_rad=phi_s, sidewall__contact_angle_rad=np.pi / 2 - phi_s)


def sidewall_figure_data(tyre: TyreParameters, frequency_hz: np.ndarray | None = None) -> list[FigureData]:
    """Return the data of Figs. 2a-c, 3-8, 10-12 for ``tyre`` (its side-wall and belt)."""
    f = FREQUENCY_HZ if frequency_hz is None else np.asarray(frequency_hz, dtype=float)
    sw = tyre.sidewall
    tag = f'{tyre.name}: l_s = {sw.length_m * 1e3:g} mm, phi_s = {sw.half_angle_rad:.4g} rad, ' \
          f't_s = {sw.thickness_m * 1e3:g} mm, P = {tyre.pressure_pa / 1e5:g} bar'
    out: list[FigureData] = []

    k = sidewall_wavenumbers(sw, f)
    # The belt wavenumber of the tyre model: the dominant travelling root of the belt ring on its
    # side-wall foundation (belt.belt_foundation), 0 where no belt wave travels, so that the
    # static stiffness is unchanged as Section 3.3 says.
    kb = belt_foundation(tyre, f).belt_wavenumber_per_m
    m = sidewall_moduli(sw).at(2 * np.pi * f)              # the damping law at f (a no-op for the paper's)
    const = normalised_constants(m.radius_m, m.shear, m.tension, m.pressure_radius, m.axial, m.bending,
                                 m.mass_per_area, m.rotational_inertia, 2 * np.pi * f)
    ratio = amplitude_ratio_u_w(k, m.radius_m, const.zl2)
    roots = [('root 1', '--'), ('root 2', '-.'), ('root 3', '-')]
    out.append(FigureData('fig02a_wavenumber_modulus', 'Fig. 2a: side-wall wavenumber modulus',
                          'wavenumber |k| (1/m)',
                          [Curve(n, k[:, i], s) for i, (n, s) in enumerate(roots)]
                          + [Curve('dominant belt wavenumber (Re, belt on side-walls)', kb + 0j, 'k:')], f, note=tag))
    out.append(FigureData('fig02b_wavenumber_phase', 'Fig. 2b: side-wall wavenumber phase', 'phase of k (rad)',
                          [Curve(n, k[:, i], s, 'phase') for i, (n, s) in enumerate(roots)], f, 'linear', tag))
    out.append(FigureData('fig02c_amplitude_ratio', 'Fig. 2c: wave amplitude ratio |u/w|', '|u/w| (-)',
                          [Curve(n, ratio[:, i], s) for i, (n, s) in enumerate(roots)], f, note=tag))

    base = sidewall_stiffness_matrices(sw, f)
    unit = 'stiffness per length (N/m$^2$)'
    for stem, title, kin, ktr in [
            ('fig03_vertical_stiffness', 'Fig. 3: vertical dynamic stiffness/length', base.vertical_input,
             base.vertical_transfer),
            ('fig04_horizontal_stiffness', 'Fig. 4: horizontal dynamic stiffness/length', base.horizontal_input,
             base.horizontal_transfer)]:
        out.append(FigureData(stem, title, unit,
                              [Curve('input real part (|Re|; negative dotted)', kin, 'k--', 'real'),
                               Curve('transfer modulus', ktr, 'b-'), Curve('input modulus', kin, 'r-')], f,
                              note=tag))

    curves = []
    for p, style in [(1e5, 'g-'), (2e5, 'b-'), (4e5, 'r--')]:
        kp = sidewall_stiffness_matrices(tyre.replace(pressure_pa=p).sidewall, f)
        curves.append(Curve(f'{p / 1e5:g} bar (transfer)', kp.vertical_transfer, style))
    out.append(FigureData('fig05_vertical_vs_pressure', 'Fig. 5: vertical transfer stiffness/length vs. pressure',
                          unit, curves, f, note=tag))

    angles = [(1e-3, '0 rad (1e-3)', 'k-'), (np.pi / 6, 'pi/6 rad', 'b--'), (np.pi / 3, 'pi/3 rad', 'g-.'),
              (np.pi / 2, 'pi/2 rad', 'r-')]
    by_angle = [(lab, sty, sidewall_stiffness_matrices(_angle_variant(tyre, a).sidewall, f)) for a, lab, sty in angles]
    out.append(FigureData('fig06_horizontal_vs_angle', 'Fig. 6: horizontal transfer stiffness modulus vs. angle',
                          unit, [Curve(lab, kk.horizontal_transfer, sty) for lab, sty, kk in by_angle], f,
                          note=tag + '; phi_1 = pi/2 - phi_s, l_s fixed'))
    out.append(FigureData('fig07_vertical_vs_angle', 'Fig. 7: vertical transfer stiffness modulus vs. angle',
                          unit, [Curve(lab, kk.vertical_transfer, sty) for lab, sty, kk in by_angle], f,
                          note=tag + '; phi_1 = pi/2 - phi_s, l_s fixed'))

    curves = []
    mu_per_t = sw.mass_per_area_kg_per_m2 / sw.thickness_m
    for t_mm, style in [(8, 'b-'), (16, 'r--'), (2, 'g-')]:
        tt = tyre.replace(sidewall__thickness_m=t_mm * 1e-3, sidewall__mass_per_area_kg_per_m2=mu_per_t * t_mm * 1e-3)
        curves.append(Curve(f'{t_mm} mm', sidewall_stiffness_matrices(tt.sidewall, f).vertical_transfer, style))
    out.append(FigureData('fig08_vertical_vs_thickness', 'Fig. 8: vertical transfer stiffness modulus vs. thickness',
                          unit, curves, f, note=tag + '; mu_s scaled with t_s'))

    ks = free_shear_wavenumber(sw, f)
    strips = [(r, sidewall_circumferential_stiffness(sw, f, r * ks.real)) for r in (0.5, 0.7, 1.0, 1.4)]
    styles = {0.5: 'b-', 0.7: 'g--', 1.0: 'r-.', 1.4: 'k-'}
    for idx, stem, title in [(0, 'fig10_strip_input_shear_stiffness', 'Fig. 10: input shear stiffness of an '
                              'edge-excited strip'),
                             (1, 'fig11_strip_transfer_shear_stiffness', 'Fig. 11: transfer shear stiffness of an '
                              'edge-excited strip')]:
        out.append(FigureData(stem, title, unit,
                              [Curve(f'k_x/k_s = {r:g}', kk[idx], styles[r]) for r, kk in strips], f, note=tag))

    mod = belt_wavenumber_modified_stiffness(sw, f, kb)
    avg = width_averaged_stiffness(sw, f, kb)
    sigma = sw.width_fluctuation_relative_std
    out.append(FigureData('fig12_belt_wavenumber_modified', 'Fig. 12: vertical stiffness modified for the belt '
                          'wavenumber', unit,
                          [Curve('input', mod.vertical_input, 'r-'), Curve('transfer', mod.vertical_transfer, 'b--'),
                           Curve(f'input {sigma * 100:g}% width spread', avg.vertical_input, 'm-', 'abs'),
                           Curve(f'transfer {sigma * 100:g}% width spread', avg.vertical_transfer, 'c-.'),
                           Curve('input, unmodified (Fig. 3)', base.vertical_input, 'k:')], f,
                          note=tag + '; belt wavenumber: dominant root of the belt on its side-wall foundation'))
    return out


def _write_csv(path: Path, data: FigureData) -> None:
    with path.open('w', newline='', encoding='utf-8') as fh:
        writer = csv.writer(fh)
        header = ['frequency_hz']
        for c in data.curves:
            name = c.label.replace(',', ';')
            header += [f'{name} real', f'{name} imag', f'{name} abs']
        writer.writerow(header)
        for i, fi in enumerate(data.frequency_hz):
            row = [f'{fi:.10g}']
            for c in data.curves:
                v = complex(c.values[i])
                row += [f'{v.real:.8e}', f'{v.imag:.8e}', f'{abs(v):.8e}']
            writer.writerow(row)


def _draw(path: Path, data: FigureData) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.6), dpi=110)
    f = data.frequency_hz
    for c in data.curves:
        if c.kind == 'phase':
            ax.semilogx(f, np.angle(c.values), c.style, label=c.label, lw=1.3)
        elif c.kind == 'real':
            re = np.real(c.values)
            ax.loglog(f, np.where(re > 0, re, np.nan), c.style, label=c.label, lw=1.1)
            ax.loglog(f, np.where(re < 0, -re, np.nan), c.style[0] + ':', lw=0.9)
        else:
            ax.loglog(f, np.abs(c.values), c.style, label=c.label, lw=1.3)
    if data.yscale == 'log':
        top = max(np.nanmax(np.abs(c.values)) for c in data.curves)
        bottom = min(np.nanmin(np.abs(c.values)) for c in data.curves)
        ax.set_ylim(max(bottom / 1.5, top * 1e-5), top * 1.5)     # at most 5 decades (Fig. 11 decays to 1e-43)
    if data.yscale == 'linear' and all(c.kind == 'phase' for c in data.curves):
        ax.set_ylim(-np.pi / 2 - 0.2, 0.2)
        ax.set_yticks([-np.pi / 2, -np.pi / 4, 0])
        ax.set_yticklabels(['-pi/2', '-pi/4', '0'])
    ax.set_xlabel('Frequency (Hz)')
    ax.set_ylabel(data.ylabel)
    ax.set_title(data.title, fontsize=10)
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8, loc='best')
    if data.note:
        fig.text(0.01, 0.01, data.note, fontsize=6.5, alpha=0.7)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    fig.savefig(path)
    plt.close(fig)


def make_sidewall_figures(tyre: TyreParameters, out_dir: Path,
                          progress: Callable[[str], None] | None = None) -> list[Path]:
    """Draw Figs. 2a-c, 3-8, 10-12 for ``tyre`` into ``out_dir`` (PNG + CSV each); return the paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda message: None)
    say('side-wall figures: computing (Figs. 2-12)')
    written: list[Path] = []
    for data in sidewall_figure_data(tyre):
        png, csv_path = out_dir / f'{data.stem}.png', out_dir / f'{data.stem}.csv'
        _draw(png, data)
        _write_csv(csv_path, data)
        written += [png, csv_path]
        say(f'side-wall figures: {png.name}')
    return written
