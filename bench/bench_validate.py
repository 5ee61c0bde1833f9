"""Throughput of ``tyre-wave validate`` in spectra per second (1024 bins), stage by stage.

Not a test: run ``.venv/bin/python bench/bench_validate.py [--messages N]`` (``make bench`` runs it).
The transfer function is computed once per grid (HubForceCache); its first
computation is reported separately.  Stages, each including the ones above it:

1. predict + compare: model prediction (``hub_force_spectrum`` of the cached
   transfer and the displacement, six components) and the error measures
   (level, 23 third-octave bands; vectorised in batches of 256) against a
   measured spectrum, on spectra already decoded in memory; twice: over all
   the distinct spectra, whose arrays are no longer in the CPU caches, and over
   32 spectra cycled, which are, as in ``validate`` where each spectrum is used
   right after it is decoded;
2. + decode: deserializing the DisplacementSpectrum and HubForceSpectrum CDR;
3. + encode: serializing the predicted HubForceSpectrum (what goes into the bag);
4. end to end: ``validate_bag`` on a synthetic bag (sqlite3 and mcap), reading,
   writing the predictions bag and the report, without and with the PNG plots.

Target: >= 20 000 spectra per second for the computation with the cached transfer.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from tyre_wave_ros.bag.example import ExampleSettings, write_example_bag
from tyre_wave_ros.bag.io import Bag, decode_displacement, decode_measured_total, hub_force_message
from tyre_wave_ros.bag.typestore import DISPLACEMENT_SPECTRUM, HUB_FORCE_SPECTRUM, typestore
from tyre_wave_ros.bag.validate import MessageRow, Validator, validate_bag
from tyre_wave_ros.model.parameters import default_tyre

TARGET = 20_000
HOT = 32


def _rate(n: int, seconds: float) -> str:
    return f'{n / seconds:10.0f} spectra/s  ({n} in {seconds:.3f} s, {1e6 * seconds / n:.1f} us each)'


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--messages', type=int, default=2000, help='spectra per stage (default: 2000)')
    parser.add_argument('--repeat', type=int, default=5, help='passes over them for stages 1-3 (default: 5)')
    args = parser.parse_args()
    n, repeat = args.messages, args.repeat
    tyre = default_tyre()
    store = typestore()
    with tempfile.TemporaryDirectory() as tmp:
        bag_path = write_example_bag(Path(tmp) / 'bench', tyre, 'sqlite3', ExampleSettings(messages=n, bins=1024))
        write_example_bag(Path(tmp) / 'bench_mcap', tyre, 'mcap', ExampleSettings(messages=n, bins=1024))
        with Bag(bag_path) as bag:
            d_topic = bag.topic('/contact_patch/displacement_spectrum', (DISPLACEMENT_SPECTRUM,))
            m_topic = bag.topic('/hub/force_spectrum_measured_synthetic', (HUB_FORCE_SPECTRUM,))
            raws = {d_topic.name: [], m_topic.name: []}
            for t, _, ts, raw in bag.messages([d_topic, m_topic]):
                raws[t.name].append((ts, bytes(raw)))
            disp = [decode_displacement(bag, d_topic.msgtype, r, ts, i)
                    for i, (ts, r) in enumerate(raws[d_topic.name])]
            meas = [decode_measured_total(bag, m_topic.msgtype, r, ts, i)
                    for i, (ts, r) in enumerate(raws[m_topic.name])]

            validator = Validator(tyre)
            t0 = time.perf_counter()
            grid = validator.grid(disp[0].frequency_hz)
            first = time.perf_counter() - t0
            print(f'1024 bins, {n} distinct spectra, {repeat} passes; transfer function computed once in '
                  f'{first * 1e3:.0f} ms (then cached)')

            def stage1(pairs: list, passes: int) -> float:
                t0 = time.perf_counter()
                for _ in range(passes):
                    for s, m in pairs:
                        pred = validator.predict(s, validator.grid(s.frequency_hz))
                        validator.compare(MessageRow(s.index, 0, 0, '', 'compared'), grid, pred.total, m.values)
                validator.flush()
                return time.perf_counter() - t0

            pairs = list(zip(disp, meas, strict=True))
            core = stage1(pairs, repeat)
            print(f'1 predict + compare          {_rate(n * repeat, core)}  ({n} distinct spectra, memory-bound)')
            hot = pairs[:HOT]
            hot_passes = max(1, n * repeat // len(hot))
            core_hot = stage1(hot, hot_passes)
            print(f'1 predict + compare, hot     {_rate(len(hot) * hot_passes, core_hot)}  ({len(hot)} spectra '
                  'cycled, in cache as when each is used right after decoding)')

            t0 = time.perf_counter()
            for _ in range(repeat):
                for i, ((ts, rd), (_, rm)) in enumerate(zip(raws[d_topic.name], raws[m_topic.name], strict=True)):
                    s = decode_displacement(bag, d_topic.msgtype, rd, ts, i)
                    m = decode_measured_total(bag, m_topic.msgtype, rm, ts, i)
                    pred = validator.predict(s, validator.grid(s.frequency_hz))
                    validator.compare(MessageRow(i, 0, 0, '', 'compared'), grid, pred.total, m.values)
            validator.flush()
            decode = time.perf_counter() - t0
            print(f'2 + decode (CDR -> arrays)   {_rate(n * repeat, decode)}')

            t0 = time.perf_counter()
            for _ in range(repeat):
                for i, ((ts, rd), (_, rm)) in enumerate(zip(raws[d_topic.name], raws[m_topic.name], strict=True)):
                    s = decode_displacement(bag, d_topic.msgtype, rd, ts, i)
                    m = decode_measured_total(bag, m_topic.msgtype, rm, ts, i)
                    pred = validator.predict(s, validator.grid(s.frequency_hz))
                    validator.compare(MessageRow(i, 0, 0, '', 'compared'), grid, pred.total, m.values)
                    store.serialize_cdr(hub_force_message(s.stamp_ns, s.frame_id, pred, store), HUB_FORCE_SPECTRUM)
            validator.flush()
            encode = time.perf_counter() - t0
            print(f'3 + encode (arrays -> CDR)   {_rate(n * repeat, encode)}')

        for name, path in (('sqlite3', bag_path), ('mcap', Path(tmp) / 'bench_mcap')):
            for plots in (False, True):
                out = Path(tmp) / f'out_{name}_{plots}'
                t0 = time.perf_counter()
                validate_bag(path, tyre, out, plots=plots, warn=print)
                total = time.perf_counter() - t0
                label = f'4 end to end, {name}, {"with" if plots else "no"} plots'
                print(f'{label:29s}{_rate(n, total)}  (includes the first transfer computation)')
    for label, rate in (('distinct spectra', n * repeat / core), ('hot spectra', len(hot) * hot_passes / core_hot)):
        verdict = 'meets' if rate >= TARGET else 'misses'
        print(f'stage 1 ({label}): {rate:.0f} spectra/s {verdict} the target of {TARGET} spectra/s')


if __name__ == '__main__':
    main()
