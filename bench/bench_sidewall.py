"""Benchmark: the four side-wall stiffnesses on 4096 frequencies: fast path vs landed path vs a per-frequency loop.

Run from the repository root::

    python bench/bench_sidewall.py [config.yaml]

Three implementations of the same numbers run in one process:

* ``new``: :func:`~tyre_wave_ros.model.sidewall.sidewall_stiffness_matrices` (roots once, closed-form
  3x3 block (Schur) solves, guarded LAPACK only where the block guard cannot certify);
* ``landed``: :mod:`helpers.sidewall_reference` (the previous implementation, kept for
  tests and benchmarks: roots per call, one guarded LAPACK 6x6 solve per frequency);
* ``loop``: for each frequency, ``np.roots`` on Eq. (2), root selection, the 6x6 boundary matrix of
  Eq. (23) built entry by entry and ``np.linalg.solve``.

``new`` and ``landed`` are timed alternately (so load changes on a shared machine hit both), the
ratio is the median of the per-round ratios.  The same is done for the width-fluctuation average
(nine arc lengths, Section 3.3) with a belt wavenumber, which is what the full tyre evaluates.
Not a test: no assertion on timing.  The printed target (<= 2 us per frequency) is for a quiet
machine; the ratio against ``landed`` is what compares across machines.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))     # the test helpers: the reference

from helpers import sidewall_reference as landed  # noqa: E402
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


def alternate(fn_new, fn_old, rounds):
    """Time two functions alternately.

    Returns (median new, median old, median ratio old/new, min new, min old) in s, and the median
    ratio of process CPU times (less sensitive to other jobs on a shared machine).
    """
    t_new, t_old, ratio, cpu_ratio = [], [], [], []
    for _ in range(rounds):
        c0, t0 = time.process_time(), time.perf_counter()
        fn_new()
        c1, t1 = time.process_time(), time.perf_counter()
        fn_old()
        c2, t2 = time.process_time(), time.perf_counter()
        t_new.append(t1 - t0)
        t_old.append(t2 - t1)
        ratio.append((t2 - t1) / (t1 - t0))
        cpu_ratio.append((c2 - c1) / max(c1 - c0, 1e-9))
    return (float(np.median(t_new)), float(np.median(t_old)), float(np.median(ratio)), min(t_new), min(t_old),
            float(np.median(cpu_ratio)))


def best_of(fn, repeat):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def main() -> None:
    root = Path(__file__).resolve().parents[1]
    cfg = Path(sys.argv[1]) if len(sys.argv) > 1 else root / 'config' / 'paper_table1_sidewall.yaml'
    sw = load_tyre_yaml(cfg).sidewall
    f = np.geomspace(0.1, 1e4, 4096)
    vectorised(sw, f[:16])                           # warm-up (imports, caches)
    landed_path(sw, f[:16])
    n = f.size
    med_new, med_old, ratio, min_new, min_old, cpu = alternate(lambda: vectorised(sw, f), lambda: landed_path(sw, f),
                                                               21)
    r_vec, r_landed = vectorised(sw, f), landed_path(sw, f)
    t_loop, r_loop = best_of(lambda: loop_baseline(sw, f), 3)
    err = np.max(np.abs(r_vec - r_loop) / np.abs(r_loop))
    err_landed = np.max(np.abs(r_vec - r_landed) / np.abs(r_landed))
    print(f'config: {cfg.name}, {n} log-spaced frequencies 0.1 Hz - 10 kHz, four stiffnesses')
    print(f'new        : median {med_new * 1e3:8.2f} ms = {med_new / n * 1e6:7.3f} us per frequency '
          f'(min {min_new / n * 1e6:.3f} us; 21 rounds alternating with landed; target <= 2 us)')
    print(f'landed     : median {med_old * 1e3:8.2f} ms = {med_old / n * 1e6:7.3f} us per frequency '
          f'(min {min_old / n * 1e6:.3f} us)')
    print(f'speed-up new vs landed (median of per-round ratios): {ratio:6.2f} x (CPU time: {cpu:.2f} x)')
    print(f'loop       : {t_loop * 1e3:8.2f} ms  = {t_loop / n * 1e6:7.3f} us per frequency (best of 3)')
    print(f'speed-up new vs loop: {t_loop / min_new:8.1f} x (best against best)')
    print(f'max relative difference new vs loop: {err:.2e}; new vs landed: {err_landed:.2e}')
    # The full tyre's side-wall: nine width-fluctuation lengths with a belt wavenumber (Section 3.3).
    fa = np.linspace(1.0, 3000.0, 1024)
    k_x = np.where(fa > 50.0, 10.0 + fa / 100.0, 0.0)
    new_avg = lambda: width_averaged_stiffness(sw, fa, k_x)              # noqa: E731
    old_avg = lambda: landed.width_averaged_stiffness_reference(sw, fa, k_x)  # noqa: E731
    new_avg()
    old_avg()
    med_new, med_old, ratio, min_new, _, cpu = alternate(new_avg, old_avg, 11)
    a, b = new_avg(), old_avg()
    err = max(float(np.max(np.abs(x - y) / np.abs(y).max(axis=(1, 2))[:, None, None]))
              for x, y in ((a.input_n_per_m2, b.input_n_per_m2), (a.transfer_n_per_m2, b.transfer_n_per_m2)))
    print('width average, 9 lengths, belt wavenumber, 1024 frequencies 1 Hz - 3 kHz:')
    print(f'  new median {med_new * 1e3:.2f} ms ({med_new / fa.size * 1e6:.2f} us per frequency, min '
          f'{min_new * 1e3:.2f} ms), landed {med_old * 1e3:.2f} ms, speed-up {ratio:.2f} x '
          f'(CPU time {cpu:.2f} x), max relative difference {err:.1e}')


if __name__ == '__main__':
    from tyre_wave_ros.process import allocator

    allocator.keep_freed_memory()     # as the node and the CLI do (TYRE_WAVE_KEEP_FREED_MEMORY=0: glibc's default)
    print(allocator.describe())
    main()
