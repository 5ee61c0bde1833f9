"""Continuity of every transfer function on a 0.05 Hz sweep of 0.5 Hz - 3 kHz (not a test).

The full sweep (60 000 frequencies x 4 tyres, about 6 s per tyre here) is too slow for the test suite,
which sweeps the k_x rule itself at 0.05 Hz and the transfers on fine local grids
(test/model/test_belt_continuity.py). This script applies the same jump criterion to the whole sweep: the
third difference beyond twice that of the neighbours four points away, relative to the local modulus
(limit 1e-4).

Usage: ``.venv/bin/python bench/bench_continuity.py``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / 'test' / 'model'))

from test_belt_continuity import HUB, MOBILITY, TYRES, jump_excess  # noqa: E402

from tyre_wave_ros.model import belt as bm  # noqa: E402
from tyre_wave_ros.model import hubforce as hf  # noqa: E402


def main() -> int:
    f = np.arange(0.5, 3000.0, 0.05)
    worst_all = 0.0
    for name, tyre in TYRES.items():
        t0 = time.perf_counter()
        hub = hf.hub_force_transfer(tyre, f)
        mob = bm.belt_line_mobilities(tyre, f)
        series = {q: getattr(hub, q) for q in HUB} | {q: getattr(mob, q) for q in MOBILITY}
        rows = {q: jump_excess(v) for q, v in series.items()}
        q, (excess, i) = max(rows.items(), key=lambda kv: kv[1][0])
        worst_all = max(worst_all, excess)
        print(f'{name:16s} {time.perf_counter() - t0:5.1f} s  worst {q}: {excess:.2g} at {f[i]:.2f} Hz', flush=True)
    print(f'largest jump excess over all tyres and quantities: {worst_all:.2g} (limit 1e-4)')
    return 0 if worst_all <= 1e-4 else 1


if __name__ == '__main__':
    raise SystemExit(main())
