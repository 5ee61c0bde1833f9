"""Benchmark of the table and CSV output of ``tyre-wave stiffness`` (not a test): block formatting against floors.

``tyre_wave_ros.cli.model.format_values`` writes ``--frequencies`` rows
(default 262 144, ``stiffness --log-range 0.1 10000 262144``) of a complex
stiffness, log-uniform moduli 1e3-1e8 N/m with random phases, into memory, as
CSV and as the table.  Compared, alternating, ``--pairs`` pairs
(``bench/ratio.py``), CPU time of this process:

* **floor**: ``numpy.savetxt`` of the same five columns (frequency, real,
  imaginary, modulus, phase) with the same row format, columns computed
  beforehand: numpy's own way of writing the same numbers (one ``%`` per row);
* **landed**: the row loop it replaced (``helpers.format_values_reference``,
  one ``format`` per value), against the block formatter.

Every output is checked to be byte-identical to the landed one (savetxt's
lacks only the header line).
Usage: ``.venv/bin/python bench/bench_cli_output.py [--frequencies 262144] [--pairs 7] [--json FILE]``.
"""

from __future__ import annotations

import argparse
import io
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / 'test'))          # the test helpers: the landed row loop

from ratio import Comparison, add_ratio_arguments, compare, write_json  # noqa: E402

from helpers.format_values_reference import format_rows_reference  # noqa: E402
from tyre_wave_ros.cli.model import format_values  # noqa: E402

UNIT = 'N/m'
#: Row formats of the two outputs, as format_values writes them.
ROW_FORMATS = {'csv': '%.10g,%.10g,%.10g,%.10g,%.10g,' + UNIT, 'table': '%14.6g %14.6g %14.6g %14.6g %10.2f'}


def stiffness_like(count: int) -> tuple[np.ndarray, np.ndarray]:
    """Return ``count`` log-spaced frequencies 0.1 Hz-10 kHz and complex values of moduli 1e3-1e8 N/m."""
    rng = np.random.default_rng(256)
    f = np.geomspace(0.1, 1e4, count)
    values = 10.0 ** rng.uniform(3, 8, count) * np.exp(1j * rng.uniform(-np.pi, np.pi, count))
    return f, values


def block_output(f: np.ndarray, values: np.ndarray, fmt: str) -> str:
    out = io.StringIO()
    format_values(f, values, UNIT, fmt, out)
    return out.getvalue()


def landed_output(f: np.ndarray, values: np.ndarray, fmt: str) -> str:
    out = io.StringIO()
    format_rows_reference(f, values, UNIT, fmt, out)
    return out.getvalue()


def savetxt_output(columns: np.ndarray, fmt: str) -> str:
    out = io.StringIO()
    np.savetxt(out, columns, fmt=ROW_FORMATS[fmt])
    return out.getvalue()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--frequencies', type=int, default=262_144, help='rows written (default 262144)')
    add_ratio_arguments(parser)
    args = parser.parse_args()
    print(f'{args.frequencies} rows; machine: {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f} '
          '(timings vary with other load)')
    f, values = stiffness_like(args.frequencies)
    comparisons: list[Comparison] = []
    for fmt in ('csv', 'table'):
        phase = np.angle(values) if fmt == 'csv' else np.degrees(np.angle(values))
        columns = np.column_stack([f, values.real, values.imag, np.hypot(values.real, values.imag), phase])
        landed = landed_output(f, values, fmt)
        block = block_output(f, values, fmt)
        header, _, rows = landed.partition('\n')
        same = block == landed and savetxt_output(columns, fmt) == rows
        what = f'stiffness output, {fmt}, {args.frequencies} rows'
        floor = compare(what, lambda fmt=fmt: block_output(f, values, fmt),
                        lambda fmt=fmt, columns=columns: savetxt_output(columns, fmt), pairs=args.pairs,
                        timer=time.process_time, subject_name='format_values', floor_name='savetxt')
        print(floor.line())
        speed_up = compare(what, lambda fmt=fmt: landed_output(f, values, fmt),
                           lambda fmt=fmt: block_output(f, values, fmt), pairs=args.pairs,
                           timer=time.process_time, subject_name='landed', floor_name='format_values')
        print(speed_up.line())
        print(f'  bytes identical to the landed output (savetxt: but for the header line): {"yes" if same else "NO"}')
        comparisons += [floor, speed_up]
        if not same:
            return 1
    write_json(comparisons, args.json)
    return 0


if __name__ == '__main__':
    sys.exit(main())
