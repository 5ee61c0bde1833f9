"""``tyre-wave campaign``: validate many bags on Dask, one task per bag, and report across the campaign.

Each bag is one Dask task that calls :func:`~tyre_wave_ros.bag.validate.validate_bag`,
the function behind ``tyre-wave validate``, and writes ``OUT/<name>/`` exactly as
``tyre-wave validate BAG --out OUT/<name>`` would.  The task also writes
``OUT/<name>/campaign_row.json`` (its row of the campaign table), atomically and
last: a folder with that file is complete, and a re-run with the same ``--out``
skips it (resume); ``--overwrite`` recomputes it.

Faults: a bag that cannot be validated (corrupt, foreign, no such topic) is a
row with its ``error``, and the campaign goes on.  A worker that dies while it
runs a task loses nothing: the scheduler gives the task to another worker
(Dask's ``distributed.scheduler.allowed-failures``, 3 by default, bounds how
often); the task's output is written as above, so a half-written folder of a
dead worker is simply overwritten by the rerun.

The campaign table ``campaign.csv`` (one row per bag), ``campaign.md`` and the
plots are written atomically (temporary file, then rename); the CSV after every
finished bag, so an interrupted campaign still has a valid table of what is done.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..bag.errors import BagError
from ..bag.plots import PLOT_MODULES
from ..bag.progress import Progress
from ..bag.validate import DEFAULT_INPUT_TOPIC
from ..core.errors import TyreWaveError
from ..core.safe_files import file_kind
from ..model.parameters import TyreParameters
from ..process.shutdown_signals import Terminated
from ..signal.bands import third_octave_bands

__all__ = ['REPORT_FILES', 'ROW_FILE', 'BagJob', 'CampaignResult', 'find_bags', 'run_bag', 'run_campaign',
           'write_campaign_report']

#: The row of a bag in its output folder; present only when the folder is complete.
ROW_FILE = 'campaign_row.json'
#: What a campaign writes into its output folder besides one folder per bag (the plots with plots on).
REPORT_FILES = ('campaign.csv', 'campaign.md', 'campaign_level_error.png', 'campaign_bands.png')
BAG_SUFFIXES = ('.db3', '.mcap')
BANDS = third_octave_bands()
BAND_COLUMNS = tuple(f'band_{name}_hz_db' for name in BANDS.nominal)
COLUMNS = ('bag', 'output', 'messages', 'compared', 'skipped', 'overall_level_error_db', *BAND_COLUMNS,
           'worker', 'seconds', 'error')
#: Warnings of a bag passed back to the client (the rest are counted).
MAX_WARNINGS = 5
#: Seconds the client waits for the report's plots from the cluster (far more than they take) before drawing them
#: itself: an existing cluster may have no worker left, and Dask would wait for one without end.
REPORT_PLOTS_TIMEOUT_S = 60.0


@dataclass(frozen=True)
class BagJob:
    """One task: validate ``bag`` into ``out_dir/output`` (absolute paths, as the workers must see them)."""

    bag: str
    output: str
    out_dir: str
    tyre: TyreParameters
    topic: str = DEFAULT_INPUT_TOPIC
    measured_topic: str | None = None
    plots: bool = True

    def settings(self) -> dict[str, Any]:
        """Return what decides the result of the bag (compared on resume with the settings of the folder's row)."""
        tyre = json.dumps(self.tyre.to_flat(), sort_keys=True, default=str)
        return {'bag': self.bag, 'topic': self.topic, 'measured_topic': self.measured_topic,
                'tyre_sha256': hashlib.sha256(tyre.encode()).hexdigest()}


# --- finding bags --------------------------------------------------------------------------------


def _is_bag_folder(path: Path) -> bool:
    return (path / 'metadata.yaml').is_file()


def _search(root: Path, exclude: Path | None) -> list[Path]:
    """Bags under ``root``: folders with metadata.yaml (not searched further), and loose .db3/.mcap files."""
    found: list[Path] = []
    for dirpath, dirnames, filenames in os.walk(root):
        here = Path(dirpath)
        if exclude is not None and here.resolve() == exclude:
            dirnames[:] = []
            continue
        if here != root and _is_bag_folder(here):
            found.append(here)
            dirnames[:] = []
            continue
        dirnames[:] = sorted(d for d in dirnames if not d.startswith('.'))
        found += [here / f for f in sorted(filenames) if f.endswith(BAG_SUFFIXES) and not f.startswith('.')]
    return sorted(found)


def find_bags(arguments: Sequence[str | Path], exclude: str | Path | None = None) -> list[tuple[Path, str]]:
    """Return ``[(bag path, output name)]`` for the command-line arguments, in a stable order.

    A rosbag2 folder (with ``metadata.yaml``) or a single ``.db3``/``.mcap``
    file is a bag named after its folder or file stem.  Any other folder is
    searched recursively (hidden folders and ``exclude``, the output folder,
    are skipped); a bag found there is named after its path below that folder,
    with ``__`` for the separators (``speed_80/run1`` -> ``speed_80__run1``).

    Raises
    ------
    BagError
        A path that does not exist, a folder holding no bag, a file that is
        not a bag, or two bags that would write the same output folder.
    """
    ex = Path(exclude).resolve() if exclude is not None else None
    bags: list[tuple[Path, str]] = []
    for arg in arguments:
        path = Path(arg)
        if not path.exists():
            raise BagError(f'bag {path}: no such file or folder')
        if not (path.is_file() or path.is_dir()):
            raise BagError(f'bag {path}: {file_kind(path.stat().st_mode)}, not a bag (expected a rosbag2 folder or '
                           'a .db3/.mcap file)')
        if path.is_file():
            if not path.name.endswith(BAG_SUFFIXES):
                raise BagError(f'bag {path}: not a bag (expected a rosbag2 folder or a .db3/.mcap file)')
            bags.append((path, path.stem))
        elif _is_bag_folder(path):
            bags.append((path, path.resolve().name))
        else:
            found = _search(path, ex)
            if not found:
                raise BagError(f'{path}: no bag in this folder (rosbag2 folders with metadata.yaml, '
                               '.db3 or .mcap files)')
            for bag in found:
                rel = bag.relative_to(path)
                name = '__'.join(rel.parent.parts + ((rel.stem if bag.is_file() else rel.name),))
                bags.append((bag, name))
    seen: dict[Path, str] = {}
    names: dict[str, Path] = {}
    unique: list[tuple[Path, str]] = []
    for bag, name in bags:
        key = bag.resolve()
        if key in seen:
            continue   # named twice (a folder and a bag inside it): validate once
        if name in names:
            raise BagError(f'bags {names[name]} and {bag} would both write the output folder {name!r}; '
                           'give their parent folders instead (names then include the sub-folders)')
        seen[key] = name
        names[name] = bag
        unique.append((key, name))
    return unique


# --- one bag (runs on a worker) ---------------------------------------------------------------------


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f'local pid {os.getpid()}'


def _atomic_write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename.

    Not forced to disk (no ``fsync``): on ext4 (``data=ordered``) forcing one small
    file flushes every file written before it, i.e. the bag's whole output folder,
    and every bag waited for its folder to reach the disk.  The rename alone keeps
    the file whole through anything short of a power failure.
    """
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f'.{path.name}.', suffix='.tmp')
    try:
        with os.fdopen(fd, 'w', encoding='utf-8', newline='') as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _number(value: Any) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


_WORKER_CACHE: list[Any] = []


def _worker_cache() -> Any:
    """Return this process's HubForceCache: the bags of a campaign share one grid, so one transfer per worker."""
    if not _WORKER_CACHE:
        from ..model.evaluation import HubForceCache

        _WORKER_CACHE.append(HubForceCache(maxsize=8))
    return _WORKER_CACHE[0]


def run_bag(job: BagJob) -> dict[str, Any]:
    """Validate one bag as ``tyre-wave validate`` does; return its campaign row (never raises for a bad bag).

    Writes ``<out_dir>/<output>/`` (predictions bag, report, CSV, plots) and, last
    and atomically, ``campaign_row.json`` with the row and the settings.  A
    failed bag gets a row with ``error`` and no ``campaign_row.json``, so a
    re-run tries it again.
    """
    from ..bag.validate import validate_bag  # the same function as `tyre-wave validate`

    start = time.monotonic()
    target = Path(job.out_dir) / job.output
    row: dict[str, Any] = {'bag': job.bag, 'output': job.output, 'worker': _worker_name(), 'error': ''}
    warnings: list[str] = []
    marker = target / ROW_FILE
    try:
        marker.unlink(missing_ok=True)   # the folder is incomplete from now until the new row is written
        result = validate_bag(job.bag, job.tyre, target, topic=job.topic, measured_topic=job.measured_topic,
                              overwrite=True, progress=False, warn=warnings.append, plots=job.plots,
                              cache=_worker_cache())
        counts = result.counts()
        overall = result.overall()
        bands = overall.get('band_diff_db', {})
        row.update({'messages': counts['inputs'], 'compared': counts['compared'], 'skipped': counts['skipped'],
                    'overall_level_error_db': _number(overall.get('level_diff_db'))})
        row.update({col: bands.get(name) for col, name in zip(BAND_COLUMNS, BANDS.nominal, strict=True)})
    except TyreWaveError as exc:         # BagError, a failed write (OutputWriteError) ...: their one line
        row['error'] = str(exc)
    except Exception as exc:  # noqa: BLE001 (a foreign or damaged bag may fail anywhere; the campaign goes on)
        row['error'] = f'bag {job.bag}: {type(exc).__name__}: {exc}'.replace('\n', ' ')
    row['seconds'] = time.monotonic() - start
    row['warnings'] = len(warnings)
    row['first_warnings'] = warnings[:MAX_WARNINGS]
    if not row['error']:
        try:
            _atomic_write(marker, json.dumps({'row': row, 'settings': job.settings()}, indent=1) + '\n')
        except OSError as exc:
            row['error'] = f'cannot write {marker}: {exc.strerror or exc}'
    return row


def read_done(job: BagJob) -> dict[str, Any] | None:
    """Return the row of a complete earlier result of ``job``, or None if there is none.

    Raises
    ------
    BagError
        The folder holds the result of other settings (another bag, tyre or topic).
    """
    marker = Path(job.out_dir) / job.output / ROW_FILE
    try:
        data = json.loads(marker.read_text(encoding='utf-8'))
        row, settings = data['row'], data['settings']
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, TypeError):
        return None   # unreadable: treated as incomplete, recomputed
    if settings != job.settings():
        changed = ', '.join(k for k in job.settings() if settings.get(k) != job.settings()[k])
        raise BagError(f'{marker.parent}: holds the result of other settings ({changed} differ); '
                       'use --overwrite or another --out folder')
    return row


# --- the campaign (client side) -----------------------------------------------------------------------


@dataclass
class CampaignResult:
    """The rows of a campaign, in the order of the bags, and what happened."""

    rows: list[dict[str, Any]]
    reused: int
    seconds: float
    workers: int

    @property
    def failed(self) -> list[dict[str, Any]]:
        """Rows with an error."""
        return [r for r in self.rows if r['error']]


def run_campaign(jobs: Sequence[BagJob], out_dir: str | Path, *, workers: int | None = None,
                 scheduler: str | None = None, overwrite: bool = False, progress: bool = False,
                 echo: Callable[[str], None] | None = None, report_plots: bool = True,
                 dashboard_address: str | None = None) -> CampaignResult:
    """Run ``jobs`` on Dask (LocalCluster of ``workers`` processes, or ``scheduler``); write the campaign report.

    A LocalCluster serves a dashboard only with ``dashboard_address`` (``campaign --dashboard``); its
    workers start with validate (and, for jobs with plots, matplotlib's Agg canvas) imported
    (:func:`.engine.dask_client`), so a task pays for its bag only.  The report's plots are drawn on the
    workers too, before the cluster closes (:func:`write_campaign_report`).

    Raises
    ------
    BagError
        An output folder of other settings (without ``overwrite``).
    EngineError
        The cluster cannot be used (see :mod:`tyre_wave_ros.campaign.engine`).
    """
    from .engine import check_workers, dashboard_line, dask_client

    echo = echo or (lambda text: print(text, file=sys.stderr, flush=True))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    rows: dict[str, dict[str, Any]] = {}
    todo: list[BagJob] = []
    for job in jobs:
        done = None if overwrite else read_done(job)
        if done is not None:
            rows[job.output] = done
        else:
            todo.append(job)
    reused = len(rows)
    if reused:
        echo(f'campaign: {reused} of {len(jobs)} bags done before in {out} (not recomputed; --overwrite redoes them)')
    order = [job.output for job in jobs]

    def table() -> list[dict[str, Any]]:
        return [rows[name] for name in order if name in rows]

    n_workers = 0
    if todo:
        try:
            preload = PLOT_MODULES if any(job.plots for job in todo) else ()
            with dask_client(workers, scheduler, dashboard_address=dashboard_address, preload=preload) as client:
                check_workers(client, sorted({job.bag for job in todo}), [str(out)])
                n_workers = len(client.scheduler_info().get('workers', {}))
                # The campaign's own LocalCluster has a dashboard only when asked for; an existing one is asked.
                dashboard = dashboard_line(client, asked=scheduler is not None or dashboard_address is not None)
                echo(f'campaign: {len(todo)} bags on {n_workers} Dask worker(s) at {client.scheduler.address}; '
                     + dashboard)
                _run_tasks(client, todo, rows, out, table, progress, echo)
                result = CampaignResult(table(), reused, time.monotonic() - start, n_workers)
                write_campaign_report(result, out, plots=report_plots, client=client)
                return result
        except (KeyboardInterrupt, Terminated):
            # Report what is complete, including bags finished on a worker but not yet seen here; then stop.
            for job in todo:
                if job.output not in rows:
                    try:
                        row = read_done(job)
                    except BagError:
                        row = None
                    if row is not None:
                        rows[job.output] = row
            write_campaign_report(CampaignResult(table(), reused, time.monotonic() - start, n_workers), out,
                                  plots=False)
            echo(f'campaign: interrupted with {len(rows)} of {len(jobs)} bags done; run the same command again '
                 'to do the rest')
            raise
    result = CampaignResult(table(), reused, time.monotonic() - start, n_workers)
    write_campaign_report(result, out, plots=report_plots)
    return result


def _run_tasks(client: Any, todo: Sequence[BagJob], rows: dict[str, dict[str, Any]], out: Path,
               table: Callable[[], list[dict[str, Any]]], progress: bool, echo: Callable[[str], None]) -> None:
    from dask.distributed import as_completed

    bar = Progress('campaign', len(todo), progress)
    t0 = time.monotonic()
    spectra = 0
    futures = {client.submit(run_bag, job, pure=False, key=f'validate-{job.output}-{os.urandom(4).hex()}'): job
               for job in todo}
    for done, future in enumerate(as_completed(futures), start=1):
        job = futures[future]
        try:
            row = future.result()
        except Exception as exc:  # noqa: BLE001 (KilledWorker after repeated worker deaths, a lost scheduler)
            row = {'bag': job.bag, 'output': job.output, 'worker': '', 'seconds': math.nan,
                   'error': f'bag {job.bag}: task failed on the cluster: {type(exc).__name__}: {exc}'}
        rows[job.output] = row
        spectra += int(row.get('messages') or 0)
        for text in row.get('first_warnings', []):
            echo(f'{job.output}: {text}')
        if row.get('warnings', 0) > MAX_WARNINGS:
            echo(f'{job.output}: {row["warnings"] - MAX_WARNINGS} more warnings (see {job.output}/report.md)')
        if row['error']:
            echo(f'campaign: failed: {row["error"]}')
        _atomic_write(out / 'campaign.csv', _csv(table()))
        rate = spectra / max(time.monotonic() - t0, 1e-9)
        bar.update(done, f'bags, {rate:.0f} spectra/s')
    bar.close(len(todo), f'bags, {spectra / max(time.monotonic() - t0, 1e-9):.0f} spectra/s')


# --- the campaign report -------------------------------------------------------------------------------


def _cell(value: Any) -> str:
    if value is None:
        return ''
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ''
    return str(value)


def _csv(rows: Iterable[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator='\n')
    w.writerow(COLUMNS)
    for row in rows:
        w.writerow([_cell(row.get(col)) for col in COLUMNS])
    return buf.getvalue()


def _band_matrix(rows: Sequence[dict[str, Any]]) -> np.ndarray:
    """Band level errors, shape ``(bags, bands)``, NaN for a band without data."""
    return np.array([[np.nan if r.get(c) is None else float(r[c]) for c in BAND_COLUMNS] for r in rows],
                    dtype=float).reshape(len(rows), len(BAND_COLUMNS))


def band_statistics(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per band across the bags that passed: count, mean, standard deviation, min, max (dB)."""
    ok = [r for r in rows if not r['error']]
    m = _band_matrix(ok)
    stats = []
    for i, name in enumerate(BANDS.nominal):
        v = m[:, i][np.isfinite(m[:, i])] if m.size else np.array([])
        stats.append({'band_hz': name, 'bags': int(v.size),
                      **({'mean_db': float(v.mean()), 'std_db': float(v.std()), 'min_db': float(v.min()),
                          'max_db': float(v.max())} if v.size else {})})
    return stats


def write_campaign_report(result: CampaignResult, out_dir: Path, plots: bool = True,
                          client: Any = None) -> list[Path]:
    """Write ``campaign.csv``, ``campaign.md`` and (with ``plots``) the campaign PNGs into ``out_dir``.

    With a Dask ``client`` the two PNGs are drawn as two tasks on its workers
    (in parallel, by processes that have drawn plots of bags already), else in
    this process; drawings that fail on the cluster, or do not come back within
    :data:`REPORT_PLOTS_TIMEOUT_S`, are drawn here.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    written = [out_dir / 'campaign.csv', out_dir / 'campaign.md']
    _atomic_write(written[0], _csv(result.rows))
    figures: list[str] = []
    if plots and result.rows:
        figures = [p.name for p in _report_plots(result.rows, out_dir, client)]
    _atomic_write(written[1], _markdown(result, figures))
    return written + [out_dir / f for f in figures]


def _report_plots(rows: Sequence[dict[str, Any]], out_dir: Path, client: Any) -> list[Path]:
    """Draw the campaign's PNGs (:mod:`.plots`) on ``client``'s workers, or here without one or if that fails."""
    from .plots import draw, plot_calls

    calls = plot_calls(rows, BANDS.nominal, _band_matrix(rows), out_dir)
    if client is not None:
        futures: list[Any] = []
        try:
            futures = [client.submit(fn, *args, pure=False) for fn, args in calls]
            paths = [future.result(timeout=REPORT_PLOTS_TIMEOUT_S) for future in futures]
            return [p for p in paths if p is not None]
        except Exception:  # noqa: BLE001 - a lost worker, a closed cluster, no worker left: drawn here instead
            try:
                client.cancel(futures)
            except Exception:  # noqa: BLE001,S110 - a closed cluster cannot cancel; nothing is left to stop then
                pass
    return draw(calls)


def _markdown(result: CampaignResult, figures: Sequence[str]) -> str:
    rows = result.rows
    ok = [r for r in rows if not r['error']]
    compared = [r for r in ok if r.get('overall_level_error_db') is not None]
    lines = ['# Hub-force validation campaign', '',
             f'- bags: {len(rows)}, {len(ok)} validated, {len(result.failed)} failed; '
             f'{result.reused} reused from an earlier run of this campaign',
             f'- messages: {sum(int(r.get("messages") or 0) for r in ok)} read, '
             f'{sum(int(r.get("compared") or 0) for r in ok)} compared with a measurement, '
             f'{sum(int(r.get("skipped") or 0) for r in ok)} skipped (malformed)',
             f'- wall time {result.seconds:.1f} s' + (f' on {result.workers} Dask worker(s)' if result.workers else ''),
             '', 'Errors in dB, prediction minus measurement, of `total_n`, per bag exactly as `tyre-wave validate` '
             'reports them (`<bag>/report.md`); the bag level is the difference of energy-averaged levels.', '']
    if compared:
        levels = np.array([r['overall_level_error_db'] for r in compared])
        lines += ['## Overall level error across bags', '',
                  f'- mean {levels.mean():+.3f} dB, standard deviation {levels.std():.3f} dB, '
                  f'min {levels.min():+.3f} dB, max {levels.max():+.3f} dB over {levels.size} bags', '',
                  '## Worst bags (largest |overall level error|)', '',
                  '| bag | output | level error (dB) | messages | skipped |', '|---|---|---:|---:|---:|']
        for r in sorted(compared, key=lambda r: -abs(r['overall_level_error_db']))[:10]:
            lines.append(f'| `{r["bag"]}` | `{r["output"]}/` | {r["overall_level_error_db"]:+.3f} | '
                         f'{r["messages"]} | {r["skipped"]} |')
        lines += ['', '## Third-octave bands across bags', '',
                  '| band (Hz) | bags | mean (dB) | std (dB) | min (dB) | max (dB) |',
                  '|---:|---:|---:|---:|---:|---:|']
        for s in band_statistics(rows):
            if s['bags']:
                lines.append(f'| {s["band_hz"]} | {s["bags"]} | {s["mean_db"]:+.3f} | {s["std_db"]:.3f} | '
                             f'{s["min_db"]:+.3f} | {s["max_db"]:+.3f} |')
        lines.append('')
    elif ok:
        lines += ['No bag had measured spectra to compare with (predictions only).', '']
    if result.failed:
        lines += ['## Failed bags', '']
        lines += [f'- `{r["bag"]}`: {r["error"]}' for r in result.failed]
        lines.append('')
    lines += ['## Files', '', '- `campaign.csv`: one row per bag (band columns `band_<centre>_hz_db`)',
              '- `<output>/`: the bag\'s own validate report and predictions bag']
    lines += [f'- `{name}`' for name in figures]
    lines.append('')
    return '\n'.join(lines)
