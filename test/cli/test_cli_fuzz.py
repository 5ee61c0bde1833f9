"""Fuzz test of the ``tyre-wave`` CLI (issue 10, "Done when"): generated frequency lists, strings and floats.

The rule checked on every run: the CLI exits 0 with a finite answer, or exits 2
with exactly one line on stderr; never a traceback, never another exit code,
never a numpy warning.  Hypothesis is seeded (``derandomize=True``, no example
database) and bounded (a few dozen examples per test), so the test is
repeatable and takes seconds.  ``main()`` runs in-process with stdout and
stderr captured; a handful of cases also run as real subprocesses.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import subprocess
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.control import currently_in_test_context

from helpers.paths import BIN, REPO
from tyre_wave_ros.cli.main import main
from tyre_wave_ros.model import quantities
from tyre_wave_ros.model.parameters import PARAMETER_SPECS

FUZZ = settings(derandomize=True, database=None, deadline=None, max_examples=40,
                suppress_health_check=[HealthCheck.too_slow])

#: Floats the campaign found or that sit on an edge of the valid range.
SPECIAL_FLOATS = [0.0, -0.0, 5e-324, 2.2250738585072014e-308, 1e-300, 1e-10, 9.999999e-7, 1e-6, 1.0, 1e6,
                  1.000001e6, 1e30, 1e40, 1e300, 1e305, 1.7976931348623157e308, -1.7976931348623157e308,
                  float('inf'), float('-inf'), float('nan')]
HUGE_STRINGS = ['x' * 100_000, '9' * 400, '1e' + '9' * 50, '\n'.join(['1'] * 50), '\x00', 'é' * 1000]

in_range = st.one_of(st.just(0.0), st.floats(min_value=1e-6, max_value=1e6))
# Weighted towards valid values, so that the success path (finite output) is exercised as well.
floats = st.one_of(in_range, in_range, st.sampled_from(SPECIAL_FLOATS),
                   st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True))
float_texts = st.one_of(floats.map(repr), st.sampled_from(HUGE_STRINGS), st.text(max_size=12))
quantity_names = st.one_of(st.sampled_from(quantities.names()), st.sampled_from(HUGE_STRINGS), st.text(max_size=20))


def run(argv: list[str]) -> tuple[int, str, str]:
    """Run ``main(argv)`` in this process; return (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:       # argparse's own exits (errors: 2)
            rc = exc.code
    return rc, out.getvalue(), err.getvalue()


def assert_rule(rc: int, out: str, err: str, fmt: str | None = None) -> None:
    """Exit 0 with finite output (no warning), or exit 2 with exactly one line on stderr; no traceback."""
    if currently_in_test_context():
        event(f'exit code {rc}')     # --hypothesis-show-statistics shows how often each path ran
    assert 'Traceback' not in err and 'Traceback' not in out, err
    if rc == 0:
        assert err == '', err
        if fmt == 'json':
            data = json.loads(out)
            for key in ('frequencies_hz', 'real', 'imag'):
                assert all(math.isfinite(v) for v in data[key]), (key, data[key])
        elif fmt == 'csv':
            for row in out.splitlines()[1:]:
                assert all(math.isfinite(float(cell)) for cell in row.split(',')[:5]), row
        return
    assert rc == 2, (rc, err)
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith('tyre-wave'), err
    assert out == '', out


@FUZZ
@given(quantity=quantity_names, freqs=st.lists(float_texts, min_size=1, max_size=5),
       fmt=st.sampled_from(['json', 'csv', 'table']))
def test_stiffness_with_generated_frequencies_and_names(quantity, freqs, fmt):
    rc, out, err = run(['stiffness', '--quantity', quantity, '--format', fmt, '--frequencies-hz', *freqs])
    assert_rule(rc, out, err, fmt)


@FUZZ
@given(quantity=st.sampled_from(quantities.names()), freqs=st.lists(floats, min_size=1, max_size=5))
def test_stiffness_with_generated_numeric_frequencies(quantity, freqs):
    # argparse takes '-1e-05' for an option (exit 2, one line): that is part of the rule too.
    rc, out, err = run(['stiffness', '--quantity', quantity, '--format', 'json', '--frequencies-hz',
                        *(repr(f) for f in freqs)])
    assert_rule(rc, out, err, 'json')
    if rc == 0:
        assert all(quantities.frequency_allowed(f) for f in json.loads(out)['frequencies_hz'])


def _ordered(values: tuple[float, float, int]) -> tuple[float, float, float]:
    low, high = sorted(values[:2])
    return low, high, float(values[2])


@FUZZ
@given(log_range=st.one_of(
    st.tuples(floats, floats, st.one_of(floats, st.integers(-5, 12).map(float))),
    st.tuples(st.floats(1e-6, 1e6), st.floats(1e-6, 1e6), st.integers(1, 12)).map(_ordered)))
def test_log_range_with_generated_floats(log_range):
    rc, out, err = run(['stiffness', '--quantity', 'sidewall_horizontal_input', '--format', 'csv', '--log-range',
                        *(repr(x) for x in log_range)])
    assert_rule(rc, out, err, 'csv')


_NAMES = [s.name for s in PARAMETER_SPECS] + ['qos_depth', 'use_sim_time', 'qos_overrides./t.publisher.depth', 'nope']
_values = st.one_of(floats, st.integers(min_value=-(10 ** 30), max_value=10 ** 30), st.booleans(),
                    st.text(max_size=20), st.sampled_from(HUGE_STRINGS), st.lists(floats, max_size=3), st.none())


def _nest(flat: dict) -> dict:
    tree: dict = {}
    for name, value in flat.items():
        node = tree
        *parents, leaf = name.split('.')
        for part in parents:
            node = node.setdefault(part, {}) if isinstance(node.get(part, {}), dict) else {}
        node[leaf] = value
    return tree


def _valid(spec) -> st.SearchStrategy:
    if spec.kind is float:
        return st.floats(min_value=spec.minimum, max_value=spec.maximum)
    if spec.kind is int:
        return st.integers(min_value=int(spec.minimum), max_value=int(spec.maximum))
    if spec.kind is bool:
        return st.booleans()
    return st.sampled_from(spec.choices) if spec.choices else st.text(max_size=30)


_entries = st.one_of(
    st.sampled_from(PARAMETER_SPECS).flatmap(lambda s: st.tuples(st.just(s.name), st.one_of(_valid(s), _valid(s),
                                                                                         _values))),
    st.tuples(st.sampled_from(_NAMES), _values))


@FUZZ
@given(content=st.one_of(
    st.lists(_entries, max_size=4).map(dict).map(
        lambda flat: {'kind': 'yaml', 'doc': {'tyre_wave_node': {'ros__parameters': _nest(flat)}}}),
    st.binary(max_size=200).map(lambda b: {'kind': 'bytes', 'doc': b}),
    st.text(max_size=200).map(lambda t: {'kind': 'text', 'doc': t})))
def test_params_with_generated_config_files(content):
    import yaml

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'tyre.yaml'
        if content['kind'] == 'yaml':
            path.write_text(yaml.safe_dump(content['doc'], allow_unicode=True), encoding='utf-8')
        elif content['kind'] == 'bytes':
            path.write_bytes(content['doc'])
        else:
            path.write_text(content['doc'], encoding='utf-8', errors='surrogatepass')
        rc, out, err = run(['params', '--config', str(path)])
    assert_rule(rc, out, err)


_cells = st.one_of(floats.map(repr), st.sampled_from(['', 'abc', '1e305', '-0', '  7  ']))


@FUZZ
@given(rows=st.lists(st.tuples(_cells, _cells, _cells), max_size=6), header=st.sampled_from(
    ['frequency_hz,real_m,imag_m', 'imag_m,frequency_hz,real_m', 'frequency_hz,real_m', '']))
def test_send_spectrum_csv_reader_with_generated_rows(rows, header):
    from tyre_wave_ros.cli.arguments import CliError
    from tyre_wave_ros.cli.ros import read_spectrum_csv

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 's.csv'
        path.write_text(header + '\n' + ''.join(','.join(r) + '\n' for r in rows))
        try:
            f, x = read_spectrum_csv(str(path))
        except CliError as exc:
            assert len(str(exc).splitlines()) == 1
            return
    assert quantities.frequency_allowed(f).all() and all(math.isfinite(abs(v)) for v in x.tolist())


@pytest.mark.parametrize('args', [
    ['stiffness', '--quantity', 'x' * 100_000, '--frequencies-hz', '1'],
    ['stiffness', '--quantity', 'sidewall_vertical_input', '--frequencies-hz', '5e-324', '--format', 'json'],
    ['stiffness', '--quantity', 'sidewall_vertical_input', '--log-range', '1', 'inf', '10'],
    ['stiffness', '--quantity', 'hub_force_per_displacement', '--frequencies-hz', '0', '1e-6', '1e6',
     '--format', 'json'],
], ids=['huge_name', 'denormal', 'log_range_inf', 'range_edges'])
def test_real_subprocess_runs_follow_the_rule(args):
    exe = BIN / 'tyre-wave'
    cmd = [str(exe)] if exe.exists() else ['python', '-m', 'tyre_wave_ros.cli']
    result = subprocess.run([*cmd, *args], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert_rule(result.returncode, result.stdout, result.stderr, 'json' if 'json' in args else None)
