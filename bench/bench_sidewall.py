"""Benchmark: the side-wall stiffnesses, fast path against the landed paths and a per-frequency loop, as ratios.

Run from the repository root::

    python bench/bench_sidewall.py [config.yaml] [--pairs 7] [--json FILE]

Implementations of the same numbers, timed in alternating pairs in one process (:mod:`ratio`,
process CPU time, min/median/max and the median of the per-pair ratios):

* ``new``: :func:`~tyre_wave_ros.model.sidewall.sidewall_stiffness_matrices` (roots once, closed-form
  3x3 block (Schur) solves, the lengths of the width average batched into one solve for short grids,
  guarded LAPACK only where the block guard cannot certify);
* ``landed``: :mod:`helpers.sidewall_reference` (roots per call, one guarded LAPACK 6x6 solve per
  frequency);
* ``unbatched``: :mod:`helpers.exact_reference` (block solves, one per arc length of the width average);
* ``loop``: for each frequency, ``np.roots`` on Eq. (2), root selection, the 6x6 boundary matrix of
  Eq. (23) built entry by entry and ``np.linalg.solve``.

Compared: the four stiffnesses at 4096 frequencies 0.1 Hz - 10 kHz (new / landed, new / loop) and the
nine-length width average with a belt wavenumber at 1024 and at 4 frequencies (new / landed, new /
unbatched), with the largest relative difference of each.  Not a test: no assertion on timing.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))     # the test helpers: the reference

from ratio import add_ratio_arguments, compare, write_json  # noqa: E402

from helpers import sidewall_reference as landed  # noqa: E402
from helpers.exact_reference import landed_exact  # noqa: E402
from tyre_wave_ros.model import load_tyre_yaml  # noqa: E402
from tyre_wave_ros.model.averaging import width_averaged_stiffness  # noqa: E402
from tyre_wave_ros.model.sidewall import sidewall_moduli, sidewall_stiffness_matrices  # noqa: E402


def loop_baseline(sw, frequency_hz):
    """Return (n, 4) complex: vertical input/transfer, horizontal input/transfer, one frequency at a time."""
    m = sidewall_moduli(sw)
    a, ls = m.radius_m, m.length_m
    s, b, ax, nt, pa = m.shear, m.bending, m.axial, m.tension, m.pressure_radius
    c1, s1 = np.cos(m.contact_angle_rad), np.sin(m.contact_angle_rad)
    c2, s2 = np.cos(m.hub_angle_rad), np.sin(m.hub_angle_rad)
    phi1 = np.array([[-c1, s1], [s1, c1]])
    phi2 = np.array([[c2, s2], [s2, -c2]])
    out = np.empty((len(frequency_hz), 4), dtype=complex)
    for n, f in enumerate(frequency_hz):
        w = 2 * np.pi * f
        sb, nb, pb, rb = s / ax, nt / ax, pa / ax, a * a * s / b
        zl2 = (a * w) ** 2 * m.mass_per_area / ax
        zs2 = (a * w) ** 2 * m.rotational_inertia / b
        coef = [sb + nb,
                -(zl2 + pb - nb * rb + (sb + nb) * (1 + zs2 + zl2)),
                -zl2 * (1 - pb - sb - zl2 + nb * rb - zs2 * (sb + nb)) + (zs2 - rb) * (nb + pb + zl2),
                (1 - pb - zl2) * (zs2 - rb) * zl2]
        k = np.sqrt(np.roots(coef).astype(complex)) / a
        k = np.where(k.imag > 0, -k, k)
        bm = np.zeros((6, 6), dtype=complex)
        g0 = np.zeros((2, 6), dtype=complex)
        gl = np.zeros((2, 6), dtype=complex)
        for p in range(3):
            z = k[p] * a
            amp = -1j * z / (z * z - zl2)
            e = (1 + rb) / (z * z - zs2 + rb)
            al = np.exp(-1j * k[p] * ls)
            for j, (d, ap, l0, ll) in enumerate([(-1j * k[p], amp, 1.0, al), (1j * k[p], -amp, al, 1.0)]):
                c = 2 * p + j
                bm[0, c] = l0
                bm[1, c] = ap * l0
                bm[2, c] = e * d * d * l0
                bm[3, c] = e * d * ll
                bm[4, c] = ll
                bm[5, c] = ap * ll
                fr = (s * (1 - e) + nt) * d - nt / a * ap
                nr = ax * (d * ap + 1 / a)
                g0[:, c] = [fr * l0, nr * l0]
                gl[:, c] = [fr * ll, nr * ll]
        rhs = np.zeros((6, 2), dtype=complex)
        rhs[:2] = phi1
        wp = np.linalg.solve(bm, rhs)
        kin = -phi1 @ g0 @ wp
        ktr = phi2 @ gl @ wp
        out[n] = [kin[0, 0], ktr[0, 0], kin[1, 1], ktr[1, 1]]
    return out


def vectorised(sw, frequency_hz):
    """Return (n, 4) complex from the model's vectorised path."""
    k = sidewall_stiffness_matrices(sw, frequency_hz)
    return np.stack([k.vertical_input, k.vertical_transfer, k.horizontal_input, k.horizontal_transfer], axis=1)


def landed_path(sw, frequency_hz):
    """Return (n, 4) complex from the landed vectorised path."""
    k = landed.sidewall_stiffness_matrices_reference(sw, frequency_hz)
    return np.stack([k.vertical_input, k.vertical_transfer, k.horizontal_input, k.horizontal_transfer], axis=1)


def _rel(new: np.ndarray, old: np.ndarray) -> float:
    return float(np.max(np.abs(new - old) / np.abs(old)))


def _averaged(sw, f, k_x, unbatched: bool = False):
    if unbatched:
        with landed_exact():
            return width_averaged_stiffness(sw, f, k_x)
    return width_averaged_stiffness(sw, f, k_x)


def main() -> None:
    root = Path(__file__).resolve().parents[1]
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('config', nargs='?', default=str(root / 'config' / 'paper_table1_sidewall.yaml'))
    add_ratio_arguments(parser)
    args = parser.parse_args()
    sw = load_tyre_yaml(args.config).sidewall
    pairs = args.pairs
    f = np.geomspace(0.1, 1e4, 4096)
    r_vec, r_landed = vectorised(sw, f), landed_path(sw, f)
    r_loop = loop_baseline(sw, f)
    print(f'config: {Path(args.config).name}; largest relative difference, 4096 frequencies: new / loop '
          f'{_rel(r_vec, r_loop):.1e}, new / landed {_rel(r_vec, r_landed):.1e}')
    out = [compare('four stiffnesses, 4096 log-spaced frequencies 0.1 Hz - 10 kHz', lambda: vectorised(sw, f),
                   lambda: landed_path(sw, f), pairs=pairs, timer=time.process_time, subject_name='new',
                   floor_name='landed'),
           compare('four stiffnesses, 4096 log-spaced frequencies 0.1 Hz - 10 kHz', lambda: vectorised(sw, f),
                   lambda: loop_baseline(sw, f), pairs=5, timer=time.process_time, subject_name='new',
                   floor_name='loop')]
    for n, repeat in ((1024, 1), (4, 50)):
        fa = np.linspace(1.0, 3000.0, n)
        k_x = np.where(fa > 50.0, 10.0 + fa / 100.0, 0.0)
        a = _averaged(sw, fa, k_x)
        for b, name in ((landed.width_averaged_stiffness_reference(sw, fa, k_x), 'landed'),
                        (_averaged(sw, fa, k_x, unbatched=True), 'unbatched')):
            err = max(float(np.max(np.abs(x - y) / np.abs(y).max(axis=(1, 2))[:, None, None]))
                      for x, y in ((a.input_n_per_m2, b.input_n_per_m2), (a.transfer_n_per_m2, b.transfer_n_per_m2)))
            print(f'width average, {n} frequencies: largest relative difference new / {name} {err:.1e}')

        def many(fn, fa=fa, k_x=k_x, repeat=repeat):
            return lambda: [fn(fa, k_x) for _ in range(repeat)]

        label = f'width average, 9 lengths, belt wavenumber, {n} frequencies 1 Hz - 3 kHz' + (
            f' ({repeat} calls)' if repeat > 1 else '')
        out.append(compare(label, many(lambda g, k: _averaged(sw, g, k)),
                           many(lambda g, k: landed.width_averaged_stiffness_reference(sw, g, k)), pairs=pairs,
                           timer=time.process_time, subject_name='new', floor_name='landed'))
        out.append(compare(label, many(lambda g, k: _averaged(sw, g, k)),
                           many(lambda g, k: _averaged(sw, g, k, unbatched=True)), pairs=pairs,
                           timer=time.process_time, subject_name='new', floor_name='unbatched'))
    for c in out:
        print(c.line())
    write_json(out, args.json)


if __name__ == '__main__':
    from tyre_wave_ros.process import allocator

    allocator.keep_freed_memory()     # as the node and the CLI do (TYRE_WAVE_KEEP_FREED_MEMORY=0: glibc's default)
    print(allocator.describe())
    main()
