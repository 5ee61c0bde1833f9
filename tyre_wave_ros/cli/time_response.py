"""``tyre-wave time-response``: hub-force samples from displacement samples (a CSV or a bag), no ROS graph.

The filter is :class:`tyre_wave_ros.model.time_domain.HubForceFilter` (the
tyre's causal twin), run per stream by :class:`tyre_wave_ros.bag.time_samples.StreamFilters`
with the node's rules (state kept from chunk to chunk, a gap or a rate change
starts it again from rest).  This module also holds the samples branch of
``tyre-wave validate`` (:func:`validate_samples`), called by
:mod:`tyre_wave_ros.cli.bag` when the input topic holds DisplacementSamples.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from ..core.outputs import check_outputs, write_staged
from ..model.parameters import TyreParameters
from .arguments import CliError, check_out_folder

__all__ = ['CSV_FILE', 'DEFAULT_TOPIC', 'OUTPUT_BAG', 'PLOT_FILE', 'UNIFORM_TOLERANCE', 'register',
           'validate_samples']

DEFAULT_TOPIC = '/contact_patch/displacement_samples'
CSV_FILE = 'force_samples.csv'
PLOT_FILE = 'force_samples.png'
#: The bag of HubForceSamples written when the input is a bag.
OUTPUT_BAG = 'force_samples'
#: Largest deviation of a CSV time step from the mean step, relative to it, still taken as uniform sampling.
UNIFORM_TOLERANCE = 1e-6
#: Samples per chunk a CSV is cut into (the filter's state carries over, so this changes no number).
CSV_CHUNK = 1 << 16
_COLUMNS = ('contact_patch', 'free_belt', 'free_acoustic', 'forced_acoustic', 'circumferential', 'total')


def _csv_chunks(path: str) -> tuple[list[Any], float]:
    """Read a uniformly sampled ``time_s,displacement_m`` CSV; return its chunks and the rate (Hz)."""
    from ..bag.errors import BagError
    from ..bag.estimate import read_samples_csv
    from ..bag.time_samples import SampleChunk

    try:
        t, x = read_samples_csv(path)
    except BagError as exc:
        raise CliError(str(exc)) from None
    step = (t[-1] - t[0]) / (t.size - 1)
    off = np.abs(np.diff(t) - step)
    if not (off <= UNIFORM_TOLERANCE * step).all():
        i = int(np.argmax(~(off <= UNIFORM_TOLERANCE * step)))
        raise CliError(f'{path}: time_s must be uniformly sampled (every step within {UNIFORM_TOLERANCE:g} of the '
                       f'mean step {step:.9g} s); the step to row {i + 3} is {t[i + 1] - t[i]:.9g} s')
    bad = ~(np.abs(x) <= 1e3)
    if bad.any():
        i = int(np.argmax(bad))
        raise CliError(f'{path}: displacement_m in row {i + 2} is {x[i]!r}; expected a finite displacement within '
                       '+-1000 m')
    rate = 1.0 / step
    chunks = [SampleChunk(k, 0, round((t[0] + i * step) * 1e9), '', rate, x[i:i + CSV_CHUNK])
              for k, i in enumerate(range(0, x.size, CSV_CHUNK))]
    return chunks, rate


def _bag_chunks(path: str, topic: str) -> tuple[list[Any], str]:
    from ..bag.errors import BagError
    from ..bag.reader import Bag, bag_storage
    from ..bag.time_samples import read_displacement_samples
    from ..bag.validate import skipper

    try:
        with Bag(path) as bag:
            chunks = list(read_displacement_samples(bag, topic, skipper(path, True, print)))
        storage = bag_storage(path)
    except BagError as exc:
        raise CliError(str(exc)) from None
    if not chunks:
        raise CliError(f'bag {path}: topic {topic} has no messages')
    return chunks, storage


def _write_csv(path: Path, results: list[tuple[Any, Any]], with_frame: bool) -> None:
    with path.open('w', encoding='utf-8') as fh:
        fh.write(('frame_id,' if with_frame else '') + 'time_s,displacement_m,'
                 + ','.join(f'{c}_n' for c in _COLUMNS) + '\n')
        for chunk, samples in results:
            t = chunk.stamp_ns / 1e9 + np.arange(chunk.displacement_m.size) / chunk.sample_rate_hz
            columns = np.column_stack([t, chunk.displacement_m] + [getattr(samples, c) for c in _COLUMNS])
            prefix = f'{chunk.frame_id},' if with_frame else ''
            fh.writelines(prefix + ','.join(f'{v:.17g}' for v in row) + '\n' for row in columns)


def _plot(path: Path, results: list[tuple[Any, Any]], title: str) -> None:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    frame = results[0][0].frame_id
    mine = [(c, s) for c, s in results if c.frame_id == frame]
    t0 = mine[0][0].stamp_ns / 1e9
    t = np.concatenate([c.stamp_ns / 1e9 - t0 + np.arange(c.displacement_m.size) / c.sample_rate_hz
                        for c, _ in mine])
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    top.plot(t, 1e3 * np.concatenate([c.displacement_m for c, _ in mine]), lw=0.8)
    top.set_ylabel('displacement (mm)')
    top.set_title(title)
    for name in _COLUMNS:
        bottom.plot(t, np.concatenate([getattr(s, name) for _, s in mine]), lw=1.2 if name == 'total' else 0.7,
                    label=name)
    bottom.set_xlabel('time (s)' + (f', stream {frame}' if frame else ''))
    bottom.set_ylabel('hub force (N)')
    bottom.legend(fontsize=7, ncol=3, loc='upper right')   # a fixed corner: 'best' tests every sample
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _cmd_time_response(args: argparse.Namespace) -> int:
    from .model import load_config

    try:
        from ..bag.errors import BagError
        from ..bag.outputs import recording
        from ..bag.time_samples import SAMPLES_PREDICTED_TOPIC, StreamFilters, predict, write_force_samples_bag
        from ..model.time_domain import TimeDomainError
    except ImportError as exc:
        raise CliError(f'time-response needs {exc.name or "a module"}, which is not importable here ({exc}); '
                       'install the pinned requirements (make setup)') from None

    source = Path(args.input)
    is_csv = source.suffix.lower() == '.csv'
    check_out_folder(args.out)
    names = [CSV_FILE] + ([] if args.no_plot else [PLOT_FILE]) + ([] if is_csv else [OUTPUT_BAG])
    check_outputs(args.out, [('INPUT', recording(source) if not is_csv else source), ('--config', args.config)],
                  names=names)
    tyre = load_config(args.config)
    chunks, storage = (_csv_chunks(args.input)[0], '') if is_csv else _bag_chunks(args.input, args.topic)
    warnings: list[str] = []
    try:
        results = list(predict(chunks, StreamFilters(tyre), warnings.append))
    except TimeDomainError as exc:
        raise CliError(f'no time-domain filter for this tyre: {exc}') from None
    for text in warnings[:20]:
        print(f'tyre-wave time-response: warning: {text}')
    def write(folder: Path) -> None:
        _write_csv(folder / CSV_FILE, results, not is_csv)
        if not is_csv:
            write_force_samples_bag(folder / OUTPUT_BAG, results, storage=storage, source=str(source),
                                    topic=SAMPLES_PREDICTED_TOPIC)
        if not args.no_plot:
            _plot(folder / PLOT_FILE, results, f'tyre-wave time-response: {source.name}, {tyre.name}')

    try:
        write_staged(args.out, 'time-response', names, write)
    except BagError as exc:
        raise CliError(str(exc)) from None
    total = sum(c.displacement_m.size for c, _ in results)
    print(f'{len(results)} chunk(s), {total} samples -> {args.out}/{CSV_FILE}'
          + ('' if is_csv else f', {args.out}/{OUTPUT_BAG}') + ('' if args.no_plot else f', {args.out}/{PLOT_FILE}'))
    return 0


def validate_samples(args: argparse.Namespace, tyre: TyreParameters) -> int:
    """Run ``tyre-wave validate`` of a DisplacementSamples topic (:func:`.bag.time_samples.validate_samples_bag`)."""
    from ..bag.errors import BagError
    from ..bag.time_samples import validate_samples_bag
    from ..model.time_domain import TimeDomainError

    try:
        result = validate_samples_bag(args.bag, tyre, args.out, topic=args.topic, measured_topic=args.measured_topic,
                                      storage=args.storage, strict=args.strict, overwrite=args.overwrite)
    except BagError as exc:
        raise CliError(str(exc)) from None
    except TimeDomainError as exc:
        raise CliError(f'no time-domain filter for this tyre: {exc}') from None
    o = result.overall
    rel = 'n/a' if o['relative_rms_error'] is None else f'{o["relative_rms_error"]:.3g}'
    coherence = 'n/a' if o['coherence_mean'] is None else f'{o["coherence_mean"]:.6f}'
    print(f'{result.inputs} chunks: {result.compared} compared, {result.predicted_only} predicted only, '
          f'{result.skipped} skipped; rms error {o["rms_error_n"]:.6g} N (relative {rel}), coherence {coherence}')
    print(f'report: {args.out}/report.md')
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``time-response`` to ``tyre-wave``."""
    p = sub.add_parser(
        'time-response', help='hub-force samples (N) from displacement samples (CSV or bag): CSV, bag and plot',
        description='Run the streaming hub-force filter of the tyre (its causal twin; docs/time_domain.md) over '
                    'displacement samples: a CSV with columns time_s,displacement_m (uniformly sampled) or a bag '
                    'with a DisplacementSamples topic (one state per frame id; a gap or a rate change starts it '
                    f'again from rest). Writes DIR/{CSV_FILE} (time_s, displacement_m, every component and '
                    f'total_n; a leading frame_id column for a bag), DIR/{PLOT_FILE}, and for a bag '
                    f'DIR/{OUTPUT_BAG} (HubForceSamples on /hub/force_samples, the inputs\' stamps). Existing '
                    'outputs of these names in DIR are replaced.')
    p.add_argument('input', metavar='INPUT', help='CSV file (.csv) or rosbag2 bag (folder, .db3 or .mcap)')
    p.add_argument('--out', required=True, metavar='DIR', help='output folder (created if needed)')
    p.add_argument('--config', metavar='FILE',
                   help='tyre parameter file (ROS 2 parameter YAML); default: the embedded default tyre')
    p.add_argument('--topic', default=DEFAULT_TOPIC, metavar='T',
                   help=f'DisplacementSamples topic of a bag (default: {DEFAULT_TOPIC})')
    p.add_argument('--no-plot', action='store_true', help=f'skip {PLOT_FILE}')
    p.set_defaults(handler=_cmd_time_response)
