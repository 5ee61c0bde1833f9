"""``format_values`` (the table and CSV output of ``stiffness``, ``call-stiffness``, ``hub-force``): whole blocks.

The block formatter must write the same bytes as one ``format`` per value
(``helpers.format_values_reference``, the landed row loop) for any values:
every magnitude from subnormal to 1e308, both signs, negative zero, inf and
NaN in either part, real and complex arrays, units with ``%`` or non-ASCII
characters, lengths on either side of a block; and it writes a block at a
time, not a row.
"""

from __future__ import annotations

import io

import numpy as np
import pytest

from helpers.format_values_reference import format_rows_reference
from tyre_wave_ros.cli.model import FORMAT_BLOCK_ROWS, format_values

SPECIAL = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, -np.nan, 5e-324, -5e-324, 2.2250738585072014e-308,
                    1.7976931348623157e308, -1.7976931348623157e308, 1.0, -1.0, 0.5, 123456789.0, 1e-5, 9.9999999995])


def random_reals(rng: np.random.Generator, size: int) -> np.ndarray:
    """Random doubles of every magnitude and sign, a tenth of them special values."""
    x = rng.standard_normal(size) * 10.0 ** rng.uniform(-320, 308, size)
    specials = rng.random(size) < 0.1
    x[specials] = rng.choice(SPECIAL, int(specials.sum()))
    return x


def complex_values(real: np.ndarray, imag: np.ndarray) -> np.ndarray:
    """``real + i imag`` part by part (``1j * inf`` would be ``nan + inf j``, and ``+ 1j * -0.0`` loses the sign)."""
    values = np.empty(real.shape, dtype=complex)
    values.real, values.imag = real, imag
    return values


def both(frequency_hz, values, unit, fmt) -> tuple[str, str]:
    new, old = io.StringIO(), io.StringIO()
    format_values(frequency_hz, values, unit, fmt, new)
    format_rows_reference(frequency_hz, values, unit, fmt, old)
    return new.getvalue(), old.getvalue()


@pytest.mark.parametrize('fmt', ['csv', 'table'])
@pytest.mark.parametrize('size', [0, 1, 7, FORMAT_BLOCK_ROWS - 1, FORMAT_BLOCK_ROWS, 2 * FORMAT_BLOCK_ROWS + 3])
def test_block_output_is_byte_identical_to_one_format_per_value(fmt, size):
    rng = np.random.default_rng(size + len(fmt))
    f = np.abs(random_reals(rng, size))
    values = complex_values(random_reals(rng, size), random_reals(rng, size))
    new, old = both(f, values, 'N/m', fmt)
    assert new.encode() == old.encode()
    assert new.count('\n') == size + 1


@pytest.mark.parametrize('fmt', ['csv', 'table'])
def test_every_special_value_in_either_part_and_the_phase_of_each(fmt):
    re, im = np.meshgrid(SPECIAL, SPECIAL)
    values = complex_values(re.ravel(), im.ravel())
    f = np.linspace(0.0, 1e4, values.size)
    new, old = both(f, values, 'm', fmt)
    assert new == old
    assert 'nan' in new and 'inf' in new and '-0' in new


@pytest.mark.parametrize('fmt', ['csv', 'table'])
def test_real_values_and_other_units(fmt):
    rng = np.random.default_rng(7)
    f = np.abs(random_reals(rng, 500))
    for unit in ('%', '100 %s of N', 'm²/Hz', 'N/(m s)'):
        for values in (random_reals(rng, 500), complex_values(random_reals(rng, 500), random_reals(rng, 500))[::2]):
            new, old = both(f[:values.size], values, unit, fmt)
            assert new == old, unit


def test_other_format_names_give_the_table_and_json_is_unchanged():
    f, v = np.array([1.0, 2.0]), complex_values(np.array([1.0, -3.0]), np.array([2.0, -0.0]))
    assert both(f, v, 'N', 'whatever') == both(f, v, 'N', 'table')
    out = io.StringIO()
    format_values(f, v, 'N', 'json', out, {'method': 'exact'})
    assert out.getvalue() == ('{"frequencies_hz": [1.0, 2.0], "real": [1.0, -3.0], "imag": [2.0, -0.0], '
                              '"unit": "N", "method": "exact"}\n')


class CountingWriter(io.StringIO):
    def __init__(self) -> None:
        super().__init__()
        self.writes = 0

    def write(self, text: str) -> int:
        self.writes += 1
        return super().write(text)


@pytest.mark.parametrize('fmt', ['csv', 'table'])
def test_rows_are_written_a_block_at_a_time(fmt):
    rows = 3 * FORMAT_BLOCK_ROWS + 1
    out = CountingWriter()
    format_values(np.linspace(1.0, 1e4, rows), np.full(rows, 1 + 1j), 'N', fmt, out)
    assert out.getvalue().count('\n') == rows + 1
    assert out.writes == 1 + 4                      # the header, then one write per block (not one per row)


def test_lengths_that_differ_are_refused_before_anything_is_written():
    out = io.StringIO()
    with pytest.raises(ValueError, match='one value per frequency'):
        format_values(np.array([1.0, 2.0, 3.0]), np.array([1 + 1j, 2 + 2j]), 'N', 'csv', out)
    assert out.getvalue() == ''
