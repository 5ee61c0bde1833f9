"""Speed-up of ``tyre-wave campaign`` with 1 against 2 Dask workers (16 example bags), and the serial baseline.

Not a test: run ``.venv/bin/python bench/bench_campaign.py [--bags 16] [--messages 100] [--plots]``
(``make bench`` runs it).  In one run, on the same bags (example bags, 1024 bins):

0. serial: ``validate_bag`` on each bag in this process, one after the other (no Dask);
1. campaign on a LocalCluster of 1 worker process;
2. campaign on a LocalCluster of 2 worker processes.

Each campaign is timed twice: wall time of ``run_campaign`` (cluster start and
shut-down included) and the task phase alone (from the first submitted task to
the last result, as the progress bar sees it).  The speed-up is the ratio of
task phases, 1 worker / 2 workers; the ideal on 2 cores is 2.  The mean time of
one bag inside its task, 2 workers against 1, says whether the workers had a
core each (ratio 1) or competed for the CPUs (towards 2).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from tyre_wave_ros.bag.example import ExampleSettings, write_example_bag
from tyre_wave_ros.bag.validate import validate_bag
from tyre_wave_ros.campaign import bags as campaign_module
from tyre_wave_ros.campaign.bags import BagJob, run_campaign
from tyre_wave_ros.model.parameters import default_tyre


def _timed_tasks() -> dict[str, float]:
    """Wrap the task phase of the campaign module to time it (first submit to last result)."""
    timing: dict[str, float] = {}
    original = campaign_module._run_tasks

    def run_tasks(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            timing['tasks_s'] = time.perf_counter() - t0

    campaign_module._run_tasks = run_tasks
    return timing


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--bags', type=int, default=16, help='example bags (default: 16)')
    parser.add_argument('--messages', type=int, default=100, help='spectra per bag, 1024 bins (default: 100)')
    parser.add_argument('--plots', action='store_true', help='with the per-bag PNG plots (default: without)')
    parser.add_argument('--dir', default=None,
                        help='folder for the bags and outputs (default: the system temp folder; /dev/shm keeps the '
                             'disk out)')
    args = parser.parse_args()
    tyre = default_tyre()
    timing = _timed_tasks()
    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        root = Path(tmp)
        t0 = time.perf_counter()
        bags = [write_example_bag(root / 'bags' / f'run{i:02d}', tyre, 'sqlite3',
                                  ExampleSettings(messages=args.messages, bins=1024, seed=100 + i))
                for i in range(args.bags)]
        spectra = args.bags * args.messages
        print(f'{args.bags} example bags of {args.messages} spectra (1024 bins) written in '
              f'{time.perf_counter() - t0:.1f} s; {os.cpu_count()} CPUs, load average '
              + ' '.join(f'{x:.1f}' for x in os.getloadavg()))
        t0 = time.perf_counter()
        for bag in bags:
            validate_bag(bag, tyre, root / 'serial' / bag.name, progress=False, plots=args.plots, warn=lambda _: None)
        serial = time.perf_counter() - t0
        print(f'0 serial validate_bag        {serial:7.2f} s  {spectra / serial:7.0f} spectra/s')
        tasks: dict[int, float] = {}
        per_bag: dict[int, float] = {}
        for workers in (1, 2):
            out = root / f'campaign_{workers}'
            jobs = [BagJob(str(b), b.name, str(out), tyre, plots=args.plots) for b in bags]
            t0 = time.perf_counter()
            result = run_campaign(jobs, out, workers=workers, report_plots=False, dashboard_address=None,
                                  echo=lambda _: None)
            wall = time.perf_counter() - t0
            assert not result.failed, result.failed
            tasks[workers] = timing['tasks_s']
            per_bag[workers] = sum(r['seconds'] for r in result.rows) / len(result.rows)
            print(f'{workers} campaign, {workers} worker(s)   {wall:7.2f} s wall, {tasks[workers]:6.2f} s tasks  '
                  f'{spectra / tasks[workers]:7.0f} spectra/s (tasks), {per_bag[workers]:.3f} s per bag in its task')
        print(f'speed-up 2 workers / 1 worker (task phase): {tasks[1] / tasks[2]:.2f}x (ideal 2 on 2 cores); '
              f'1 worker / serial: {serial / tasks[1]:.2f}x')
        # A bag that takes longer in its task with 2 workers than with 1 shares a core: the CPUs, not Dask, limit.
        print(f'time of one bag in its task, 2 workers / 1 worker: {per_bag[2] / per_bag[1]:.2f}x '
              '(1.0 = each worker had a core of its own; 2.0 = both shared one)')
        print('load average after: ' + ' '.join(f'{x:.1f}' for x in os.getloadavg()))


if __name__ == '__main__':
    main()
