"""Benchmark (not a test): hub-force transfer, all components, cold and warm cache; new vs landed side-wall.

Targets (quiet machine): cold <= 100 ms at 2048 frequencies and warm <= 1 ms; cold exact transfer at
1024 frequencies (0-3 kHz) <= 25 ms and at least 2x faster than with the landed side-wall.  Run:
``python bench/bench_hubforce.py [--config config/default_tyre.yaml] [--repeat 7] [--rounds 15]``.
Cold = a fresh :class:`HubForceCache` per call (the full model: side-wall
stiffness for the belt and the hub, belt wavenumbers, free-belt waves,
acoustics); warm = a repeated ``get`` on the same tyre and grid, plus the
component-wise multiplication by a displacement spectrum.

A/B: the same cold call with the landed side-wall path (:mod:`helpers.sidewall_reference`
substituted for ``belt.foundation.sidewall_pair``), alternating with the new one round by round, so that the
load of a shared machine hits both; the ratio is the median of the per-round ratios, and the
largest relative difference of every component is printed.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import fields
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))     # the test helpers: the reference

from helpers import sidewall_reference  # noqa: E402
from tyre_wave_ros.model import load_tyre_yaml  # noqa: E402
from tyre_wave_ros.model.belt import belt_foundation, foundation  # noqa: E402
from tyre_wave_ros.model.evaluation import HubForceCache  # noqa: E402
from tyre_wave_ros.model.hubforce import HubForceTransfer, hub_force_spectrum, hub_force_transfer  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def _time(fn, repeat: int) -> list[float]:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def _landed_transfer(tyre, f) -> HubForceTransfer:
    """Return the hub-force transfer with the landed side-wall path (roots per call, LAPACK per length)."""
    new = foundation.sidewall_pair
    foundation.sidewall_pair = sidewall_reference.sidewall_pair_reference
    try:
        return hub_force_transfer(tyre, f)
    finally:
        foundation.sidewall_pair = new


def ab_exact(tyre, n: int, rounds: int) -> None:
    """Print the cold exact transfer at ``n`` frequencies in 0-3 kHz, new and landed side-wall alternating."""
    f = np.linspace(0.0, 3000.0, n)
    new, old = hub_force_transfer(tyre, f), _landed_transfer(tyre, f)
    t_new, t_old, ratio, cpu_new, cpu_old = [], [], [], [], []
    for _ in range(rounds):
        c0, t0 = time.process_time(), time.perf_counter()
        hub_force_transfer(tyre, f)
        c1, t1 = time.process_time(), time.perf_counter()
        _landed_transfer(tyre, f)
        c2, t2 = time.process_time(), time.perf_counter()
        t_new.append(t1 - t0)
        t_old.append(t2 - t1)
        ratio.append((t2 - t1) / (t1 - t0))
        cpu_new.append(c1 - c0)
        cpu_old.append(c2 - c1)
    diff = max(float(np.max(np.abs(getattr(new, fl.name) - getattr(old, fl.name))
                            / np.maximum(np.abs(getattr(old, fl.name)), 1e-300)))
               for fl in fields(HubForceTransfer) if fl.name != 'frequency_hz')
    med_new, med_old = statistics.median(t_new), statistics.median(t_old)
    print(f'cold exact transfer, {n} frequencies 0-3 kHz, {rounds} rounds alternating new / landed side-wall:')
    print(f'  new    median {med_new * 1e3:8.2f} ms  min {min(t_new) * 1e3:8.2f} ms  = {med_new / n * 1e6:.2f} us per '
          f'frequency (target <= 25 ms on a quiet machine: {"ok" if med_new <= 0.025 else "MISSED"})')
    print(f'  landed median {med_old * 1e3:8.2f} ms  min {min(t_old) * 1e3:8.2f} ms  = {med_old / n * 1e6:.2f} us per '
          'frequency')
    print(f'  speed-up (median of per-round ratios) {statistics.median(ratio):.2f} x (target >= 2); '
          f'largest relative difference of any component {diff:.1e}')
    print(f'  process CPU time: new median {statistics.median(cpu_new) * 1e3:.2f} ms, landed '
          f'{statistics.median(cpu_old) * 1e3:.2f} ms (less sensitive to other jobs on a shared machine)')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--config', default=str(REPO / 'config' / 'default_tyre.yaml'))
    parser.add_argument('--repeat', type=int, default=7)
    parser.add_argument('--n', type=int, default=2048)
    parser.add_argument('--rounds', type=int, default=15)
    args = parser.parse_args()
    tyre = load_tyre_yaml(args.config)
    ab_exact(tyre, 1024, args.rounds)
    f = np.linspace(0.0, 2000.0, args.n)
    x = np.full(args.n, 1e-4 + 0j)
    HubForceCache().get(tyre, f)                       # import and first-call overheads out of the way

    cold = _time(lambda: HubForceCache().get(tyre, f), args.repeat)
    cache = HubForceCache()
    cache.get(tyre, f)
    warm = _time(lambda: cache.get(tyre, f), args.repeat * 100)
    warm_spec = _time(lambda: hub_force_spectrum(cache.get(tyre, f), x), args.repeat * 100)
    print(f'hub-force transfer, all components, {args.n} frequencies (0-2000 Hz), tyre {args.config}')
    cases = (('cold', cold, 0.100), ('warm get', warm, 0.001), ('warm get + spectrum', warm_spec, 0.001))
    for name, t, target in cases:
        med = statistics.median(t)
        print(f'  {name:22s} median {med * 1e3:9.3f} ms  min {min(t) * 1e3:9.3f} ms  max {max(t) * 1e3:9.3f} ms '
              f' (n={len(t)}, target <= {target * 1e3:g} ms: {"ok" if med <= target else "MISSED"})')
    # Breakdown of the cold time: the side-wall stiffness (colleague's modules, called by belt_foundation)
    # against the rest (belt waves, integrals, acoustics).
    found = _time(lambda: belt_foundation(tyre, f), args.repeat)
    print(f'  of which side-wall stiffness + belt wavenumber (belt_foundation): median '
          f'{statistics.median(found) * 1e3:.3f} ms')
    for model in ('belt_wavenumber', 'plain'):
        other = tyre.replace(coupling__belt_sidewall_stiffness=model, coupling__hub_sidewall_stiffness=model)
        t = _time(lambda other=other: HubForceCache().get(other, f), args.repeat)
        print(f'  cold with coupling.*_sidewall_stiffness = {model!r}: median {statistics.median(t) * 1e3:.3f} ms')


if __name__ == '__main__':
    from tyre_wave_ros.process import allocator

    allocator.keep_freed_memory()     # as the node and the CLI do (TYRE_WAVE_KEEP_FREED_MEMORY=0: glibc's default)
    print(allocator.describe())
    main()
