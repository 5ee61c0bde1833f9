"""Benchmark (not a test): ``tyre-wave validate`` with the predictions left in the page cache or dropped behind.

Every validate writes a predictions bag as large as its input's displacement
topic (106 kB per 1024-bin spectrum).  :mod:`tyre_wave_ros.bag.drop_behind`
writes it back and drops it from the page cache behind the writer (32 MiB
window); ``TYRE_WAVE_DROP_BEHIND=0`` leaves every page cached, as the kernel
does by default.  Each run below is a fresh process (``validate_bag`` of one
MCAP bag, no plots), alternately with and without the advice, in two
scenarios:

* ``kept``: ``--runs`` validates one after another, each into its own output
  folder, all kept until the series ends (as a user keeps the results of a
  campaign of runs); then they are deleted, and the other mode's series runs;
* ``deleted``: each output deleted right after its run, as
  ``bench_validate.py`` does (its writes never reach the disk without the
  advice: the kernel writes dirty pages back only after 30 s).

Printed: spectra/s of every run, the median per mode and scenario, the ratio
of the medians (dropped / kept in cache), and the megabytes of the outputs
still cached at the end of a ``kept`` series (``mincore``).  With
``--long N`` a bag of N spectra (default 20 000: 2.5 GB in, 2.1 GB out) is
validated once per mode, alternating, ``--pairs`` times.

Usage: ``python bench/bench_drop_behind.py [--messages 3000] [--runs 4] [--pairs 2] [--long N] [--dir D]``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

CHILD = r'''
import sys, time
from pathlib import Path
from tyre_wave_ros.process.allocator import keep_freed_memory
keep_freed_memory()
from tyre_wave_ros.bag.validate import validate_bag
from tyre_wave_ros.model.parameters import default_tyre
bag, out, n = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3])
t0 = time.perf_counter()
validate_bag(bag, default_tyre(), out, plots=False, warn=print)
print(n / (time.perf_counter() - t0))
'''


def resident_mb(folder: Path) -> float:
    """Megabytes of the ``.mcap`` files under ``folder`` in the page cache (:func:`.drop_behind.cached_bytes`)."""
    from tyre_wave_ros.bag.drop_behind import cached_bytes

    return sum(cached_bytes(path) for path in folder.rglob('*.mcap')) / 2**20


def run(bag: Path, out: Path, n: int, drop: bool) -> float:
    env = dict(os.environ, TYRE_WAVE_DROP_BEHIND='1' if drop else '0')
    done = subprocess.run([sys.executable, '-c', CHILD, str(bag), str(out), str(n)], env=env, cwd=REPO,
                          capture_output=True, text=True, check=True, timeout=1800)
    return float(done.stdout.strip().splitlines()[-1])


def label(drop: bool) -> str:
    return 'dropped behind' if drop else 'left in cache '


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--messages', type=int, default=3000, help='spectra of the bag (default 3000: 320 MB out)')
    parser.add_argument('--runs', type=int, default=4, help='validates per series (default 4)')
    parser.add_argument('--pairs', type=int, default=2, help='series per mode, alternating (default 2)')
    parser.add_argument('--long', type=int, default=0, metavar='N',
                        help='also validate one bag of N spectra per mode and pair (e.g. 20000; default: skip)')
    parser.add_argument('--dir', default=None, help='folder for the bags (default: the system temporary folder)')
    args = parser.parse_args()
    from tyre_wave_ros.bag.example import ExampleSettings, write_example_bag
    from tyre_wave_ros.model.parameters import default_tyre

    with tempfile.TemporaryDirectory(dir=args.dir, prefix='bench_drop_behind_') as tmp:
        root = Path(tmp)
        bag = write_example_bag(root / 'bag', default_tyre(), 'mcap',
                                ExampleSettings(messages=args.messages, bins=1024))
        print(f'bag of {args.messages} spectra (1024 bins) in {root}; each run a fresh process')
        rates: dict[tuple[str, bool], list[float]] = {}
        cached: dict[bool, list[float]] = {True: [], False: []}
        for pair in range(args.pairs):
            for drop in ((True, False) if pair % 2 == 0 else (False, True)):
                series = root / f'kept_{pair}_{int(drop)}'
                values = [run(bag, series / f'out_{i}', args.messages, drop) for i in range(args.runs)]
                cached[drop].append(resident_mb(series))
                shutil.rmtree(series)
                rates.setdefault(('kept', drop), []).extend(values)
                print(f'kept    {label(drop)}: ' + ' '.join(f'{v:6.0f}' for v in values)
                      + f'  spectra/s; outputs cached at the end {cached[drop][-1]:.0f} MB')
            for drop in ((True, False) if pair % 2 == 0 else (False, True)):
                values = []
                for i in range(args.runs):
                    out = root / f'deleted_{pair}_{int(drop)}_{i}'
                    values.append(run(bag, out, args.messages, drop))
                    shutil.rmtree(out)
                rates.setdefault(('deleted', drop), []).extend(values)
                print(f'deleted {label(drop)}: ' + ' '.join(f'{v:6.0f}' for v in values) + '  spectra/s')
        if args.long:
            shutil.rmtree(root / 'bag')
            long_bag = write_example_bag(root / 'long', default_tyre(), 'mcap',
                                         ExampleSettings(messages=args.long, bins=1024))
            for pair in range(args.pairs):
                for drop in ((True, False) if pair % 2 == 0 else (False, True)):
                    out = root / f'long_{pair}_{int(drop)}'
                    value = run(long_bag, out, args.long, drop)
                    mb = resident_mb(out)
                    shutil.rmtree(out)
                    rates.setdefault((f'long {args.long}', drop), []).append(value)
                    print(f'long {args.long} {label(drop)}: {value:6.0f} spectra/s; output cached at the end '
                          f'{mb:.0f} MB')
        print(f'{"scenario":14s} {"dropped behind":>15s} {"left in cache":>14s} {"ratio":>6s}  (median spectra/s)')
        for scenario in dict.fromkeys(s for s, _ in rates):
            on, off = statistics.median(rates[(scenario, True)]), statistics.median(rates[(scenario, False)])
            print(f'{scenario:14s} {on:15.0f} {off:14.0f} {on / off:6.2f}')


if __name__ == '__main__':
    main()
