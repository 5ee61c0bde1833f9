"""Throughput of ``tyre-wave validate`` in spectra per second (1024 bins), stage by stage, in one run.

Not a test: run ``.venv/bin/python bench/bench_validate.py [--messages N] [--runs R]`` (``make bench`` runs it).
The transfer function is computed once per grid (HubForceCache); its first
computation is reported separately.  Stages, each including the ones above it:

1. predict + compare (``predict-only`` below): the six predicted components
   (``Validator.predict_components``: the cached transfer times the
   displacement) and the error measures (level, 23 third-octave bands;
   vectorised in batches of 256) against a measured spectrum, on spectra
   already decoded in memory;
2. + decode: the DisplacementSpectrum and HubForceSpectrum CDR, as validate
   decodes them (numpy views of the buffers, bag/cdr.py);
3. + encode: serializing the predicted HubForceSpectrum (precomputed layout);
   stages 1-3 one message at a time, as validate does for a message its batch
   path leaves alone;
3b. the same work as validate does it: ``bag/batch.py``, 32 displacement and
   32 measured spectra decoded, checked, predicted and serialized per batch,
   the error measures as in stage 1;
4. end to end: ``validate_bag`` on a synthetic bag (sqlite3 and mcap, in
   ``--dir``, default the system's temporary folder), reading, writing the
   predictions bag and the report (CSV, JSON, Markdown), without and with the
   PNG plots; each output is deleted after its run (its predictions are
   written back and dropped from the page cache behind the writer, as in
   every validate: ``bench_drop_behind.py`` compares with and without, and
   with the outputs kept);
5. the per-bag cost: ``validate_bag`` of a 30-message MCAP bag (opening the
   bag, its own transfer function, the writer, the report), once per run; the
   best end-to-end MCAP rate is also given without it (what a long bag
   approaches).

6. the ratio to the floor (``--ratio-only`` runs just this): ``tyre-wave
   validate`` of a ``--ratio-messages`` (3000) MCAP bag, with the default
   plots and with ``--no-plots``, against ``bench/validate_floor.py`` (rosbags
   reads, deserialises and writes the same number of same-size
   HubForceSpectrum messages, no model), each a fresh process, alternating
   (``bench/ratio.py``), every output kept until the series ends (as a user
   keeps them); target with the plots <= 1.2x.  With plots, validate imports
   matplotlib and draws in a child process (``bag/plot_worker.py``), so on a
   machine with a free core the import overlaps the reading and predicting.

Stages 1-3 and 4 are run ``--runs`` times alternately (best and median of the
runs are printed), and the ratio of the end-to-end rate (no plots) to the
predict-only rate of the same run is given.  Each rate is given per second of
wall-clock time and per second of this process's CPU time (``process_time``):
on a shared machine the wall-clock rate falls with the other jobs' load, the
CPU-time rate much less (it is what one otherwise idle core would give, apart
from the contention for memory bandwidth and caches).
"""

from __future__ import annotations

import argparse
import itertools
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

from ratio import add_ratio_arguments, compare_commands, write_json

from tyre_wave_ros.bag import drop_behind
from tyre_wave_ros.bag.batch import BATCH_MESSAGES, BatchPredictor
from tyre_wave_ros.bag.example import ExampleSettings, write_example_bag
from tyre_wave_ros.bag.messages import decode_displacement, decode_measured_total
from tyre_wave_ros.bag.outputs import PredictionEncoder
from tyre_wave_ros.bag.prediction import Validator
from tyre_wave_ros.bag.reader import Bag
from tyre_wave_ros.bag.results import MessageRow
from tyre_wave_ros.bag.typestore import DISPLACEMENT_SPECTRUM, HUB_FORCE_SPECTRUM, typestore
from tyre_wave_ros.bag.validate import validate_bag
from tyre_wave_ros.model.parameters import default_tyre

#: Messages of the small bag whose validate time is the per-bag cost (opening, the transfer function, report).
SMALL = 30


def _rate(n: int, seconds: float) -> float:
    return n / seconds


REPO = Path(__file__).resolve().parents[1]
FLOOR = REPO / 'bench' / 'validate_floor.py'


def floor_ratios(messages: int, pairs: int, folder: str | None) -> list:
    """``tyre-wave validate`` (with and without plots) against the floor script, fresh processes, outputs kept."""
    comparisons = []
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        bag = write_example_bag(Path(tmp) / 'bag', default_tyre(), 'mcap',
                                ExampleSettings(messages=messages, bins=1024))
        count = itertools.count()

        def out() -> str:
            return str(Path(tmp) / f'out{next(count)}')

        class Fresh(list):      # a command whose last argument is a new output folder at every run
            def __iter__(self):
                return iter([*super().__iter__(), out()])

        tyre_wave = [sys.executable, '-m', 'tyre_wave_ros.cli', 'validate', str(bag), '--no-progress', '--out']
        floor = Fresh([sys.executable, str(FLOOR), str(bag)])
        for label, extra in (('default plots', []), ('--no-plots', ['--no-plots'])):
            subject = Fresh([*tyre_wave[:-1], *extra, '--out'])
            c = compare_commands(f'validate {messages} spectra, mcap, outputs kept, {label}', subject, floor,
                                 pairs=pairs, subject_name='validate', floor_name='floor', cwd=REPO)
            comparisons.append(c)
            print(c.line() + (' (target <= 1.2x)' if not extra else ''), flush=True)
            for old in Path(tmp).glob('out*'):
                shutil.rmtree(old)
    return comparisons


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--messages', type=int, default=2000, help='spectra per bag (default: 2000)')
    parser.add_argument('--runs', type=int, default=3, help='alternating runs of every stage (default: 3)')
    parser.add_argument('--dir', default=None,
                        help='folder for the bags (default: the system temporary folder; /dev/shm: no disk)')
    parser.add_argument('--ratio-messages', type=int, default=3000,
                        help='spectra of the bag of the floor ratio (default: 3000; 0: no ratio)')
    parser.add_argument('--ratio-only', action='store_true', help='only the ratio to the floor (stage 6)')
    add_ratio_arguments(parser, pairs=5)
    args = parser.parse_args()
    if args.ratio_messages:
        print(f'load average {" ".join(f"{x:.1f}" for x in os.getloadavg())} on {os.cpu_count()} CPUs', flush=True)
        write_json(floor_ratios(args.ratio_messages, args.pairs, args.dir), args.json)
    if args.ratio_only:
        return
    n = args.messages
    tyre = default_tyre()
    store = typestore()
    encoder = PredictionEncoder(store)
    rates: dict[str, list[float]] = {}
    cpu_rates: dict[str, list[float]] = {}
    clock = {'cpu': 0.0}

    def record(label: str, count: int, seconds: float) -> None:
        rates.setdefault(label, []).append(_rate(count, seconds))
        cpu_rates.setdefault(label, []).append(_rate(count, time.process_time() - clock['cpu']))

    fixed: list[float] = []
    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        bags = {s: write_example_bag(Path(tmp) / f'bench_{s}', tyre, s, ExampleSettings(messages=n, bins=1024))
                for s in ('sqlite3', 'mcap')}
        small = write_example_bag(Path(tmp) / 'bench_small', tyre, 'mcap', ExampleSettings(messages=SMALL, bins=1024))
        with Bag(bags['sqlite3']) as bag:
            d_topic = bag.topic('/contact_patch/displacement_spectrum', (DISPLACEMENT_SPECTRUM,))
            m_topic = bag.topic('/hub/force_spectrum_measured_synthetic', (HUB_FORCE_SPECTRUM,))
            raws: dict[str, list] = {d_topic.name: [], m_topic.name: []}
            for t, _, ts, raw in bag.messages([d_topic, m_topic]):
                raws[t.name].append((ts, bytes(raw)))
            pairs_raw = list(zip(raws[d_topic.name], raws[m_topic.name], strict=True))
            disp = [decode_displacement(bag, d_topic.msgtype, r, ts, i) for i, ((ts, r), _) in enumerate(pairs_raw)]
            meas = [decode_measured_total(bag, m_topic.msgtype, r, ts, i) for i, (_, (ts, r)) in enumerate(pairs_raw)]
            pairs = list(zip(disp, meas, strict=True))

            validator = Validator(tyre)
            t0 = time.perf_counter()
            validator.grid(disp[0].frequency_hz)
            first = time.perf_counter() - t0

            def stage(decode: bool, encode: bool) -> float:
                clock['cpu'] = time.process_time()
                t0 = time.perf_counter()
                for i, (((ts, rd), (_, rm)), (s, m)) in enumerate(zip(pairs_raw, pairs, strict=True)):
                    if decode:
                        s = decode_displacement(bag, d_topic.msgtype, rd, ts, i)
                        m = decode_measured_total(bag, m_topic.msgtype, rm, ts, i)
                    grid = validator.grid(s.frequency_hz)
                    forces = validator.predict_components(s, grid)
                    validator.compare(MessageRow(i, 0, 0, '', 'compared'), grid, forces[0], m.values)
                    if encode:
                        encoder.serialize(s, grid.frequency_hz, forces)
                validator.flush()
                return time.perf_counter() - t0

            batcher = BatchPredictor(validator, encoder, bag.layout(d_topic.msgtype))
            m_layout = bag.layout(m_topic.msgtype)

            def batched() -> float:
                clock['cpu'] = time.process_time()
                t0 = time.perf_counter()
                for start in range(0, n, BATCH_MESSAGES):
                    chunk = pairs_raw[start:start + BATCH_MESSAGES]
                    fast = batcher.predict([(j, start + j, ts, rd) for j, ((ts, rd), _) in enumerate(chunk)])
                    measured = batcher.measured([(j, start + j, ts, rm) for j, (_, (ts, rm)) in enumerate(chunk)],
                                                m_layout)
                    for j in range(len(chunk)):
                        hit = fast[j]
                        meas = measured[j]
                        validator.compare(MessageRow(start + j, 0, 0, '', 'compared'), hit.grid, hit.total,
                                          meas.spectrum.values, pred_energy=hit.energy, meas_energy=meas.energy)
                validator.flush()
                return time.perf_counter() - t0

            for run in range(args.runs):
                record('1 predict + compare (predict-only)', n, stage(False, False))
                record('2 + decode (CDR -> numpy views)', n, stage(True, False))
                record('3 + encode (precomputed layout)', n, stage(True, True))
                record('3b batched, as validate (bag/batch.py)', n, batched())
                for name, path in bags.items():
                    for plots in (False, True):
                        out = Path(tmp) / f'out_{name}_{plots}_{run}'
                        clock['cpu'] = time.process_time()
                        t0 = time.perf_counter()
                        validate_bag(path, tyre, out, plots=plots, warn=print)
                        label = f'4 end to end, {name}, {"with" if plots else "no"} plots'
                        record(label, n, time.perf_counter() - t0)
                        # Not kept: a dozen predictions bags of 300 MB would make the later runs pay the
                        # first touch of fresh memory (bench_drop_behind.py measures kept outputs).
                        shutil.rmtree(out)
                out = Path(tmp) / f'out_small_{run}'
                t0 = time.perf_counter()
                validate_bag(small, tyre, out, plots=False, warn=print)
                fixed.append(time.perf_counter() - t0)
                shutil.rmtree(out)
    load = os.getloadavg()
    print(f'bags in {args.dir or tempfile.gettempdir()}; predictions dropped from the page cache behind the writer: '
          f'{"yes" if drop_behind.enabled() else "no (TYRE_WAVE_DROP_BEHIND=0)"} (bench_drop_behind.py compares)')
    print(f'1024 bins, {n} distinct spectra, {args.runs} runs; transfer function computed once in '
          f'{first * 1e3:.0f} ms (then cached; end to end includes it); load average {load[0]:.1f} '
          f'{load[1]:.1f} {load[2]:.1f} on {os.cpu_count()} CPUs')
    print(f'{"spectra/s":44s} {"wall best":>10s} {"median":>8s} {"CPU best":>10s} {"median":>8s}')
    for label, values in rates.items():
        cpu = cpu_rates[label]
        print(f'{label:44s} {max(values):10.0f} {statistics.median(values):8.0f} {max(cpu):10.0f} '
              f'{statistics.median(cpu):8.0f}')
    per_bag = statistics.median(fixed)
    e2e = max(rates['4 end to end, mcap, no plots'])
    print(f'per-bag cost (validate of a {SMALL}-message MCAP bag, no plots, its own transfer function): median '
          f'{per_bag * 1e3:.0f} ms, min {min(fixed) * 1e3:.0f} ms; the best mcap end-to-end run without it: '
          f'{n / (n / e2e - per_bag):.0f} spectra/s')
    for kind, table in (('wall', rates), ('CPU', cpu_rates)):
        core = table['1 predict + compare (predict-only)']
        for name in ('sqlite3', 'mcap'):
            e2e = table[f'4 end to end, {name}, no plots']
            ratios = [e / c for e, c in zip(e2e, core, strict=True)]
            print(f'{kind}: end to end ({name}, no plots) / predict-only of the same run: best {max(ratios):.2f}, '
                  f'median {statistics.median(ratios):.2f}')


if __name__ == '__main__':
    from tyre_wave_ros.process import allocator

    allocator.keep_freed_memory()     # as the node and the CLI do (TYRE_WAVE_KEEP_FREED_MEMORY=0: glibc's default)
    print(allocator.describe())
    main()
