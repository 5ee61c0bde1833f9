"""``tyre-wave campaign``: validate many bags on Dask (see :mod:`tyre_wave_ros.campaign.bags` and docs/campaign.md).

Exit codes: 0 every bag validated, 1 some bag failed (its row in campaign.csv
says why; the others are reported as usual), 2 bad arguments or an unusable
cluster, 130 interrupted by SIGINT (Ctrl-C), 143 by SIGTERM (both write the
report of what is done and stop the cluster; a re-run with the same --out resumes).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .arguments import CliError, local_workers

__all__ = ['register']


def _cmd_campaign(args: argparse.Namespace) -> int:
    from ..bag.errors import BagError
    from ..bag.outputs import INPUT_BAG, recording
    from ..campaign.bags import REPORT_FILES, BagJob, find_bags, run_campaign
    from ..campaign.engine import EngineError, check_scheduler_address
    from ..core.outputs import check_outputs
    from .model import load_config

    tyre = load_config(args.config)
    out = Path(args.out).resolve()
    if out.exists() and not out.is_dir():
        raise CliError(f'--out {args.out}: exists and is not a folder')
    made: list[Path] = []
    try:
        if args.scheduler is not None:
            check_scheduler_address(args.scheduler)
        bags = find_bags(args.bags, exclude=out)
        # Before anything is written: OUT, OUT/<bag name>/ and the report must stay out of every recording.
        check_outputs(args.out, [(INPUT_BAG, recording(bag)) for bag, _ in bags] + [('--config', args.config)],
                      names=[name for _, name in bags] + list(REPORT_FILES))
        made = _make_folder(out)
        jobs = [BagJob(str(bag), name, str(out), tyre, topic=args.topic, measured_topic=args.measured_topic,
                       plots=not args.no_plots) for bag, name in bags]
        progress = args.progress if args.progress is not None else sys.stderr.isatty()
        # SIGTERM (a batch system, kill) is Terminated here (cli.main): the campaign stops as on Ctrl-C.
        result = run_campaign(jobs, out, workers=args.workers, scheduler=args.scheduler,
                              overwrite=args.overwrite, progress=progress, report_plots=not args.no_plots,
                              dashboard_address=args.dashboard)
    except (BagError, EngineError) as exc:
        _remove_if_empty(made)
        raise CliError(str(exc)) from None
    except OSError as exc:    # the campaign's own report (each bag's outputs are complete or absent, validate's rule)
        _remove_if_empty(made)
        raise CliError(f'cannot write the campaign report into {args.out} ({exc.strerror or exc}); the bags '
                       'validated so far are complete there, and a re-run resumes') from None
    failed = len(result.failed)
    print(f'{len(result.rows)} bags: {len(result.rows) - failed} validated, {failed} failed, '
          f'{result.reused} reused; {result.seconds:.1f} s')
    print(f'report: {out / "campaign.md"}')
    return 1 if failed else 0


def _make_folder(out: Path) -> list[Path]:
    """Create ``out`` and its missing parents; return the folders created, deepest first."""
    made = []
    p = out
    while not p.exists() and p.parent != p:
        made.append(p)
        p = p.parent
    out.mkdir(parents=True, exist_ok=True)
    return made


def _remove_if_empty(folders: list[Path]) -> None:
    """Remove the folders :func:`_make_folder` created, as far as nothing was written into them."""
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:
            return


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``campaign`` to ``tyre-wave``."""
    p = sub.add_parser(
        'campaign', help='validate many bags in parallel on Dask (local processes or an existing cluster)',
        description='Validate every bag (as "tyre-wave validate" does, one Dask task per bag) into OUT/<name>/ '
                    'and write OUT/campaign.csv (one row per bag), OUT/campaign.md and plots. A folder argument is '
                    'searched for bags. A bag that fails is a row with its error and the campaign goes on (exit '
                    'code 1). A re-run with the same --out skips the bags done before (resume). '
                    'See docs/campaign.md.')
    p.add_argument('bags', nargs='+', metavar='BAG_OR_DIR',
                   help='rosbag2 bag folders, single .db3/.mcap files, or folders to search for them')
    p.add_argument('--config', metavar='FILE',
                   help='tyre parameter file (ROS 2 parameter YAML); default: the embedded default tyre')
    p.add_argument('--out', required=True, metavar='DIR', help='output folder (created if needed)')
    g = p.add_mutually_exclusive_group()
    g.add_argument('--workers', type=local_workers, metavar='N',
                   help='local worker processes, at most two per CPU (default: the number of CPUs)')
    g.add_argument('--scheduler', metavar='ADDRESS',
                   help='run on an existing Dask cluster, e.g. tcp://host:8786 (started with "dask scheduler" and '
                        '"dask worker"); its workers must see the bags and DIR under the same absolute paths')
    p.add_argument('--topic', default='/contact_patch/displacement_spectrum', metavar='T',
                   help='displacement topic (default: /contact_patch/displacement_spectrum)')
    p.add_argument('--measured-topic', metavar='T',
                   help='measured HubForceSpectrum topic; default: /hub/force_spectrum_measured_synthetic if '
                        'present, else predictions only')
    p.add_argument('--overwrite', action='store_true', help='recompute bags whose results exist in DIR')
    p.add_argument('--no-plots', action='store_true', help='no PNG plots (per bag and for the campaign)')
    p.add_argument('--dashboard', nargs='?', const=':8787', default=None, metavar='ADDRESS',
                   help='serve the Dask dashboard of the local cluster (default: none; without ADDRESS :8787, or a '
                        'free port if it is taken)')
    pg = p.add_mutually_exclusive_group()
    pg.add_argument('--progress', dest='progress', action='store_true', default=None,
                    help='show the progress bar on stderr (default: only when stderr is a terminal)')
    pg.add_argument('--no-progress', dest='progress', action='store_false', help='never show the progress bar')
    p.set_defaults(handler=_cmd_campaign)
