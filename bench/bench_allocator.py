"""Benchmark (not a test): the model's hot calls with glibc's default ``malloc`` against freed memory kept.

:func:`tyre_wave_ros.process.allocator.keep_freed_memory` raises glibc's mmap and trim
thresholds so that the large numpy temporaries of one call are reused by the
next instead of being given back to the kernel and faulted in again.  This
measures what that buys, with an honest baseline: each round runs two fresh
child processes of this script, one with ``TYRE_WAVE_KEEP_FREED_MEMORY=0``
(glibc exactly as it starts: dynamic thresholds) and one with the memory kept,
in alternating order, and the ratio is the median of the per-round ratios.
Each child times, after a warm-up call:

* ``sidewall_4096``: the four side-wall stiffnesses at 4096 log-spaced frequencies (paper Table 1 tyre);
* ``exact_transfer_1024``: the cold exact hub-force transfer at 1024 frequencies in 0-3 kHz (default tyre);
* ``surrogate_build``: one build of the default tyre's surrogate (one BLAS thread), no warm-up;
* ``surrogate_transfer_1024``: the surrogate's hub-force transfer at 1024 new random frequencies;
* ``surrogate_one_1024``: one surrogate quantity (side-wall vertical input) at 1024 new random frequencies;

in that order (the first two before any surrogate exists, as in ``tyre-wave stiffness --method exact``
or this folder's side-wall benchmark; glibc's dynamic thresholds grow with the largest block freed so
far, so the surrogate build's large arrays change what the default does afterwards), and reports its
minor page faults per call (``getrusage``) and its peak RSS.

Usage: ``python bench/bench_allocator.py [--rounds 5]``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

CASES = ('sidewall_4096', 'exact_transfer_1024', 'surrogate_build', 'surrogate_transfer_1024', 'surrogate_one_1024')


def child() -> None:
    from tyre_wave_ros.process import allocator

    state = allocator.keep_freed_memory()
    import numpy as np

    from tyre_wave_ros.model import load_tyre_yaml
    from tyre_wave_ros.model.hubforce import hub_force_transfer
    from tyre_wave_ros.model.sidewall import sidewall_stiffness_matrices
    from tyre_wave_ros.model.surrogate import build_surrogate, single_blas_thread

    table1 = load_tyre_yaml(REPO / 'config' / 'paper_table1_sidewall.yaml')
    default = load_tyre_yaml(REPO / 'config' / 'default_tyre.yaml')
    f_log = np.geomspace(0.1, 1e4, 4096)
    f_lin = np.linspace(0.0, 3000.0, 1024)
    rng = np.random.default_rng(1)
    surrogate = None

    def build() -> None:
        nonlocal surrogate
        with single_blas_thread():
            surrogate = build_surrogate(default)

    cases = {
        'sidewall_4096': (8, lambda: sidewall_stiffness_matrices(table1.sidewall, f_log)),
        'exact_transfer_1024': (6, lambda: hub_force_transfer(default, f_lin)),
        'surrogate_build': (1, build),
        'surrogate_transfer_1024': (60, lambda: surrogate.hub_force_transfer(rng.uniform(0.0, 3000.0, 1024))),
        'surrogate_one_1024': (200, lambda: surrogate.try_evaluate('sidewall_vertical_input',
                                                                   rng.uniform(0.0, 3000.0, 1024))),
    }
    out: dict[str, object] = {'state': state}
    for name, (calls, fn) in cases.items():
        if name != 'surrogate_build':
            fn()
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        seconds = (time.perf_counter() - t0) / calls
        faults = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / calls
        out[name] = {'ms': seconds * 1e3, 'faults': faults}
    out['peak_rss_mb'] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(json.dumps(out))


def run_child(keep: bool) -> dict:
    env = dict(os.environ, TYRE_WAVE_KEEP_FREED_MEMORY='1' if keep else '0', OPENBLAS_NUM_THREADS='1')
    done = subprocess.run([sys.executable, __file__, '--child'], env=env, capture_output=True, text=True,
                          check=True, cwd=REPO)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rounds', type=int, default=5, help='pairs of child processes (default 5)')
    parser.add_argument('--child', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child()
        return
    results: dict[bool, list[dict]] = {False: [], True: []}
    for r in range(args.rounds):
        for keep in ((False, True) if r % 2 == 0 else (True, False)):
            results[keep].append(run_child(keep))
    print(f'{args.rounds} rounds, each a fresh process with glibc default malloc and one with freed memory kept '
          f'(states: {results[False][0]["state"]!r}, {results[True][0]["state"]!r})')
    print(f'{"call":26s} {"default ms":>11s} {"faults":>7s} {"kept ms":>9s} {"faults":>7s} {"kept/default":>13s}')
    for name in CASES:
        base = [r[name]['ms'] for r in results[False]]
        kept = [r[name]['ms'] for r in results[True]]
        ratio = statistics.median(k / b for k, b in zip(kept, base, strict=True))
        faults = {keep: statistics.median(r[name]['faults'] for r in results[keep]) for keep in (False, True)}
        print(f'{name:26s} {statistics.median(base):11.3f} {faults[False]:7.0f} '
              f'{statistics.median(kept):9.3f} {faults[True]:7.0f} {ratio:13.2f}')
    print(f'peak RSS: default {statistics.median(r["peak_rss_mb"] for r in results[False]):.0f} MB, '
          f'kept {statistics.median(r["peak_rss_mb"] for r in results[True]):.0f} MB')


if __name__ == '__main__':
    main()
