"""Benchmark of the certified surrogate (model/surrogate.py; not a test).

For the default, Table 1, half- and double-pressure tyres (and ``--random N`` random tyres within
0.5x-2x of the defaults, not tuned on): build time per family with one BLAS thread, exact
samples, panels, certified bound; then the surrogate against the exact model on 20 000 random
frequencies in 0.5 Hz - 3 kHz for every quantity: max relative error, and whether the certified
bound held; and the time to evaluate a new 1024-frequency grid, surrogate against exact, in the
same process (ratio).

Then ratios, each of alternating pairs in one run (:mod:`ratio`, process CPU time, min/median/max),
for the default tyre: one quantity (``hub_force_per_displacement``) at a new sorted grid of 65 536
frequencies (the service's path) against the landed evaluation (:mod:`helpers.surrogate_reference`)
and against a floor, ``scipy.interpolate.PPoly`` (compiled) on the same panels in the local power
basis; the same at 65 536 unsorted frequencies; the six hub-force components at 65 536 sorted
frequencies against the landed evaluation; the build of the ``tyre`` family with
``SAMPLE_CHUNK`` exact samples per call against the landed 256.

Usage: ``.venv/bin/python bench/bench_surrogate.py [--quick] [--random N] [--pairs P] [--json FILE]``
(``--json`` writes the accuracy rows and the ratio comparisons).
Targets: max relative error <= 1e-6, the bound holds everywhere.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / 'test'))     # the test helpers: the landed evaluation

from ratio import add_ratio_arguments, compare  # noqa: E402
from scipy.interpolate import PPoly  # noqa: E402

from helpers.surrogate_reference import evaluate_columns_reference  # noqa: E402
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


def power_basis(fam: sg.FamilySurrogate, column: int) -> PPoly:
    """Return the panels of ``column`` (smooth form) as a PPoly in the local power basis ``(f - a_i)**j``."""
    c = fam.coefficients[:, :, column]                                            # (p, K) Chebyshev in x
    k = c.shape[1]
    mono = np.zeros((k, k))                                                       # a = mono @ c (powers of x)
    mono[0, 0] = 1.0
    mono[1, 1] = 1.0
    for j in range(2, k):
        mono[1:, j] = 2.0 * mono[:-1, j - 1]
        mono[:, j] -= mono[:, j - 2]
    a = c @ mono.T                                                                # (p, K)
    binom = np.array([[math.comb(j, i) * (-1.0) ** (j - i) if j >= i else 0.0 for j in range(k)]
                      for i in range(k)])
    scale = 2.0 / np.diff(fam.edges_hz)                                          # x = scale (f - a_i) - 1
    b = (a @ binom.T) * scale[:, None] ** np.arange(k)                            # (p, K) powers of f - a_i
    return PPoly(np.ascontiguousarray(b[:, ::-1].T), fam.edges_hz)


def ratios(pairs: int) -> list:
    """Surrogate evaluation and build, new against landed and the PPoly floor (module docstring)."""
    tyre = default_tyre()
    with sg.single_blas_thread():
        built = sg.build_surrogate(tyre, families=('tyre',))
    fam = built.families['tyre']
    top = fam.max_frequency_hz
    rng = np.random.default_rng(9)
    sorted_f = np.sort(rng.uniform(0.0, top, 65536))
    unsorted_f = rng.uniform(0.0, top, 65536)
    floor = power_basis(fam, 0)
    new_value = built.try_evaluate('hub_force_per_displacement', sorted_f)[0]
    ref = evaluate_columns_reference(fam, sorted_f, (0,))[0][:, 0]
    print(f'65 536 sorted frequencies: largest relative difference new / landed '
          f'{np.max(np.abs(new_value - ref) / np.abs(ref)):.1e}, PPoly floor / landed '
          f'{np.max(np.abs(floor(sorted_f) - ref) / np.abs(ref)):.1e}')
    out = [
        compare('one quantity, 65 536 sorted frequencies (service path)',
                lambda: built.try_evaluate('hub_force_per_displacement', sorted_f),
                lambda: evaluate_columns_reference(fam, sorted_f, (0,)), pairs=pairs, timer=time.process_time,
                subject_name='new', floor_name='landed'),
        compare('one quantity, 65 536 sorted frequencies (service path)',
                lambda: built.try_evaluate('hub_force_per_displacement', sorted_f), lambda: floor(sorted_f),
                pairs=pairs, timer=time.process_time, subject_name='new', floor_name='PPoly floor'),
        compare('landed evaluation against the floor, 65 536 sorted frequencies',
                lambda: evaluate_columns_reference(fam, sorted_f, (0,)), lambda: floor(sorted_f),
                pairs=pairs, timer=time.process_time, subject_name='landed', floor_name='PPoly floor'),
        compare('one quantity, 65 536 unsorted frequencies',
                lambda: built.try_evaluate('hub_force_per_displacement', unsorted_f),
                lambda: evaluate_columns_reference(fam, unsorted_f, (0,)), pairs=pairs, timer=time.process_time,
                subject_name='new', floor_name='landed'),
        compare('six hub-force components, 65 536 sorted frequencies', lambda: built.hub_force_transfer(sorted_f),
                lambda: evaluate_columns_reference(fam, sorted_f, range(6)), pairs=pairs, timer=time.process_time,
                subject_name='new', floor_name='landed'),
    ]
    chunk = sg.SAMPLE_CHUNK

    def build(samples: int) -> None:
        sg.SAMPLE_CHUNK = samples
        try:
            with sg.single_blas_thread():
                sg.build_family(sg.FAMILIES['tyre'], tyre, top, tyre.surrogate.tolerance)
        finally:
            sg.SAMPLE_CHUNK = chunk

    out.append(compare(f'build of the tyre family, {chunk} against 256 exact samples per call',
                       lambda: build(chunk), lambda: build(256), pairs=max(5, pairs // 2), timer=time.process_time,
                       subject_name=f'chunk {chunk}', floor_name='chunk 256'))
    for c in out:
        print(c.line(), flush=True)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='2000 check frequencies instead of 20 000')
    parser.add_argument('--random', type=int, default=2, help='number of random tyres (default 2)')
    add_ratio_arguments(parser)
    args = parser.parse_args()
    rows = [run(name, t, 2000 if args.quick else 20000) for name, t in tyres(args.random).items()]
    print(f'{platform.node()}: python {platform.python_version()}; timings vary with the load of the machine')
    comparisons = ratios(args.pairs)
    if args.json:
        Path(args.json).write_text(json.dumps({'tyres': rows, 'ratios': [c.as_dict() for c in comparisons]},
                                              indent=1))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
