"""Repeat the measurements behind the absolute speed targets for a while, and count how often each is met.

Not a test, and not run by ``make bench`` (it runs for minutes). This project's VM changes speed by up
to 2x within minutes, so one run of a benchmark says little about an absolute target. This script
runs, round after round until ``--minutes`` have passed, each in a fresh process:

* ``bench_validate.py --messages M --runs 2 --dir DIR``: the best end-to-end MCAP rate (issue 13
  point 5: >= 8000 spectra/s), predict-only, and the per-bag cost;
* ``bench_node.py --service-only``: new and repeated 1024-grids over DDS (issue 11: new grid
  p50 <= 1 ms, p99 <= 5 ms, <= 2x the repeated grid);
* ``bench_sidewall.py``: the side-wall's median time per frequency (issue 11: <= 2 us) and the
  landed path's in the same run;

with a ``VM speed`` line (bench/vm_speed.py) at the start of each round. It prints one line a round
and, at the end, how many rounds met each target, both issue-11 targets together, and the side-wall
target among the rounds where the landed side-wall path ran at the VM's usual speed.

Usage: ``.venv/bin/python bench/target_sweep.py [--minutes 20] [--messages 3000] [--dir /dev/shm]``.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

import vm_speed  # bench/vm_speed.py (this script's folder is on sys.path)

HERE = Path(__file__).resolve().parent


def _run(args: list[str], timeout_s: float = 600.0) -> str:
    done = subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=timeout_s,
                          cwd=HERE.parent, check=False)
    return done.stdout + done.stderr


def _number(pattern: str, text: str) -> float | None:
    hit = re.search(pattern, text, re.MULTILINE)
    return float(hit.group(1)) if hit else None


def one_round(messages: int, folder: str) -> dict[str, float | None]:
    """Run the three benchmarks once; return the figures (None where a benchmark printed nothing)."""
    out: dict[str, float | None] = {}
    speed = vm_speed.measure()
    out.update(speed)
    text = _run([str(HERE / 'bench_validate.py'), '--messages', str(messages), '--runs', '2', '--dir', folder])
    out['e2e_best'] = _number(r'^4 end to end, mcap, no plots\s+(\d+)', text)
    out['predict_only_best'] = _number(r'^1 predict \+ compare \(predict-only\)\s+(\d+)', text)
    out['per_bag_ms'] = _number(r'^per-bag cost .*?median (\d+) ms', text)
    text = _run([str(HERE / 'bench_node.py'), '--service-only'])
    out['new_p50_ms'] = _number(r'^1024 frequencies, new grid \(issue 11\): p50 ([\d.]+) ms', text)
    out['new_p99_ms'] = _number(r'^1024 frequencies, new grid \(issue 11\): p50 [\d.]+ ms, p99 ([\d.]+) ms', text)
    out['new_ratio'] = _number(r'^1024 frequencies, new grid \(issue 11\): .*?, ([\d.]+) x the repeated', text)
    text = _run([str(HERE / 'bench_sidewall.py')])
    out['sidewall_us'] = _number(r'^new\s+: median\s+[\d.]+ ms =\s+([\d.]+) us per frequency', text)
    out['landed_us'] = _number(r'^landed\s+: median\s+[\d.]+ ms =\s+([\d.]+) us per frequency', text)
    return out


TARGETS = (
    ('validate end to end >= 8000 spectra/s', lambda r: r['e2e_best'] is not None and r['e2e_best'] >= 8000),
    ('service new grid p50 <= 1 ms, p99 <= 5 ms, <= 2x repeated',
     lambda r: None not in (r['new_p50_ms'], r['new_p99_ms'], r['new_ratio'])
     and r['new_p50_ms'] <= 1.0 and r['new_p99_ms'] <= 5.0 and r['new_ratio'] <= 2.0),
    ('side-wall <= 2 us per frequency', lambda r: r['sidewall_us'] is not None and r['sidewall_us'] <= 2.0),
)


#: The landed side-wall path's time per frequency at or below which a round counts as the VM at its usual speed
#: (3.0-3.8 us in most rounds on 15 December; 4.4-5.9 us in the slow minutes).
LANDED_USUAL_US = 3.8


def _cell(value: float | None, fmt: str) -> str:
    return '-' if value is None else format(value, fmt)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--minutes', type=float, default=20.0, help='keep starting rounds for this long (default 20)')
    parser.add_argument('--messages', type=int, default=3000, help='spectra of the validate bag (default 3000)')
    parser.add_argument('--dir', default='/dev/shm' if os.path.isdir('/dev/shm') else None,
                        help='folder of the validate bags (default /dev/shm where it exists)')
    args = parser.parse_args()
    folder = args.dir or str(Path(os.environ.get('TMPDIR', '/tmp')))
    print(f'{"round":>5} {"UTC":>8} {"py ns":>6} {"np us":>6} {"GB/s":>5} {"e2e/s":>6} {"pred/s":>6} '
          f'{"bag ms":>6} {"new p50":>7} {"p99":>5} {"ratio":>5} {"sw us":>6} {"landed":>6}', flush=True)
    rounds = []
    end = time.monotonic() + 60.0 * args.minutes
    while time.monotonic() < end or not rounds:
        r = one_round(args.messages, folder)
        rounds.append(r)
        print(f'{len(rounds):>5} {time.strftime("%H:%M:%S", time.gmtime()):>8} {r["python_ns"]:>6.1f} '
              f'{r["numpy_us"]:>6.2f} {r["copy_gb_s"]:>5.1f} {_cell(r["e2e_best"], ".0f"):>6} '
              f'{_cell(r["predict_only_best"], ".0f"):>6} {_cell(r["per_bag_ms"], ".0f"):>6} '
              f'{_cell(r["new_p50_ms"], ".2f"):>7} {_cell(r["new_p99_ms"], ".2f"):>5} '
              f'{_cell(r["new_ratio"], ".2f"):>5} '
              f'{_cell(r["sidewall_us"], ".2f"):>6} {_cell(r["landed_us"], ".2f"):>6}', flush=True)
    print(f'\n{len(rounds)} rounds; a target counts as met in a round when that round\'s figure meets it:')
    for name, met in TARGETS:
        print(f'  {name}: met in {sum(bool(met(r)) for r in rounds)} of {len(rounds)}')
    service, sidewall = TARGETS[1][1], TARGETS[2][1]
    print(f'  issue 11 (service and side-wall in the same round): met in '
          f'{sum(bool(service(r) and sidewall(r)) for r in rounds)} of {len(rounds)}')
    usual = [r for r in rounds if r['landed_us'] is not None and r['landed_us'] <= LANDED_USUAL_US]
    print(f'  side-wall in the {len(usual)} rounds whose landed path took <= {LANDED_USUAL_US} us (the VM at its '
          f'usual speed or faster): met in {sum(bool(sidewall(r)) for r in usual)}')
    for key, label in (('e2e_best', 'validate end to end, spectra/s'), ('new_p50_ms', 'service new grid p50, ms'),
                       ('sidewall_us', 'side-wall, us per frequency')):
        values = [r[key] for r in rounds if r[key] is not None]
        if values:
            print(f'  {label}: median {statistics.median(values):.4g}, range {min(values):.4g}-{max(values):.4g}')


if __name__ == '__main__':
    main()
