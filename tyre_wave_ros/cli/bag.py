"""Bag subcommands of ``tyre-wave``: ``make-example-bag``, ``validate`` (no ROS graph) and ``replay`` (rclpy).

The heavy modules (rosbags, matplotlib, rclpy) are imported inside the
handlers, so ``tyre-wave --help`` stays fast and ``validate`` never loads rclpy.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ..core.outputs import check_outputs
from .arguments import MAX_SEED, MAX_WAIT_S, CliError, seconds, whole_number

__all__ = ['register']

STORAGE_CHOICES = ('sqlite3', 'mcap')


@contextmanager
def _bag_dependencies() -> Iterator[None]:
    """Turn a missing or broken dependency of the bag tools (rosbags, rclpy, matplotlib) into a :class:`CliError`."""
    try:
        yield
    except ImportError as exc:
        raise CliError(f'this subcommand needs {exc.name or "a module"}, which is not importable here ({exc}); '
                       'install the pinned requirements (make setup)') from None


def _progress_enabled(args: argparse.Namespace) -> bool:
    if args.progress is not None:
        return args.progress
    return sys.stderr.isatty()


def _cmd_make_example_bag(args: argparse.Namespace) -> int:
    from .model import load_config

    with _bag_dependencies():
        from ..bag.errors import BagError
        from ..bag.example import ExampleSettings, write_example_bag

    check_outputs(args.out, [('--config', args.config)], option='OUT')
    try:
        settings = ExampleSettings(messages=args.messages, bins=args.bins, seed=args.seed)
    except BagError as exc:
        raise CliError(str(exc)) from None
    tyre = load_config(args.config)
    try:
        path = write_example_bag(args.out, tyre, storage=args.storage, settings=settings)
    except BagError as exc:
        raise CliError(str(exc)) from None
    except (ValueError, ArithmeticError) as exc:   # the model has no answer for this tyre
        raise CliError(f'the model cannot compute the example for this tyre: {exc}') from None
    print(path)
    return 0


def _cmd_validate(args: argparse.Namespace) -> int:
    from .fit import band_config, band_options
    from .model import load_config

    with _bag_dependencies():
        from ..bag.errors import BagError
        from ..bag.outputs import INPUT_BAG, output_names, recording
        from ..bag.validate import validate_bag
        from ..bag.validate_psd import is_psd_topic, validate_psd_bag

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CliError(f'--out {args.out} is a file; give a folder for the report (created if needed)')
    check_outputs(args.out, [(INPUT_BAG, recording(args.bag)), ('--config', args.config),
                             ('--uncertainty', args.uncertainty)], names=output_names(not args.no_plots))
    tyre = load_config(band_config(args))
    from ..bag.time_samples import is_samples_topic

    if is_samples_topic(args.bag, args.topic):      # DisplacementSamples input: the time-domain validation
        from .time_response import validate_samples

        return validate_samples(args, tyre)
    options = band_options(args, tyre)
    validate = validate_psd_bag if is_psd_topic(args.bag, args.topic) else validate_bag   # DisplacementPsd input
    made: list = []

    def bands(result):  # noqa: ANN001, ANN202 (a ValidationResult, a ValidationBands)
        from ..bag.report import validation_bands

        made.append(validation_bands(
            result, tyre, options.uncertainty, options.confidence, summary=options.summary(),
            monte_carlo=(lambda response: options.monte_carlo(response, tyre))
            if options.method == 'montecarlo' else None))
        return made[-1]

    from ..model.uncertainty import UncertaintyError

    try:       # SIGTERM (cli.main) cleans up the partial outputs as Ctrl-C does
        result = validate(args.bag, tyre, args.out, topic=args.topic, measured_topic=args.measured_topic,
                          storage=args.storage, strict=args.strict, overwrite=args.overwrite,
                          progress=_progress_enabled(args), plots=not args.no_plots,
                          prediction_bands=bands if options is not None else None)
    except (BagError, UncertaintyError) as exc:
        raise CliError(str(exc)) from None
    except OSError as exc:
        raise CliError(f'cannot write the report into {args.out}: {exc.strerror or exc}') from None
    counts = result.counts()
    overall = result.overall()
    line = (f'{counts["inputs"]} messages: {counts["compared"]} compared, {counts["predicted_only"]} predicted only, '
            f'{counts["skipped"]} skipped')
    if overall.get('compared_messages'):
        line += (f'; overall level difference {overall["level_diff_db"]:+.3f} dB, third-octave rms '
                 f'{overall["band_diff_rms_db"]:.3f} dB')
    print(line)
    if made:
        from .fit import warn

        limits = made[-1]
        warn(limits.warnings)
        print(f'predicted overall level {limits.overall_level_db:.3f} dB re 1 N^2, {100 * options.confidence:g} % '
              f'band {limits.overall_lower_db:.3f} .. {limits.overall_upper_db:.3f} dB ({options.method})')
    print(f'report: {args.out}/report.md')
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    with _bag_dependencies():
        from ..bag.errors import BagError
        from ..bag.replay import ReplayFailed, replay_bag

    try:
        summary = replay_bag(args.bag, topic=args.topic, rate=args.rate, loop=args.loop, start_s=args.start,
                             duration_s=args.duration, namespace=args.namespace, record_out=args.record_out,
                             storage=args.storage, wait_s=args.wait, answer_timeout_s=args.answer_timeout,
                             window=args.window, strict=args.strict, progress=_progress_enabled(args),
                             clock_hz=args.clock_hz if args.clock else None)
    except BagError as exc:
        raise CliError(str(exc)) from None
    except ReplayFailed as exc:
        print(f'tyre-wave replay: check failed: {exc}', file=sys.stderr)
        return 1
    print(summary)
    return 0


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a finite number >= 0, got {text!r}') from None
    if not value >= 0 or value == float('inf'):
        raise argparse.ArgumentTypeError(f'expected a finite number >= 0, got {text}')
    return value


#: Longest ``replay --start`` and ``--duration``, seconds (about 31 years; nanosecond stamps span 292).
MAX_BAG_SECONDS = 1e9
#: Most ``replay --window``: the depth of replay's topics (``bag.replay.QOS_DEPTH``, the node's ``qos_depth``);
#: more answers outstanding than that would be dropped by the history.
MAX_WINDOW = 1000
#: Most bins in all of ``make-example-bag`` (``bag.example.MAX_TOTAL_BINS``), for the help.
MAX_EXAMPLE_BINS = 100_000_000


#: ``replay --clock`` rates, Hz (``bag.replay.CLOCK_HZ`` and its bounds): the default of ``ros2 bag play --clock``.
CLOCK_HZ = 40.0
CLOCK_HZ_RANGE = (0.1, 1000.0)


def _clock_hz(text: str) -> float:
    lo, hi = CLOCK_HZ_RANGE
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a rate in Hz from {lo:g} to {hi:g}, got {text!r}') from None
    if not lo <= value <= hi:
        raise argparse.ArgumentTypeError(f'expected a rate in Hz from {lo:g} to {hi:g}, got {text}')
    return value


def _add_progress(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument('--progress', dest='progress', action='store_true', default=None,
                   help='show the progress bar on stderr (default: only when stderr is a terminal)')
    g.add_argument('--no-progress', dest='progress', action='store_false', help='never show the progress bar')


def register(sub: argparse._SubParsersAction) -> None:
    """Add the bag subcommands to ``tyre-wave``."""
    config_help = 'tyre parameter file (ROS 2 parameter YAML); default: the embedded default tyre'

    p = sub.add_parser(
        'make-example-bag', help='write a SYNTHETIC example bag (road displacement in, "measured" hub force out)',
        description='Write a synthetic, clearly labelled rosbag2 recording: an ISO 8608 class B road displacement '
                    'spectrum at the contact patch on /contact_patch/displacement_spectrum and the hub force of a '
                    'perturbed tyre (pressure +15 %, side-wall shear modulus +20 %) plus 2 % noise on '
                    '/hub/force_spectrum_measured_synthetic. See docs/bags.md.')
    p.add_argument('out', metavar='OUT', help='new bag folder (must not exist)')
    p.add_argument('--storage', choices=STORAGE_CHOICES, default='sqlite3', help='storage plugin (default: sqlite3)')
    p.add_argument('--config', metavar='FILE', help=f'nominal tyre: {config_help}')
    p.add_argument('--messages', type=whole_number(1, 1_000_000), default=300, metavar='N',
                   help='number of spectra, one every 0.1 s (default: 300; at most 1000000, and at most '
                        f'{MAX_EXAMPLE_BINS} bins in all, about 13 GB)')
    p.add_argument('--bins', type=whole_number(1, 1_000_000), default=1024, metavar='N',
                   help='frequency bins of 3.125 Hz each, from 3.125 Hz (default: 1024, up to 3.2 kHz; at most '
                        '1000000)')
    p.add_argument('--seed', type=whole_number(0, MAX_SEED), default=2006,
                   help='random seed, a whole number >= 0 (default: 2006)')
    p.set_defaults(handler=_cmd_make_example_bag)

    p = sub.add_parser(
        'validate', help='predict hub forces for a bag of displacement spectra and compare with measurements',
        description='Read DisplacementSpectrum messages (or Float64MultiArray, docs/bags.md; or DisplacementPsd with '
                    'a measured HubForcePsd topic, docs/signal.md; or DisplacementSamples with a measured '
                    'HubForceSamples topic: rms error, coherence and third-octave levels, docs/time_domain.md) from '
                    'a bag, predict '
                    'the hub force with the model, write the predictions as a new bag (same stamps) and a report '
                    '(level errors in dB, overall and in third-octave bands 20 Hz - 3.15 kHz; CSV; PNG plots) '
                    'into DIR. No ROS graph needed. Malformed messages are skipped and counted (see --strict).')
    p.add_argument('bag', metavar='BAG', help='rosbag2 bag (folder, or a single .db3/.mcap file)')
    p.add_argument('--config', metavar='FILE', help=config_help)
    p.add_argument('--topic', default='/contact_patch/displacement_spectrum', metavar='T',
                   help='displacement topic (default: /contact_patch/displacement_spectrum)')
    p.add_argument('--measured-topic', metavar='T',
                   help='measured HubForceSpectrum topic; default: /hub/force_spectrum_measured_synthetic if '
                        'present, else predictions only')
    p.add_argument('--out', required=True, metavar='DIR', help='output folder (created if needed)')
    p.add_argument('--storage', choices=STORAGE_CHOICES, help='storage of the predictions bag (default: as the input)')
    p.add_argument('--strict', action='store_true', help='stop at the first malformed message (exit code 2)')
    p.add_argument('--overwrite', action='store_true', help='replace an existing DIR/predictions bag')
    p.add_argument('--no-plots', action='store_true', help='skip the PNG plots')
    _add_progress(p)
    from .fit import add_band_arguments

    add_band_arguments(p)
    p.set_defaults(handler=_cmd_validate)

    p = sub.add_parser(
        'replay', help="publish a bag's displacement spectra to the running node; check and record its answers",
        description="Publish the DisplacementSpectrum messages of a bag on the node's input topic "
                    '(contact_patch/displacement_spectrum in --namespace) with their recorded timing scaled by '
                    '--rate, wait for the node, and check that every message sent got exactly one '
                    'HubForceSpectrum answer on hub/force_spectrum (exit code 1 if not). --record-out writes the '
                    'inputs sent and the answers into a new bag.')
    p.add_argument('bag', metavar='BAG', help='rosbag2 bag (folder, or a single .db3/.mcap file)')
    p.add_argument('--topic', default='/contact_patch/displacement_spectrum', metavar='T',
                   help='topic to read from the bag (default: /contact_patch/displacement_spectrum)')
    p.add_argument('--namespace', default='', metavar='NS', help="the node's namespace (default: none)")
    p.add_argument('--rate', type=_non_negative, default=1.0, metavar='R',
                   help='time scale of the recorded timing (2 = twice as fast); 0 = as fast as the node answers '
                        '(default: 1)')
    p.add_argument('--loop', action='store_true', help='start again at the end until interrupted (no answer check)')
    p.add_argument('--start', type=seconds(MAX_BAG_SECONDS, why='about 31 years'), default=0.0, metavar='S',
                   help=f'skip the first S seconds of the bag (default: 0; at most {MAX_BAG_SECONDS:g})')
    p.add_argument('--duration', type=seconds(MAX_BAG_SECONDS, why='about 31 years'), metavar='D',
                   help=f'replay only D seconds (default: all; at most {MAX_BAG_SECONDS:g})')
    p.add_argument('--record-out', metavar='BAG', help='record the inputs sent and the answers into this new bag')
    p.add_argument('--storage', choices=STORAGE_CHOICES, default='sqlite3',
                   help='storage of --record-out (default: sqlite3)')
    p.add_argument('--wait', type=seconds(), default=30.0, metavar='S',
                   help=f'seconds to wait for the node to appear (default: 30; at most {MAX_WAIT_S:g}, a day)')
    p.add_argument('--answer-timeout', type=seconds(), default=10.0, metavar='S',
                   help='seconds to wait for outstanding answers after the last message (default: 10; at most '
                        f'{MAX_WAIT_S:g})')
    p.add_argument('--window', type=whole_number(1, MAX_WINDOW, 'the depth of the topics\' history'),
                   default=8, metavar='N',
                   help='with --rate 0: at most N messages awaiting an answer (default: 8; at most '
                        f'{MAX_WINDOW}, the depth of the topics\' history, beyond which answers are lost)')
    p.add_argument('--strict', action='store_true', help='stop at the first malformed message (exit code 2)')
    p.add_argument('--clock', action='store_true',
                   help="publish the bag's record time on /clock (rosgraph_msgs/Clock) for nodes started with "
                        '-p use_sim_time:=true: before each message, and --clock-hz times a second between them')
    p.add_argument('--clock-hz', type=_clock_hz, default=CLOCK_HZ, metavar='HZ',
                   help=f'with --clock: how often a second the time is published between messages (default: '
                        f'{CLOCK_HZ:g}, as ros2 bag play --clock; {CLOCK_HZ_RANGE[0]:g} to {CLOCK_HZ_RANGE[1]:g})')
    _add_progress(p)
    p.set_defaults(handler=_cmd_replay, ros_signals=True)
