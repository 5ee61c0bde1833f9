"""Time-domain subcommands of ``tyre-wave``: ``modes`` and ``cleat`` (no ROS needed).

The models are :mod:`tyre_wave_ros.model.rational` (the certified rational model of the hub
force and its modes) and :mod:`tyre_wave_ros.model.time_domain` (the streaming FIR filter, and the
offline FFT path); this module parses, checks, writes and plots.  Both run the causal twin of the
tyre (``damping.law: causal``, plain side-wall coupling; docs/time_domain.md).
``time-response`` is in :mod:`.time_response`.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ..core.outputs import check_outputs, write_staged
from .arguments import CliError, check_out_folder

__all__ = ['CLEAT_FILES', 'cleat_displacement_m', 'register']

KMH = 3.6
#: What ``cleat --out DIR`` writes into DIR.
CLEAT_FILES = ('cleat_force.csv', 'cleat_spectrum.csv', 'cleat_force.png')
#: Default sample rate of ``cleat``, Hz: the filter is certified to 3 kHz at it.
CLEAT_SAMPLE_RATE_HZ = 20000.0
#: Time before the patch reaches the cleat, s; the plot shows this long after the cleat (the record lasts
#: until the impulse response has ended: the filter's taps, or --pad-s).
CLEAT_LEAD_S = 0.05
CLEAT_MIN_TAIL_S = 0.2
#: Largest record of ``cleat``, samples (about 80 MB of outputs in memory).
MAX_SAMPLES = 2_000_000
METHODS = ('auto', 'filter', 'fft')


def _load(config: str | None) -> Any:
    from .model import load_config

    return load_config(config)


def _filter(tyre: Any, fs: float, method: str, allow_uncertified: bool) -> Any:
    """Return the streaming filter, or None for the FFT path (``auto``: no certified filter; a note says so)."""
    from ..model.time_domain import CertificationError, HubForceFilter, TimeDomainError

    if method == 'fft':
        return None
    try:
        return HubForceFilter(tyre, fs, allow_uncertified=allow_uncertified)
    except CertificationError as exc:
        if method == 'filter':
            raise CliError(f'{exc} (--allow-uncertified runs the best filter anyway, --method fft the exact '
                           'transfer offline)') from None
        print(f'note: no certified streaming filter ({exc}); the force is computed offline by FFT with the exact '
              'transfer of the causal twin instead (--method fft)', file=sys.stderr)
        return None
    except TimeDomainError as exc:
        raise CliError(str(exc)) from None


def cleat_displacement_m(time_s: np.ndarray, height_m: float, length_m: float, speed_m_per_s: float,
                         contact_length_m: float, arrival_s: float = CLEAT_LEAD_S) -> np.ndarray:
    """Contact-patch displacement (m, into the tyre) over a rectangular cleat: the enveloping approximation.

    The cleat (height ``h``, length ``L`` along the road) is averaged over the contact length ``l_c``:
    ``w(x) = (h / l_c) |[x - l_c/2, x + l_c/2] n [0, L]|`` with ``x = V (t - t_0)`` the position of the
    patch centre from the cleat's front edge (at ``t_0`` the patch's front reaches it).  A trapezoid
    of ramps ``min(L, l_c) / V`` long and height ``h min(L, l_c) / l_c``.  An approximation: it ignores
    the tyre's real enveloping (the effective road plane and its slopes), loss of contact, and the
    longitudinal force; it is meant for cleats that are low and short against the contact patch.
    """
    x = speed_m_per_s * (np.asarray(time_s, dtype=float) - arrival_s) - 0.5 * contact_length_m
    lo = np.maximum(x - 0.5 * contact_length_m, 0.0)
    hi = np.minimum(x + 0.5 * contact_length_m, length_m)
    out: np.ndarray = height_m * np.maximum(hi - lo, 0.0) / contact_length_m
    return out


def _header(tyre: Any, method: str, flt: Any) -> str:
    from ..model.time_domain import causal_twin

    twin = 'the tyre itself' if causal_twin(tyre) is tyre else 'its causal twin (damping.law causal, plain coupling)'
    if flt is None:
        how = 'exact transfer times the spectrum (FFT, offline)'
    else:
        how = (f'streaming FIR filter of {flt.taps} taps, {flt.max_relative_error:.2g} of the exact '
               f'transfer on {flt.band_hz[0]:g}-{flt.band_hz[1]:g} Hz'
               + ('' if flt.certified else ' (NOT certified)'))
    return f'# hub force of {tyre.name!r}, {twin}; {how}'


def _write_samples_csv(path: Path, t: np.ndarray, x: np.ndarray, forces: Any, header: str) -> None:
    from ..model.time_domain import OUTPUTS

    cols = [t, x] + [getattr(forces, name) for name in OUTPUTS]
    table = np.stack(cols, axis=1)
    with path.open('w', encoding='utf-8') as fh:
        fh.write(header + '\n')
        fh.write('time_s,displacement_m,' + ','.join(f'{name}_n' for name in OUTPUTS) + '\n')
        np.savetxt(fh, table, delimiter=',', fmt='%.12g')


def _plot(path: Path, t: np.ndarray, x: np.ndarray, forces: Any, title: str,
          spectrum: tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]] | None = None,
          t_max_s: float | None = None) -> None:
    import textwrap

    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from ..model.fir import COMPONENTS

    rows = 3 if spectrum is not None else 2
    fig, axes = plt.subplots(rows, 1, figsize=(8, 3 * rows), constrained_layout=True)
    axes[0].plot(t, 1e3 * x, lw=0.8)
    axes[0].set_ylabel('displacement (mm)')
    axes[0].set_title('\n'.join(textwrap.wrap(title, 110)), fontsize=8)
    axes[1].plot(t, forces.total, lw=1.2, label='total')
    for name in COMPONENTS:
        values = getattr(forces, name)
        if np.any(values):
            axes[1].plot(t, values, lw=0.7, label=name)
    axes[1].set_xlabel('time (s)')
    axes[1].set_ylabel('hub force (N)')
    axes[1].legend(fontsize=8, loc='upper right')   # a fixed corner: 'best' tests every sample
    for ax in axes[:2]:
        ax.grid(True, alpha=0.3)
        if t_max_s is not None:
            ax.set_xlim(0.0, t_max_s)
    if spectrum is not None:
        f, xs, fsp = spectrum
        keep = f > 0
        axes[2].loglog(f[keep], np.abs(fsp['total'][keep]), label='|F(f)|, N s')
        axes[2].loglog(f[keep], np.abs(xs[keep]) * 1e6, lw=0.8, label='|X(f)| x 1e6, m s')
        axes[2].set_xlabel('frequency (Hz)')
        axes[2].legend(fontsize=8, loc='best')
        axes[2].grid(True, which='both', alpha=0.3)
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------------
# modes
# ---------------------------------------------------------------------------

def _cmd_modes(args: argparse.Namespace) -> int:
    from ..model.rational import RationalFitError, fit_hub_force_model

    if args.max_frequency_hz is not None:
        _positive(args.max_frequency_hz, '--max-frequency-hz', 'Hz', 20000.0)
    tyre = _load(args.config)
    try:
        model = fit_hub_force_model(tyre, max_frequency_hz=args.max_frequency_hz,
                                    allow_uncertified=args.allow_uncertified)
    except RationalFitError as exc:
        raise CliError(f'{exc} (--allow-uncertified lists the modes of the best model anyway)') from None
    fn, zeta = model.modes()
    error = max(model.max_relative_error.values())
    info = {'tyre': model.tyre.name, 'damping_law': 'causal', 'coupling': 'plain', 'order': model.model.order,
            'band_hz': list(model.band_hz), 'max_relative_error': error, 'certified': model.certified,
            'tolerance': model.tolerance}
    if not model.certified:
        print(f'warning: the model is not certified: {error:.3g} off, more than {model.tolerance:g}', file=sys.stderr)
    kind = np.where(zeta >= 1.0, 'relaxation', 'mode')
    out = sys.stdout
    if args.format == 'json':
        json.dump(info | {'modes': [{'natural_frequency_hz': float(a), 'damping_ratio': float(b), 'kind': str(k)}
                                    for a, b, k in zip(fn, zeta, kind, strict=True)]}, out)
        out.write('\n')
    elif args.format == 'csv':
        out.write('natural_frequency_hz,damping_ratio,kind\n')
        for a, b, k in zip(fn, zeta, kind, strict=True):
            out.write(f'{a:.10g},{b:.10g},{k}\n')
    else:
        out.write(f'# rational model of the hub force of {info["tyre"]!r} (its causal twin), order {info["order"]}, '
                  f'{error:.2g} of the exact transfer on 0-{model.band_hz[1]:g} Hz\n')
        out.write(f'{"natural_frequency_hz":>20} {"damping_ratio":>14}  kind\n')
        for a, b, k in zip(fn, zeta, kind, strict=True):
            out.write(f'{a:20.6g} {b:14.5g}  {k}\n')
    return 0


# ---------------------------------------------------------------------------
# cleat
# ---------------------------------------------------------------------------

def _positive(value: float, option: str, unit: str, high: float) -> float:
    if not (math.isfinite(value) and 0 < value <= high):
        raise CliError(f'{option} {value:g} is not allowed; it must be > 0 and <= {high:g} {unit}')
    return value


def _cmd_cleat(args: argparse.Namespace) -> int:
    from ..model.time_domain import OUTPUTS

    check_out_folder(args.out)
    check_outputs(args.out, [('--config', args.config)], names=CLEAT_FILES)
    height = _positive(args.height_mm, '--height-mm', 'mm', 200.0) * 1e-3
    length = _positive(args.length_mm, '--length-mm', 'mm', 2000.0) * 1e-3
    speed = _positive(args.speed_kmh, '--speed-kmh', 'km/h', 500.0) / KMH
    fs = _positive(args.sample_rate_hz, '--sample-rate-hz', 'Hz', 200_000.0)
    if not (math.isfinite(args.pad_s) and 0 <= args.pad_s <= 60.0):
        raise CliError(f'--pad-s {args.pad_s:g} is not allowed; it must be >= 0 and <= 60 s')
    tyre = _load(args.config)
    contact = tyre.contact.length_m
    if contact <= 0:
        raise CliError('contact.length_m is 0: the enveloping approximation averages the cleat over the contact '
                       'length; give a tyre with a contact patch')
    event_s = (length + contact) / speed
    if (CLEAT_LEAD_S + event_s + CLEAT_MIN_TAIL_S) * fs > MAX_SAMPLES:
        raise CliError(f'the cleat would take {CLEAT_LEAD_S + event_s:.3g} s, more than {MAX_SAMPLES} samples at '
                       f'{fs:g} Hz: lower --sample-rate-hz or raise the speed')
    flt = _filter(tyre, fs, args.method, args.allow_uncertified)
    after = flt.taps / fs if flt is not None else args.pad_s
    n = int(math.ceil((CLEAT_LEAD_S + event_s) * fs)) + int(math.ceil(max(after, CLEAT_MIN_TAIL_S) * fs))
    if n > MAX_SAMPLES:
        raise CliError(f'the record would have {n} samples ({n / fs:.3g} s at {fs:g} Hz); at most {MAX_SAMPLES}: '
                       'lower --sample-rate-hz or raise the speed')
    t = np.arange(n) / fs
    x = cleat_displacement_m(t, height, length, speed, contact)
    if flt is None:
        from ..model.time_domain import fft_hub_force

        forces, method = fft_hub_force(tyre, x, fs, pad_s=0.0), 'fft'
    else:
        forces, method = flt.process(x), 'filter'
    header = (_header(tyre, method, flt) + f'; cleat {args.height_mm:g} mm x {args.length_mm:g} mm at '
              f'{args.speed_kmh:g} km/h, enveloping approximation (cleat averaged over the contact length '
              f'{contact:g} m); {fs:g} Hz')
    f = np.fft.rfftfreq(n, 1.0 / fs)
    xs = np.fft.rfft(x) / fs                                        # continuous Fourier transform, m s
    fsp = {name: np.fft.rfft(getattr(forces, name)) / fs for name in OUTPUTS}

    def write(folder: Path) -> None:
        _write_samples_csv(folder / CLEAT_FILES[0], t, x, forces, header)
        names = ['displacement_m_s', *[f'{name}_n_s' for name in OUTPUTS]]
        cols = [f, xs.real, xs.imag] + [part for name in OUTPUTS for part in (fsp[name].real, fsp[name].imag)]
        with (folder / CLEAT_FILES[1]).open('w', encoding='utf-8') as fh:
            fh.write(header + '\n')
            fh.write('frequency_hz,' + ','.join(f'{c}_re,{c}_im' for c in names) + '\n')
            np.savetxt(fh, np.stack(cols, axis=1), delimiter=',', fmt='%.12g')
        _plot(folder / CLEAT_FILES[2], t, x, forces, header.lstrip('# '), (f, xs, fsp),
              min(float(t[-1]), CLEAT_LEAD_S + event_s + CLEAT_MIN_TAIL_S))

    for path in write_staged(args.out, 'time', CLEAT_FILES, write):
        print(path, file=sys.stderr)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the time-domain subcommands to ``tyre-wave``."""
    causal = ('The tyre runs as its causal twin (damping.law causal, plain side-wall coupling; docs/time_domain.md). ')
    p = sub.add_parser(
        'modes', help="natural frequencies and damping ratios of the hub force's rational model",
        description='Fit the stable, real rational model of the hub-force transfers (vector fitting, poles common '
                    'to the components, certified against the exact transfer to time_domain.tolerance on '
                    '0..time_domain.max_frequency_hz on a check grid not used in the fit) and list its poles: a '
                    'pair p as a mode, f_n = |p|/(2 pi) and zeta = -Re p/|p|; a real pole as a relaxation '
                    '(zeta = 1). ' + causal + 'The belt-wavenumber side-wall coupling (the default) is not causal '
                    'and cannot be certified: see docs/time_domain.md.')
    p.add_argument('--config', metavar='FILE', help='tyre parameter file; default: the embedded default tyre')
    p.add_argument('--max-frequency-hz', type=float, metavar='F',
                   help='upper end of the band, Hz (default: time_domain.max_frequency_hz of the tyre)')
    p.add_argument('--format', choices=('table', 'csv', 'json'), default='table',
                   help='output format (default: table); csv columns natural_frequency_hz,damping_ratio,kind')
    p.add_argument('--allow-uncertified', action='store_true',
                   help='list the modes of the best model even if it misses the tolerance (a warning says by how much)')
    p.set_defaults(handler=_cmd_modes)

    def time_options(q: argparse.ArgumentParser) -> None:
        q.add_argument('--config', metavar='FILE', help='tyre parameter file; default: the embedded default tyre')
        q.add_argument('--method', choices=METHODS, default='auto',
                       help='filter: the certified streaming filter (from rest); fft: the exact transfer times the '
                            "record's spectrum, offline (any tyre); auto (default): the filter where one is "
                            'certified, else fft with a note on stderr')
        q.add_argument('--allow-uncertified', action='store_true',
                       help='run the best streaming filter even if it misses time_domain.tolerance')
        q.add_argument('--pad-s', type=float, default=10.0, metavar='S',
                       help='fft: zero padding after the record, s, for the response to decay (default 10)')

    p = sub.add_parser(
        'cleat', help='hub-force time history and spectrum of a rectangular cleat (enveloping approximation)',
        description='Roll the tyre over a rectangular cleat of height H and length L at speed V. The contact-patch '
                    'displacement is an APPROXIMATION: the cleat profile averaged over the contact length '
                    '(contact.length_m), a trapezoid; it ignores the real enveloping of the tyre (effective road '
                    'plane and slopes), loss of contact and the longitudinal force, and suits cleats low and short '
                    'against the contact patch. Writes DIR/cleat_force.csv (time history), DIR/cleat_spectrum.csv '
                    '(Fourier transforms of the displacement, m s, and of every force, N s, real and imaginary '
                    'parts) and DIR/cleat_force.png. The record lasts until the impulse response has ended (the '
                    "filter's length; fft: --pad-s after the cleat). " + causal
                    + 'See docs/time_domain.md.')
    p.add_argument('--height-mm', type=float, required=True, metavar='H', help='cleat height, mm (> 0)')
    p.add_argument('--length-mm', type=float, required=True, metavar='L', help='cleat length along the road, mm (> 0)')
    p.add_argument('--speed-kmh', type=float, required=True, metavar='V', help='rolling speed, km/h (> 0)')
    p.add_argument('--out', required=True, metavar='DIR', help='output folder (created if needed)')
    p.add_argument('--sample-rate-hz', type=float, default=CLEAT_SAMPLE_RATE_HZ, metavar='FS',
                   help='sample rate, Hz (default 20000: the filter is certified to 3 kHz at it)')
    time_options(p)
    p.set_defaults(handler=_cmd_cleat)
