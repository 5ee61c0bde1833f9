"""Benchmark (not a test): hub-force transfer, all components, 2048 frequencies, cold and warm cache.

Targets (brief): cold <= 100 ms, warm <= 1 ms.  Run:
``python bench/bench_hubforce.py [--config config/default_tyre.yaml] [--repeat 7]``.
Cold = a fresh :class:`HubForceCache` per call (the full model: side-wall
stiffness for the belt and the hub, belt wavenumbers, free-belt waves,
acoustics); warm = a repeated ``get`` on the same tyre and grid, plus the
component-wise multiplication by a displacement spectrum.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from tyre_wave_ros.model import load_tyre_yaml
from tyre_wave_ros.model.belt import belt_foundation
from tyre_wave_ros.model.hubforce import HubForceCache, hub_force_spectrum

REPO = Path(__file__).resolve().parents[1]


def _time(fn, repeat: int) -> list[float]:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--config', default=str(REPO / 'config' / 'default_tyre.yaml'))
    parser.add_argument('--repeat', type=int, default=7)
    parser.add_argument('--n', type=int, default=2048)
    args = parser.parse_args()
    tyre = load_tyre_yaml(args.config)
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
    main()
