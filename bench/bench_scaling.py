"""``tyre-wave validate`` at 1k, 10k and 30k spectra against its floor at the same size: time and memory.

Not a test: run ``.venv/bin/python bench/bench_scaling.py [--sizes 1000 10000 30000] [--pairs 5]``
(``make bench`` runs it with ``--sizes 1000 3000 --pairs 5``).  For each size,
an example MCAP bag of that many 1024-bin spectra is written, then
``tyre-wave validate BAG --out DIR --no-plots`` and the floor
(``bench/validate_floor.py``: rosbags reads, deserialises and writes the same
number of same-size HubForceSpectrum messages, no model) run as fresh
processes, alternating (``bench/ratio.py``; each output deleted after its run).
Each child also reports, when it ends, its anonymous memory and its peak RSS
(``/proc/self/status``: ``RssAnon`` and ``VmHWM``).  The anonymous part leaves
out the memory-mapped bag, whose pages count in the RSS once read; the CLI
keeps freed memory (``process/allocator.py``), so at the end it is close to
its peak.

Printed per size: validate / floor (time, median of the per-pair ratios), and
the memory of both; then time per spectrum and anonymous memory across the
sizes: linear time is a constant time per spectrum, flat memory an anonymous
peak that does not grow with the bag.  The bags of 30 000 spectra are 4 GB
(input) and 3 GB (output) on disk: ``--dir`` picks the folder.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ratio import Comparison, add_ratio_arguments, write_json

from tyre_wave_ros.bag.example import ExampleSettings, write_example_bag
from tyre_wave_ros.model.parameters import default_tyre

REPO = Path(__file__).resolve().parents[1]
FLOOR = REPO / 'bench' / 'validate_floor.py'

#: Run a script or module as __main__, then print the peak anonymous memory and peak RSS of this process (kB).
WRAPPER = r'''
import atexit, runpy, sys
def memory():
    fields = dict(line.split(':', 1) for line in open('/proc/self/status'))
    print('memory-kb', fields['RssAnon'].split()[0], fields['VmHWM'].split()[0], file=sys.stderr)
atexit.register(memory)
kind, target, *sys.argv[1:] = sys.argv[1:]
sys.argv[0] = target
runpy.run_module(target, run_name='__main__') if kind == 'module' else runpy.run_path(target, run_name='__main__')
'''


def _run(command: list[str], memory: list[tuple[float, float]]) -> None:
    proc = subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                          cwd=REPO)
    line = [ln for ln in proc.stderr.splitlines() if ln.startswith('memory-kb')][-1]
    anon_kb, hwm_kb = (float(v) for v in line.split()[1:])
    memory.append((anon_kb / 1024, hwm_kb / 1024))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--sizes', type=int, nargs='+', default=[1000, 10000, 30000],
                        help='spectra per bag (default: 1000 10000 30000)')
    parser.add_argument('--dir', default=None, help='folder for the bags (default: the system temp folder)')
    add_ratio_arguments(parser, pairs=5)
    args = parser.parse_args()
    tyre = default_tyre()
    comparisons = []
    summary = []
    print(f'{os.cpu_count()} CPUs, load average ' + ' '.join(f'{x:.1f}' for x in os.getloadavg()), flush=True)
    for n in args.sizes:
        with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
            bag = write_example_bag(Path(tmp) / f'bag{n}', tyre, 'mcap', ExampleSettings(messages=n, bins=1024))
            out = Path(tmp) / 'out'
            validate = [sys.executable, '-c', WRAPPER, 'module', 'tyre_wave_ros.cli', 'validate', str(bag),
                        '--out', str(out), '--no-plots', '--no-progress']
            floor = [sys.executable, '-c', WRAPPER, 'path', str(FLOOR), str(bag), str(out)]
            memory: dict[str, list[tuple[float, float]]] = {'validate': [], 'floor': []}
            times: dict[str, list[float]] = {'validate': [], 'floor': []}
            for k in range(args.pairs + 1):      # pair 0: warm-up, not timed
                for name, command in (('validate', validate), ('floor', floor)):
                    shutil.rmtree(out, ignore_errors=True)
                    t0 = time.perf_counter()
                    _run(command, memory[name])
                    if k:
                        times[name].append(time.perf_counter() - t0)
            shutil.rmtree(out, ignore_errors=True)
        c = Comparison(f'validate at {n} spectra, no plots', 'validate', 'floor', tuple(times['validate']),
                       tuple(times['floor']))
        comparisons.append(c)
        anon = {k: max(a for a, _ in v) for k, v in memory.items()}
        hwm = {k: max(h for _, h in v) for k, v in memory.items()}
        print(c.line(), flush=True)
        print(f'  memory at {n} spectra: validate anonymous {anon["validate"]:.0f} MB, peak RSS '
              f'{hwm["validate"]:.0f} MB; floor anonymous {anon["floor"]:.0f} MB, peak RSS {hwm["floor"]:.0f} MB',
              flush=True)
        summary.append((n, c.subject_span_s[1] / n, c.floor_span_s[1] / n, anon['validate'], hwm['validate']))
    print('size: validate ms per spectrum (median), floor ms per spectrum, validate anonymous MB, peak RSS MB')
    for n, per, floor_per, anon_mb, hwm_mb in summary:
        print(f'  {n:6d}: {per * 1e3:.3f} ms, {floor_per * 1e3:.3f} ms, {anon_mb:.0f} MB, {hwm_mb:.0f} MB')
    write_json(comparisons, args.json)


if __name__ == '__main__':
    main()
