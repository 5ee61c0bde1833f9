"""``tyre-wave campaign`` on 1 and 2 local Dask workers against an in-process loop of the same validations.

Not a test: run ``.venv/bin/python bench/bench_campaign.py [--bags 16] [--messages 300] [--pairs 7]``
(``make bench`` runs it).  On ``--bags`` example bags of ``--messages``
spectra (1024 bins, MCAP), three commands run as fresh processes, in rotating
order round after round (one untimed warm-up round first), each writing into
an emptied output folder:

* ``loop``: a Python process that calls
  :func:`~tyre_wave_ros.bag.validate.validate_bag` on each bag in turn (the
  same validations, plots included, without Dask; the floor of a campaign on
  one core);
* ``campaign -w1``: ``tyre-wave campaign BAGS --workers 1 --out DIR``;
* ``campaign -w2``: the same with ``--workers 2``;
* ``loop x2``: two ``loop`` processes at once, each on half of the bags (every
  other one): what two cores give these validations here without Dask.

Printed (``bench/ratio.py``): ``campaign -w1`` / ``loop`` (target <= 1.2: a
campaign on one worker costs little more than the loop), ``campaign -w1`` /
``campaign -w2``, the speed-up of a second worker (target >= 1.7 on 2 cores;
ideal 2), ``loop`` / ``loop x2``, the same speed-up of two plain processes (the
ceiling of the campaign's on this machine: two processes on two cores share
caches, memory and the machine's other jobs), and ``campaign -w2`` / ``loop x2``,
what Dask and the campaign add on two cores.  ``--no-plots`` leaves the plots
out of all four.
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
TYRE_WAVE = [sys.executable, '-m', 'tyre_wave_ros.cli']

LOOP = r'''
import sys
from pathlib import Path
from tyre_wave_ros.process.allocator import keep_freed_memory
keep_freed_memory()                       # as the CLI does
from tyre_wave_ros.bag.validate import validate_bag
from tyre_wave_ros.model.evaluation import HubForceCache
from tyre_wave_ros.model.parameters import default_tyre
out, plots, bags = Path(sys.argv[1]), sys.argv[2] == '1', sys.argv[3:]
tyre, cache = default_tyre(), HubForceCache(maxsize=8)
for bag in bags:
    validate_bag(bag, tyre, out / Path(bag).name, plots=plots, cache=cache, warn=lambda _: None)
'''


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--bags', type=int, default=16, help='example bags (default: 16)')
    parser.add_argument('--messages', type=int, default=300, help='spectra per bag, 1024 bins (default: 300)')
    parser.add_argument('--no-plots', action='store_true', help='without the PNG plots (default: with)')
    parser.add_argument('--dir', default=None, help='folder for the bags and outputs (default: the system temp folder)')
    add_ratio_arguments(parser, pairs=5)
    args = parser.parse_args()
    if args.pairs < 5:
        parser.error(f'--pairs {args.pairs}: at least 5')
    tyre = default_tyre()
    plots = [] if not args.no_plots else ['--no-plots']
    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        root = Path(tmp)
        bags = [write_example_bag(root / 'bags' / f'run{i:02d}', tyre, 'mcap',
                                  ExampleSettings(messages=args.messages, bins=1024, seed=100 + i))
                for i in range(args.bags)]
        out = root / 'out'
        loop = [sys.executable, '-c', LOOP, str(out), '0' if args.no_plots else '1']
        commands = {                                # each: the processes started together, timed until all end
            'loop': [[*loop, *map(str, bags)]],
            'campaign -w1': [[*TYRE_WAVE, 'campaign', *map(str, bags), '--workers', '1', '--out', str(out),
                              '--no-progress', *plots]],
            'campaign -w2': [[*TYRE_WAVE, 'campaign', *map(str, bags), '--workers', '2', '--out', str(out),
                              '--no-progress', *plots]],
            'loop x2': [[*loop, *map(str, bags[0::2])], [*loop, *map(str, bags[1::2])]],
        }
        times: dict[str, list[float]] = {name: [] for name in commands}
        names = list(commands)
        print(f'{args.bags} example bags of {args.messages} spectra (1024 bins, mcap), plots '
              f'{"off" if args.no_plots else "on"}; {os.cpu_count()} CPUs, load average '
              + ' '.join(f'{x:.1f}' for x in os.getloadavg()), flush=True)
        for k in range(args.pairs + 1):             # round 0: warm-up, not timed
            order = names[k % len(names):] + names[:k % len(names)]
            for name in order:
                shutil.rmtree(out, ignore_errors=True)
                t0 = time.perf_counter()
                _run_together(commands[name])
                if k:
                    times[name].append(time.perf_counter() - t0)
        shutil.rmtree(out, ignore_errors=True)
    one = Comparison('campaign, 1 worker against the loop', 'campaign -w1', 'loop', tuple(times['campaign -w1']),
                     tuple(times['loop']))
    two = Comparison('campaign, speed-up of 2 workers', 'campaign -w1', 'campaign -w2',
                     tuple(times['campaign -w1']), tuple(times['campaign -w2']))
    plain = Comparison('two plain processes, speed-up (the ceiling of the campaign\'s here)', 'loop', 'loop x2',
                       tuple(times['loop']), tuple(times['loop x2']))
    dask = Comparison('campaign, 2 workers against two plain processes', 'campaign -w2', 'loop x2',
                      tuple(times['campaign -w2']), tuple(times['loop x2']))
    print(one.line() + ' (target <= 1.2x)')
    print(two.line() + ' (the speed-up: target >= 1.7x, ideal 2 on 2 cores)')
    print(plain.line())
    print(dask.line())
    print('load average after: ' + ' '.join(f'{x:.1f}' for x in os.getloadavg()))
    write_json([one, two, plain, dask], args.json)


def _run_together(argvs: list[list[str]]) -> None:
    """Start the processes of ``argvs`` at once (from the repository root, output discarded); wait for all."""
    processes = [subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=REPO)
                 for argv in argvs]
    for argv, code in [(argv, p.wait()) for argv, p in zip(argvs, processes, strict=True)]:
        if code:
            raise subprocess.CalledProcessError(code, argv)


if __name__ == '__main__':
    main()
