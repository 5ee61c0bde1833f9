"""``tyre-wave stiffness``'s table and CSV output as one ``format`` per value: the reference of an A/B test.

A copy of the row loop :func:`tyre_wave_ros.cli.model.format_values` had before
it formatted whole blocks of rows at once; the block formatter must write the
same bytes (``test/cli/test_format_values.py``) and ``bench/bench_cli_output.py``
times both.  Not used by the CLI.
"""

from __future__ import annotations

from typing import TextIO

import numpy as np

__all__ = ['format_rows_reference']


def format_rows_reference(frequency_hz: np.ndarray, values: np.ndarray, unit: str, fmt: str, out: TextIO) -> None:
    """Write ``values(frequency_hz)`` as CSV (``fmt == 'csv'``) or as the table (any other ``fmt``), row by row."""
    if fmt == 'csv':
        out.write('frequency_hz,real,imag,modulus,phase_rad,unit\n')
        for f, v in zip(frequency_hz, values, strict=True):
            out.write(f'{f:.10g},{v.real:.10g},{v.imag:.10g},{abs(v):.10g},{np.angle(v):.10g},{unit}\n')
        return
    out.write(f'{"frequency_hz":>14} {"real":>14} {"imag":>14} {"modulus":>14} {"phase_deg":>10}   [{unit}]\n')
    for f, v in zip(frequency_hz, values, strict=True):
        out.write(f'{f:14.6g} {v.real:14.6g} {v.imag:14.6g} {abs(v):14.6g} {np.degrees(np.angle(v)):10.2f}\n')
