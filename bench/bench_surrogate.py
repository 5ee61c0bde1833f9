"""Benchmark of the certified surrogate (model/surrogate.py; not a test).

For the default, Table 1, half- and double-pressure tyres (and ``--random N`` random tyres within
0.5x-2x of the defaults, not tuned on): build time per family with one BLAS thread, exact
samples, panels, certified bound; then the surrogate against the exact model on 20 000 random
frequencies in 0.5 Hz - 3 kHz for every quantity: max relative error, and whether the certified
bound held; and the time to evaluate a new 1024-frequency grid, surrogate against exact, in the
same process (ratio).

Usage: ``.venv/bin/python bench/bench_surrogate.py [--quick] [--random N] [--json FILE]``.
Targets: max relative error <= 1e-6, the bound holds everywhere, build <= 2 s.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tyre_wave_ros.model import (  # noqa: E402
    ParameterError,
    default_tyre,
    hubforce,  # noqa: E402
    load_tyre_yaml,
)
from tyre_wave_ros.model import surrogate as sg  # noqa: E402


def tyres(n_random: int) -> dict:
    d = default_tyre()
    out = {'default': d, 'table1': load_tyre_yaml(REPO / 'config' / 'paper_table1_sidewall.yaml'),
           'half_pressure': d.replace(pressure_pa=1e5), 'double_pressure': d.replace(pressure_pa=4e5)}
    rng = np.random.default_rng(2026)
    names = ('pressure_pa', 'sidewall.thickness_m', 'sidewall.shear_modulus_pa', 'sidewall.axial_stiffness_n_per_m',
             'sidewall.mass_per_area_kg_per_m2', 'belt.mass_per_area_kg_per_m2',
             'belt.bending_stiffness_circumferential_n_m', 'belt.axial_stiffness_circumferential_n_per_m',
             'belt.shear_modulus_circumferential_pa', 'contact.length_m')
    base = d.to_flat()
    while len(out) < 4 + n_random:
        values = {n.replace('.', '__'): base[n] * float(np.exp(rng.uniform(np.log(0.5), np.log(2.0)))) for n in names}
        values['sidewall__loss_factor_shear'] = float(rng.uniform(0.03, 0.3))
        values['belt__loss_factor_bending_shear'] = float(rng.uniform(0.03, 0.3))
        values['cavity__loss_factor'] = float(rng.uniform(0.01, 0.1))
        try:
            out[f'random_{len(out) - 3}'] = d.replace(**values)
        except ParameterError:
            continue
    return out


def run(name: str, tyre, n_check: int) -> dict:
    with sg.single_blas_thread():
        built = sg.build_surrogate(tyre)
    fam_rows = {k: {'build_s': round(v.build_time_s, 3), 'samples': v.samples, 'panels': int(v.certified.size),
                    'uncertified': int(np.sum(~v.certified))} for k, v in built.families.items()}
    f = np.random.default_rng(7).uniform(0.5, 3000.0, n_check)
    worst, held = {}, True
    for fam_name, fam in sg.FAMILIES.items():
        exact = fam.exact(tyre, f)
        covered = built.families[fam_name].panels(f) >= 0
        for i, q in enumerate(fam.quantities):
            values, bound = built.evaluate(q, f[covered])
            err = np.abs(values - exact[covered, i]) / np.abs(exact[covered, i])
            per_panel = built.families[fam_name].bound[built.families[fam_name].panels(f[covered]), i]
            ok = bool(np.all(err <= per_panel))
            held &= ok
            worst[q] = {'max_rel_err': float(err.max()), 'bound': bound, 'bound_held': ok,
                        'exact_fallback_fraction': float(1 - covered.mean())}
    grid = np.sort(np.random.default_rng(8).uniform(0.0, 3000.0, 1024))
    t_ex, t_sur = [], []
    for _ in range(5):
        g = grid + np.random.default_rng(len(t_ex)).uniform(0, 1e-3)
        t0 = time.perf_counter()
        hubforce.hub_force_transfer(tyre, g)
        t1 = time.perf_counter()
        built.hub_force_transfer(g)
        t2 = time.perf_counter()
        t_ex.append(t1 - t0)
        t_sur.append(t2 - t1)
    row = {'tyre': name, 'build_s': round(built.build_time_s, 3), 'samples': built.samples, 'panels': built.panels,
           'certified_bound': built.certified_bound, 'bound_held_everywhere': held,
           'max_rel_err_any_quantity': max(v['max_rel_err'] for v in worst.values()),
           'hub_new_1024_grid_ms': {'exact_p50': 1e3 * float(np.median(t_ex)),
                                    'surrogate_p50': 1e3 * float(np.median(t_sur))},
           'families': fam_rows, 'quantities': worst}
    fams = ', '.join(f"{k} {v['build_s']:.2f}" for k, v in fam_rows.items())
    ms = row['hub_new_1024_grid_ms']
    print(f"{name:16s} build {row['build_s']:.2f} s ({fams}), samples {row['samples']}, panels {row['panels']}, "
          f"bound {row['certified_bound']:.2g}, max rel err {row['max_rel_err_any_quantity']:.2g}, bound held "
          f"{held}; hub 1024 new grid: exact {ms['exact_p50']:.1f} ms, surrogate {ms['surrogate_p50']:.2f} ms",
          flush=True)
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='2000 check frequencies instead of 20 000')
    parser.add_argument('--random', type=int, default=2, help='number of random tyres (default 2)')
    parser.add_argument('--json', help='write the results to this file')
    args = parser.parse_args()
    rows = [run(name, t, 2000 if args.quick else 20000) for name, t in tyres(args.random).items()]
    print(f'{platform.node()}: python {platform.python_version()}; timings vary with the load of the machine')
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
