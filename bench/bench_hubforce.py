"""Benchmark (not a test): the exact hub-force transfer, new against landed, as ratios measured in one run.

Run: ``python bench/bench_hubforce.py [--config config/default_tyre.yaml] [--pairs 7] [--repeat 20] [--json FILE]``.

The landed path is :mod:`helpers.exact_reference` (one side-wall block solve per arc length of the
width average, 3x3 products row by row), substituted for the live functions while it runs; the two
alternate pair by pair (:mod:`ratio`, process CPU time).  Printed, each with min/median/max:

* one small request (1, 4, 16 frequencies in 10 Hz-1 kHz): the call, new / landed;
* its fixed cost: the call's time minus its frequencies' share of one vectorised call at
  ``--big`` frequencies 0-3 kHz (the issue's floor: the same frequencies in one vectorised call),
  new / landed, and the new fixed cost in ms (issue 28's target: <= 1 ms) and in frequency-equivalents
  of the vectorised call;
* the vectorised call's time per frequency at ``--big`` frequencies, new / landed;
* the largest relative difference of any component between the two (they compute the same numbers).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import fields
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'test'))     # the test helpers: the landed reference

from ratio import MIN_PAIRS, Comparison, add_ratio_arguments, compare, write_json  # noqa: E402

from helpers.exact_reference import landed_exact  # noqa: E402
from tyre_wave_ros.model import load_tyre_yaml  # noqa: E402
from tyre_wave_ros.model.hubforce import HubForceTransfer, hub_force_transfer  # noqa: E402


def _landed(tyre, f) -> HubForceTransfer:
    with landed_exact():
        return hub_force_transfer(tyre, f)


def _repeated(fn, repeat: int):
    def run() -> None:
        for _ in range(repeat):
            fn()
    return run


def largest_difference(tyre, f) -> float:
    new, old = hub_force_transfer(tyre, f), _landed(tyre, f)
    worst = 0.0
    for fl in fields(HubForceTransfer):
        if fl.name in ('frequency_hz', 'includes_circumferential'):
            continue
        a, b = getattr(new, fl.name), getattr(old, fl.name)
        ok = np.abs(b) > 0
        worst = max(worst, float(np.max(np.abs(a[ok] - b[ok]) / np.abs(b[ok]), initial=0.0)))
    return worst


def fixed_cost(tyre, n: int, big: np.ndarray, pairs: int, repeat: int) -> tuple[Comparison, Comparison, list[float]]:
    """Alternate new and landed: ``repeat`` calls at n frequencies, then one call at ``big``; per pair.

    Returns the small-call comparison, the fixed-cost comparison (call minus n times the per-frequency
    time of the big call, each side its own) and the new fixed costs in big-call frequency-equivalents.
    """
    f = np.linspace(10.0, 1000.0, n)
    sides = {'new': hub_force_transfer, 'landed': _landed}
    times: dict[str, dict[str, list[float]]] = {s: {'small': [], 'big': []} for s in sides}
    for k in range(pairs + 1):                                             # one untimed warm-up pair
        for side, fn in sides.items():
            t0 = time.process_time()
            for _ in range(repeat):
                fn(tyre, f)
            t1 = time.process_time()
            fn(tyre, big)
            t2 = time.process_time()
            if k:
                times[side]['small'].append((t1 - t0) / repeat)
                times[side]['big'].append(t2 - t1)
    fixed = {s: [small - n * b / big.size for small, b in zip(t['small'], t['big'], strict=True)]
             for s, t in times.items()}
    small = Comparison(f'exact call, {n} frequencies', 'new', 'landed', tuple(times['new']['small']),
                       tuple(times['landed']['small']))
    fixed_c = Comparison(f'fixed cost per call, {n} frequencies (call - its share of a {big.size}-frequency call)',
                         'new', 'landed', tuple(fixed['new']), tuple(fixed['landed']))
    per_f = [fx / (b / big.size) for fx, b in zip(fixed['new'], times['new']['big'], strict=True)]
    return small, fixed_c, per_f


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--config', default=str(REPO / 'config' / 'default_tyre.yaml'))
    parser.add_argument('--repeat', type=int, default=20, help='calls per timed small request (default 20)')
    parser.add_argument('--big', type=int, default=4096, help='frequencies of the vectorised call (default 4096)')
    parser.add_argument('--rounds', type=int, help='alias of --pairs')
    add_ratio_arguments(parser)
    args = parser.parse_args()
    pairs = max(MIN_PAIRS, args.rounds or args.pairs)
    tyre = load_tyre_yaml(args.config)
    big = np.linspace(0.0, 3000.0, args.big)
    out = []
    for n in (1, 4, 16):
        small, fixed, per_f = fixed_cost(tyre, n, big, pairs, args.repeat)
        out += [small, fixed]
        print(small.line())
        print(fixed.line())
        lo, mid, hi = fixed.subject_span_s
        print(f'  new fixed cost {mid * 1e3:.3f} ms (min {lo * 1e3:.3f}, max {hi * 1e3:.3f}; issue 28 target <= 1 ms) '
              f'= {statistics.median(per_f):.0f} frequencies of the vectorised call')
    vec = compare(f'vectorised exact call, {big.size} frequencies 0-3 kHz', lambda: hub_force_transfer(tyre, big),
                  lambda: _landed(tyre, big), pairs=pairs, timer=time.process_time, subject_name='new',
                  floor_name='landed')
    out.append(vec)
    print(vec.line())
    grids = [np.array([0.0]), np.array([0.0, 1e-3, 80.0]), np.linspace(10.0, 1000.0, 16), big]
    print(f'largest relative difference new / landed, any component (0 Hz to 3 kHz): '
          f'{max(largest_difference(tyre, g) for g in grids):.1e}')
    write_json(out, args.json)


if __name__ == '__main__':
    from tyre_wave_ros.process import allocator

    allocator.keep_freed_memory()     # as the node and the CLI do (TYRE_WAVE_KEEP_FREED_MEMORY=0: glibc's default)
    print(allocator.describe())
    main()
