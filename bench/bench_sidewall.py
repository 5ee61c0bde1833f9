"""Benchmark: the four side-wall stiffnesses on 4096 frequencies, vectorised vs a per-frequency loop.

Run from the repository root::

    python bench/bench_sidewall.py [config.yaml]

The baseline is the straightforward implementation: for each frequency,
``np.roots`` on Eq. (2), root selection, the 6x6 boundary matrix of Eq. (23)
built entry by entry and ``np.linalg.solve``.  Both paths run in the same
process; the script checks that they agree and prints microseconds per
frequency and the speed-up.  Not a test: no assertion on timing.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tyre_wave_ros.model import load_tyre_yaml  # noqa: E402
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
    t_vec, r_vec = best_of(lambda: vectorised(sw, f), 20)
    t_loop, r_loop = best_of(lambda: loop_baseline(sw, f), 3)
    err = np.max(np.abs(r_vec - r_loop) / np.abs(r_loop))
    n = f.size
    print(f'config: {cfg.name}, {n} log-spaced frequencies 0.1 Hz - 10 kHz, four stiffnesses')
    print(f'vectorised : {t_vec * 1e3:8.2f} ms  = {t_vec / n * 1e6:7.3f} us per frequency (best of 20)')
    print(f'loop       : {t_loop * 1e3:8.2f} ms  = {t_loop / n * 1e6:7.3f} us per frequency (best of 3)')
    print(f'speed-up   : {t_loop / t_vec:8.1f} x')
    print(f'max relative difference vectorised vs loop: {err:.2e}')


if __name__ == '__main__':
    main()
