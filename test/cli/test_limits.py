"""Absurd counts, sizes and times are refused with their allowed range before any work starts.

A billion fit starts grew to the whole machine's memory, 64 local Dask workers
on 2 CPUs neither finished nor printed, ``--timeout 1e300`` waited for ever.
Every count, size and time option of every subcommand is listed here with an
absurd value (and a test checks the list against the parsers, so a new option
cannot be forgotten); each run is a real subprocess in a session of its own,
bounded in memory and killed with its children if it does not stop at once.
"""

from __future__ import annotations

import argparse
import os
import resource
import signal
import subprocess
import time
from pathlib import Path

import pytest

from helpers.bag import make_bag
from helpers.outputs import cli_command
from helpers.paths import REPO

#: Over 10 s in all: make test leaves it to .ci/run (and make test-all).
pytestmark = pytest.mark.long

#: Seconds a refusal may take: starting Python and parsing, on a loaded machine.
PROMPT_S = 30.0
#: Address space of each run, bytes: a refusal needs a fraction; the old code's billion starts needed 23 GB.
MEMORY_BYTES = 3 << 30

CSV = 'docs/example_displacement_spectrum.csv'


@pytest.fixture(scope='module')
def inputs(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp('limits')
    bag = make_bag(root / 'bag', 'sqlite3', messages=3, bins=16)
    measured = root / 'measured.csv'
    done = subprocess.run(cli_command('stiffness', '--config', 'config/front_left.yaml', '--quantity',
                                      'hub_force_per_displacement', '--log-range', '10', '1000', '8', '--format',
                                      'csv'), cwd=REPO, capture_output=True, text=True, timeout=120)
    measured.write_text(done.stdout)
    return {'bag': bag, 'measured': measured, 'root': root}


def _fit(measured: Path, *extra: str) -> list[str]:
    return ['fit', '--measured', 'hub_force_per_displacement', str(measured), '--parameter', 'pressure_pa',
            '--quiet', *extra]


def cases(paths: dict[str, Path]) -> dict[tuple[str, str], tuple[list[str], str]]:
    """``{(subcommand, option): (argv, text the error must hold)}`` with an absurd value for each option."""
    bag, measured, out = str(paths['bag']), paths['measured'], str(paths['root'] / 'never')
    workers = '--workers', '64'
    cleat = ['--height-mm', '10', '--length-mm', '20', '--speed-kmh', '30']      # each repeated below wins (last)
    return {
        ('fit', '--starts'): (_fit(measured, '--starts', '1000000000'), 'expected a whole number <= 10000'),
        **{('cleat', option): (['cleat', *cleat, option, '1e300', '--out', out], f'{option} 1e+300 is not allowed')
           for option in ('--height-mm', '--length-mm', '--speed-kmh', '--sample-rate-hz', '--pad-s')},
        ('modes', '--max-frequency-hz'): (['modes', '--max-frequency-hz', '1e300'],
                                          '--max-frequency-hz 1e+300 is not allowed'),
        ('fit', '--max-evaluations'): (_fit(measured, '--max-evaluations', '1000000000'),
                                       'expected a whole number <= 100000'),
        ('fit', '--workers'): (_fit(measured, '--starts', '2', *workers), 'per CPU'),
        ('fit', '--seed'): (_fit(measured, '--starts', '2', '--seed', '-1'), 'expected a whole number >= 0'),
        ('fit', '--phase-weight'): (_fit(measured, '--phase-weight', '1e300'), '0 to 1000 dB per radian'),
        ('campaign', '--workers'): (['campaign', bag, '--out', out, *workers], 'per CPU'),
        ('stiffness', '--log-range'): (['stiffness', '--quantity', 'hub_force_per_displacement', '--log-range', '10',
                                        '100', '1e12'], 'from 1 to 1000000'),
        ('road-psd', '--log-range'): (['road-psd', '--class', 'B', '--speed-kmh', '50', '--log-range', '10', '100',
                                       '1e12'], 'from 1 to 1000000'),
        ('force-psd', '--log-range'): (['force-psd', '--road-class', 'B', '--speed-kmh', '50', '--log-range', '10',
                                        '100', '1e12'], 'from 1 to 1000000'),
        ('call-stiffness', '--log-range'): (['call-stiffness', '--quantity', 'hub_force_per_displacement',
                                             '--log-range', '10', '100', '1e12'], 'from 1 to 1000000'),
        ('call-stiffness', '--timeout'): (['call-stiffness', '--quantity', 'hub_force_per_displacement',
                                           '--frequencies-hz', '10', '--timeout', '1e300'], 'at most 86400'),
        ('send-spectrum', '--timeout'): (['send-spectrum', '--csv', CSV, '--timeout', '1e300'], 'at most 86400'),
        ('param get', '--timeout'): (['param', 'get', 'pressure_pa', '--timeout', '1e300'], 'at most 86400'),
        ('param set', '--timeout'): (['param', 'set', 'pressure_pa', '2e5', '--timeout', '86401'], 'at most 86400'),
        ('param dump', '--timeout'): (['param', 'dump', '--timeout', '1e300'], 'at most 86400'),
        ('param load', '--timeout'): (['param', 'load', 'config/default_tyre.yaml', '--timeout', '1e300'],
                                      'at most 86400'),
        ('replay', '--wait'): (['replay', bag, '--wait', '1e300'], '<= 86400'),
        ('replay', '--answer-timeout'): (['replay', bag, '--answer-timeout', '1e300'], '<= 86400'),
        ('replay', '--start'): (['replay', bag, '--start', '1e300'], '<= 1e+09'),
        ('replay', '--duration'): (['replay', bag, '--duration', '1e300'], '<= 1e+09'),
        ('replay', '--window'): (['replay', bag, '--rate', '0', '--window', '1000000'],
                                 'expected a whole number <= 1000'),
        ('replay', '--rate'): (['replay', bag, '--rate', '1e300'], '1000'),
        ('make-example-bag', '--messages'): (['make-example-bag', out, '--messages', '1000000', '--bins', '1000000'],
                                             'at most 100000000'),
        ('make-example-bag', '--bins'): (['make-example-bag', out, '--bins', '1000000000'],
                                         'expected a whole number <= 1000000'),
        ('make-example-bag', '--seed'): (['make-example-bag', out, '--seed', '-1'], 'expected a whole number >= 0'),
        ('estimate', '--segment-length'): (['estimate', str(measured), '--out', out, '--segment-length',
                                            '1000000000'], 'segment_length'),
        ('estimate', '--averages'): (['estimate', str(measured), '--out', out, '--averages', '1000000000'],
                                     'averages'),
        ('estimate', '--hop'): (['estimate', str(measured), '--out', out, '--hop', '1000000000'], 'hop'),
    }


#: Numeric options that are not counts, sizes or times; each is checked against its own range elsewhere.
NOT_COUNTS = {('stiffness', '--frequencies-hz'), ('road-psd', '--frequencies-hz'), ('force-psd', '--frequencies-hz'),
              ('call-stiffness', '--frequencies-hz'), ('road-psd', '--speed-kmh'), ('force-psd', '--speed-kmh'),
              ('road-psd', '--waviness'), ('force-psd', '--waviness'), ('estimate', '--overlap')}


#: Absurd values every numeric option is tried with.
ABSURD = ('1e300', '1' + '0' * 30, 'inf')


def _unbounded_options() -> set[tuple[str, str]]:
    """Every ``(subcommand, option)`` of ``tyre-wave`` whose argparse ``type`` takes a number and an absurd one.

    An option whose ``type`` refuses :data:`ABSURD` is bounded while the arguments are parsed; the others must
    be bounded by their command before any work (:func:`cases` runs them) or not be counts (:data:`NOT_COUNTS`).
    """
    from tyre_wave_ros.cli.main import build_parser

    def accepts(kind: object, text: str) -> bool:
        try:
            kind(text)                          # type: ignore[operator]
        except (argparse.ArgumentTypeError, TypeError, ValueError, OverflowError):
            return False
        return True

    def walk(parser: argparse.ArgumentParser, name: str) -> set[tuple[str, str]]:
        found = set()
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub, child in action.choices.items():
                    found |= walk(child, f'{name} {sub}'.strip())
            elif action.option_strings and action.type not in (None, str) and accepts(action.type, '1') \
                    and any(accepts(action.type, value) for value in ABSURD):
                found.add((name, max(action.option_strings, key=len)))
        return found

    return walk(build_parser(), '')


def test_every_count_size_and_time_option_is_bounded(inputs):
    """Each numeric option refuses absurd values when parsed, or is run below with one, or is no count."""
    assert _unbounded_options() <= set(cases(inputs)) | NOT_COUNTS


def _run(argv: list[str]) -> tuple[subprocess.CompletedProcess, float]:
    """Run ``tyre-wave ARGV`` in a session of its own, memory-bounded; kill the whole session if it lingers."""

    def bounded() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (MEMORY_BYTES, MEMORY_BYTES))

    start = time.monotonic()
    proc = subprocess.Popen(cli_command(*argv), cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=bounded, env=dict(os.environ))
    try:
        out, err = proc.communicate(timeout=PROMPT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail(f'tyre-wave {" ".join(argv)} was still running after {PROMPT_S:g} s')
    return subprocess.CompletedProcess(argv, proc.returncode, out, err), time.monotonic() - start


@pytest.mark.parametrize('key', sorted(cases({'bag': Path('b'), 'measured': Path('m'), 'root': Path('r')})),
                         ids=' '.join)
def test_an_absurd_value_is_refused_at_once_with_its_range(inputs, key):
    argv, needle = cases(inputs)[key]
    result, seconds = _run(argv)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2 and len(lines) == 1 and 'Traceback' not in result.stderr, result.stderr
    assert needle in lines[0], lines[0]
    assert seconds < PROMPT_S
    assert 'out of memory' not in lines[0] and 'cannot compute' not in lines[0], lines[0]
    assert not (inputs['root'] / 'never').exists()
