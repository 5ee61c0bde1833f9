"""bench/ratio.py, the shared harness of the ratio benchmarks: alternation, warm-up, arithmetic, line and JSON.

Timed with a fake clock that each fake job advances by a scripted duration,
so that every number the harness reports is known exactly.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
from collections.abc import Callable, Iterator

import pytest

from helpers.paths import REPO


def _load_ratio():
    spec = importlib.util.spec_from_file_location('bench_ratio_under_test', REPO / 'bench' / 'ratio.py')
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module          # dataclasses look their module up while building the class
    spec.loader.exec_module(module)
    return module


ratio = _load_ratio()


class FakeClock:
    """A timer that only moves when a fake job says how long it took; the log says who ran in which order."""

    def __init__(self) -> None:
        self.now = 100.0
        self.log: list[str] = []

    def __call__(self) -> float:
        return self.now

    def job(self, name: str, durations: list[float]) -> Callable[[], None]:
        it: Iterator[float] = iter(durations)

        def run() -> None:
            self.log.append(name)
            self.now += next(it)
        return run


# warm-up durations first (never counted), then the timed pairs
SUBJECT_S = [50.0, 2.0, 4.0, 6.0, 8.0, 10.0]
FLOOR_S = [70.0, 1.0, 2.0, 1.0, 4.0, 2.0]
# per pair 2, 2, 6, 2, 5: median 2, whereas the ratio of the medians would be 6 / 2 = 3


def _fake_comparison(warmup: int = 1):
    clock = FakeClock()
    comparison = ratio.compare('fake work', clock.job('S', SUBJECT_S), clock.job('F', FLOOR_S), pairs=5,
                               warmup=warmup, timer=clock, subject_name='library', floor_name='floor')
    return clock, comparison


def test_pairs_alternate_after_an_untimed_warm_up_and_the_median_is_of_the_per_pair_ratios():
    clock, c = _fake_comparison()
    assert clock.log == ['S', 'F'] * 6                      # S F S F ..., the warm-up pair first
    assert c.subject_s == (2.0, 4.0, 6.0, 8.0, 10.0)        # the warm-up's 50 s and 70 s are not counted
    assert c.floor_s == (1.0, 2.0, 1.0, 4.0, 2.0)
    assert c.pairs == 5
    assert c.ratios == (2.0, 2.0, 6.0, 2.0, 5.0)
    assert c.subject_span_s == (2.0, 6.0, 10.0)
    assert c.floor_span_s == (1.0, 2.0, 4.0)
    assert c.ratio_span == (2.0, 2.0, 6.0)
    assert c.median_ratio == 2.0


def test_without_warm_up_the_first_pair_counts():
    clock = FakeClock()
    c = ratio.compare('no warm-up', clock.job('S', [3.0, 1.0, 1.0, 1.0, 1.0]),
                      clock.job('F', [1.0, 1.0, 1.0, 1.0, 1.0]), pairs=5, warmup=0, timer=clock)
    assert clock.log == ['S', 'F'] * 5
    assert c.ratios == (3.0, 1.0, 1.0, 1.0, 1.0) and c.median_ratio == 1.0


def test_an_even_number_of_pairs_takes_the_mean_of_the_middle_two():
    clock = FakeClock()
    c = ratio.compare('six', clock.job('S', [1.0] + [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]), clock.job('F', [1.0] * 7),
                      pairs=6, timer=clock)
    assert c.median_ratio == 3.5 and c.subject_span_s == (1.0, 3.5, 6.0)


def test_the_line_shows_both_sides_and_the_median_ratio():
    _, c = _fake_comparison()
    line = c.line()
    assert line.startswith('fake work: ')
    assert 'library 2/6/10 s' in line and 'floor 1/2/4 s' in line
    assert 'library / floor = 2x median of 5 alternating pairs (min 2x, max 6x)' in line
    assert '\n' not in line


def test_the_line_picks_a_unit_from_the_floor():
    clock = FakeClock()
    c = ratio.compare('fast', clock.job('S', [3e-3] * 6), clock.job('F', [1.5e-3] * 6), timer=clock)
    assert 'subject 3/3/3 ms' in c.line() and 'floor 1.5/1.5/1.5 ms' in c.line() and '= 2x' in c.line()


def test_json_has_every_time_and_the_summary(tmp_path):
    _, c = _fake_comparison()
    path = tmp_path / 'ratios.json'
    ratio.write_json([c, c], str(path))
    data = json.loads(path.read_text())
    assert len(data) == 2
    d = data[0]
    assert d['label'] == 'fake work' and d['subject'] == 'library' and d['floor'] == 'floor' and d['pairs'] == 5
    assert d['subject_s'] == [2.0, 4.0, 6.0, 8.0, 10.0] and d['floor_s'] == [1.0, 2.0, 1.0, 4.0, 2.0]
    assert d['ratios'] == [2.0, 2.0, 6.0, 2.0, 5.0]
    assert (d['ratio_min'], d['ratio_median'], d['ratio_max']) == (2.0, 2.0, 6.0)
    assert (d['subject_min_s'], d['subject_median_s'], d['subject_max_s']) == (2.0, 6.0, 10.0)
    assert (d['floor_min_s'], d['floor_median_s'], d['floor_max_s']) == (1.0, 2.0, 4.0)


def test_json_to_standard_output_and_nothing_without_a_path(capsys):
    _, c = _fake_comparison()
    ratio.write_json([c], None)
    assert capsys.readouterr().out == ''
    ratio.write_json([c], '-')
    assert json.loads(capsys.readouterr().out)[0]['ratio_median'] == 2.0


@pytest.mark.parametrize('pairs', [0, 1, 4])
def test_fewer_than_five_pairs_are_refused(pairs):
    clock = FakeClock()
    with pytest.raises(ValueError, match='at least 5 alternating pairs'):
        ratio.compare('few', clock.job('S', [1.0] * 10), clock.job('F', [1.0] * 10), pairs=pairs, timer=clock)
    assert clock.log == []                                   # refused before anything ran


def test_a_floor_that_took_no_time_is_refused():
    clock = FakeClock()
    with pytest.raises(ValueError, match='the floor took 0.0 s'):
        ratio.compare('zero', clock.job('S', [1.0] * 6), clock.job('F', [1.0] + [0.0] * 5), timer=clock)


def test_commands_alternate_as_fresh_processes(tmp_path):
    log = tmp_path / 'order.txt'
    script = 'import os, sys; open(sys.argv[1], "a").write(sys.argv[2] + str(os.getpid()) + "\\n")'
    ticks = iter(range(1000))                                 # every reading one second later
    c = ratio.compare_commands('processes', [sys.executable, '-c', script, str(log), 'S'],
                               [sys.executable, '-c', script, str(log), 'F'], pairs=5, warmup=1,
                               timer=lambda: float(next(ticks)))
    lines = log.read_text().splitlines()
    assert [line[0] for line in lines] == ['S', 'F'] * 6
    assert len({line[1:] for line in lines}) == 12           # a new process every time
    assert c.pairs == 5 and c.subject_s == (1.0,) * 5 and c.floor_s == (1.0,) * 5


def test_a_failing_command_stops_the_comparison():
    with pytest.raises(Exception, match='returned non-zero exit status 3'):
        ratio.compare_commands('fails', [sys.executable, '-c', 'raise SystemExit(3)'],
                               [sys.executable, '-c', 'pass'])


def test_the_arguments_of_a_benchmark():
    parser = argparse.ArgumentParser()
    ratio.add_ratio_arguments(parser, pairs=9)
    assert parser.parse_args([]).pairs == 9 and parser.parse_args([]).json is None
    args = parser.parse_args(['--pairs', '5', '--json', 'out.json'])
    assert args.pairs == 5 and args.json == 'out.json'
