"""How fast this machine runs right now: one line to print beside a benchmark.

The project's VM changes speed by up to 2x within an hour (other guests on its host): the same
code measured 43 and 102 ms apart by hours. The issues' absolute targets are "on a quiet
machine", so each benchmark with such a target prints this line before and after its series:

* ``python``: a pure-Python loop, ns per iteration (the interpreter's speed: rclpy's executor,
  per-message work);
* ``numpy``: one ``np.multiply`` of two 1024-element complex arrays into a third, us per call
  (numpy's per-call overhead plus a small, cached computation: the surrogate, the side-wall);
* ``copy``: copying 64 MB, GB/s (memory bandwidth: reading and writing bags).

Each is the best of several repeats. The VM reports almost no steal time (0.2 % of its CPU time
since boot on 15 December), so these figures are the only record of its speed beside a result:
on 15 December 10:31-10:35 UTC (load below 1) eleven samples gave python 40-64 ns, numpy
1.08-1.83 us and copy 5.6-6.3 GB/s, changing within a minute. Run ``python bench/vm_speed.py
[--samples N]`` alone to sample the machine.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import numpy as np


def _best(fn, repeat: int) -> float:
    best = float('inf')
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def measure(repeat: int = 5) -> dict[str, float]:
    """Return ``{'python_ns', 'numpy_us', 'copy_gb_s'}``, each the best of ``repeat`` (about 0.3 s in all)."""
    loops = 200_000

    def python_loop() -> None:
        total = 0
        for i in range(loops):
            total += i * i

    rng = np.random.default_rng(0)
    a = rng.standard_normal(1024) + 1j * rng.standard_normal(1024)
    b = rng.standard_normal(1024) + 1j * rng.standard_normal(1024)
    c = np.empty_like(a)
    calls = 2000

    def numpy_calls() -> None:
        for _ in range(calls):
            np.multiply(a, b, out=c)

    src = np.ones(8 * 1024 * 1024)            # 64 MB
    dst = np.empty_like(src)
    np.copyto(dst, src)                        # touch the destination once (first-touch faults are not copying)

    def copy() -> None:
        np.copyto(dst, src)

    return {'python_ns': _best(python_loop, repeat) / loops * 1e9,
            'numpy_us': _best(numpy_calls, repeat) / calls * 1e6,
            'copy_gb_s': src.nbytes / _best(copy, repeat) / 1e9}


def line(label: str = 'VM speed', repeat: int = 5) -> str:
    """One line with the three figures (:func:`measure`)."""
    m = measure(repeat)
    return (f'{label}: python {m["python_ns"]:.1f} ns/iteration, numpy {m["numpy_us"]:.2f} us/call, '
            f'copy {m["copy_gb_s"]:.1f} GB/s (bench/vm_speed.py: lower, lower, higher = faster)')


def run(main: Callable[[], Any], keep_freed_memory: bool = True) -> Any:
    """Run a benchmark's ``main`` between two VM speed lines; return what it returns.

    With ``keep_freed_memory`` (benchmarks of the model in their own process) the process first keeps
    freed memory as the node and the CLI do (:mod:`tyre_wave_ros.process.allocator`; ``TYRE_WAVE_KEEP_FREED_MEMORY=0``
    measures glibc's default), and a ``malloc:`` line says so.  Benchmarks of a node in another process
    pass False: the node configures itself.
    """
    if keep_freed_memory:
        from tyre_wave_ros.process import allocator

        allocator.keep_freed_memory()
        print(allocator.describe())
    print(line('VM speed before'), flush=True)
    result = main()
    print(line('VM speed after'))
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeat', type=int, default=5, help='best of this many per figure (default 5)')
    parser.add_argument('--samples', type=int, default=1, help='lines to print, one after the other (default 1)')
    args = parser.parse_args()
    for _ in range(args.samples):
        print(line(repeat=args.repeat), flush=True)


if __name__ == '__main__':
    main()
