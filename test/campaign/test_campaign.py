"""``tyre-wave campaign`` on real Dask clusters: rows, identical numbers to ``validate``, faults, resume.

The cluster is real: a ``dask scheduler`` and two ``dask worker`` processes on
127.0.0.1 (free ports, one thread each, no dashboard), started from this venv
with their working folder elsewhere (so only absolute paths can work), and
the default LocalCluster of the CLI.  The bags are small (8-16 messages of 256
bins); still, the cluster tests are slow-marked: most of their time is starting
clusters.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from helpers.bag import cli, make_bag, one_line_error, run_cli, write_bag
from helpers.paths import DEFAULT_CONFIG, REPO
from tyre_wave_ros.bag.errors import BagError
from tyre_wave_ros.bag.typestore import typestore
from tyre_wave_ros.campaign.bags import BAND_COLUMNS, ROW_FILE, BagJob, find_bags
from tyre_wave_ros.model.parameters import default_tyre, load_tyre_yaml
from tyre_wave_ros.signal.bands import third_octave_bands

BIN = Path(sys.executable).parent
GOOD = ('speed_60/run1', 'speed_60/run2', 'speed_80/run1', 'speed_80/run2')
NAMES = tuple(g.replace('/', '__') for g in GOOD)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def _example(path: Path, seed: int, messages: int = 8) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cli('make-example-bag', path, '--messages', str(messages), '--bins', '256', '--seed', str(seed)) == 0
    return path


def _slow_bag(path: Path, offset_hz: float, grids: int = 8, bins: int = 1024) -> Path:
    """Write a bag that takes about half a second to validate and is only 1 MB: ``grids`` spectra, each on its own grid.

    The grids lie above the surrogate's band (3.2-6.4 kHz), so each is a new exact evaluation and no
    other bag of the campaign shares it (``offset_hz`` differs per bag).
    """
    store = typestore()
    t = store.types
    msgs = []
    for i in range(grids):
        header = t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](sec=100 + i, nanosec=0),
                                          frame_id='rig')
        msg = t['tyre_wave_interfaces/msg/DisplacementSpectrum'](
            header=header, frequencies_hz=np.linspace(3200.0, 6400.0, bins) + offset_hz + i,
            displacement_m=t['tyre_wave_interfaces/msg/ComplexSpectrum'](real=np.full(bins, 1e-6),
                                                                          imag=np.zeros(bins)))
        msgs.append(((100 + i) * 1_000_000_000, msg))
    return write_bag(path, '/contact_patch/displacement_spectrum', 'tyre_wave_interfaces/msg/DisplacementSpectrum',
                     msgs, store=store)


@pytest.fixture(scope='module')
def campaign_dir(tmp_path_factory):
    """Four good bags in sub-folders, one corrupt (truncated sqlite3), and single-bag validate references."""
    root = tmp_path_factory.mktemp('campaign')
    bags = root / 'bags'
    for seed, rel in enumerate(GOOD, start=1):
        _example(bags / rel, seed)
    bad = bags / 'zz_corrupt'
    shutil.copytree(bags / GOOD[0], bad)
    db3 = next(bad.glob('*.db3'))
    db3.write_bytes(db3.read_bytes()[:3000])
    store = typestore()   # a foreign bag: a valid recording of something else
    string = store.types['std_msgs/msg/String']
    write_bag(bags / 'zz_foreign', '/chatter', 'std_msgs/msg/String', [(i, string(data='hi')) for i in range(1, 4)])
    reference = root / 'reference'
    for rel, name in zip(GOOD, NAMES, strict=True):
        assert cli('validate', bags / rel, '--out', reference / name, '--no-plots') == 0
    return root


@pytest.fixture(scope='module')
def cluster(tmp_path_factory):
    """Start ``dask scheduler`` + two ``dask worker`` on 127.0.0.1; yield (address, workers, their cwd)."""
    elsewhere = tmp_path_factory.mktemp('worker_cwd')
    port = _free_port()
    address = f'tcp://127.0.0.1:{port}'
    procs = [subprocess.Popen([str(BIN / 'dask'), 'scheduler', '--host', '127.0.0.1', '--port', str(port),
                               '--no-dashboard', '--no-show'], cwd=elsewhere, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    workers = {}
    try:
        for i in range(2):
            workers[i] = _start_worker(address, elsewhere, f'w{i}')
            procs.append(workers[i][1])
        from dask.distributed import Client

        with Client(address, timeout='60s') as client:
            client.wait_for_workers(2, timeout=60)
        yield address, workers, elsewhere
    finally:
        # Workers first, then the scheduler: a worker terminated together with its scheduler waits for it
        # (up to its connection timeout), one terminated first says goodbye and exits at once.
        for group in (procs[1:], procs[:1]):
            for p in group:
                if p.poll() is None:
                    p.terminate()
            for p in group:
                try:
                    p.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()


def _start_worker(address: str, cwd: Path, name: str) -> tuple[str, subprocess.Popen]:
    port = _free_port()
    proc = subprocess.Popen([str(BIN / 'dask'), 'worker', address, '--nthreads', '1', '--no-nanny',
                             '--no-dashboard', '--host', '127.0.0.1', '--worker-port', str(port), '--name', name],
                            cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return f'tcp://127.0.0.1:{port}', proc


def _rows(out: Path) -> list[dict[str, str]]:
    with (out / 'campaign.csv').open(newline='', encoding='utf-8') as fh:
        return list(csv.DictReader(fh))


def _check_against_validate(row: dict[str, str], reference: Path) -> None:
    """Check that the campaign row carries exactly the numbers of ``tyre-wave validate`` on that bag alone."""
    report = json.loads((reference / 'report.json').read_text())
    assert int(row['messages']) == report['counts']['inputs']
    assert int(row['skipped']) == report['counts']['skipped']
    assert float(row['overall_level_error_db']) == report['overall']['level_diff_db']   # exact: repr round trip
    bands = report['overall']['band_diff_db']
    for col, name in zip(BAND_COLUMNS, third_octave_bands().nominal, strict=True):
        assert (float(row[col]) if row[col] else None) == bands[name], col
    assert row['error'] == ''


def _check_outputs_equal(out: Path, reference: Path) -> None:
    """Check that OUT/<name>/ holds what validate writes: the same per-message and per-band tables."""
    for name in ('messages.csv', 'bands.csv'):
        assert (out / name).read_bytes() == (reference / name).read_bytes(), name
    assert (out / 'predictions' / 'metadata.yaml').is_file()
    assert (out / ROW_FILE).is_file()


@pytest.mark.slow
def test_campaign_on_a_real_dask_cluster(campaign_dir, cluster, tmp_path):
    address, workers, _ = cluster
    out = tmp_path / 'out'
    proc = run_cli('campaign', str(campaign_dir / 'bags'), '--scheduler', address, '--out', str(out),
                   '--no-plots', timeout=300)
    assert proc.returncode == 1, proc.stderr     # one bag failed, the others are reported
    assert 'Traceback' not in proc.stderr
    rows = _rows(out)
    assert [r['output'] for r in rows] == [*NAMES, 'zz_corrupt', 'zz_foreign']
    for row, name in zip(rows[:len(NAMES)], NAMES, strict=True):
        _check_against_validate(row, campaign_dir / 'reference' / name)
        _check_outputs_equal(out / name, campaign_dir / 'reference' / name)
    corrupt, foreign = rows[-2:]
    assert 'zz_corrupt' in corrupt['error'] and corrupt['messages'] == '' and corrupt['overall_level_error_db'] == ''
    assert 'zz_foreign' in foreign['error'] and '/contact_patch/displacement_spectrum' in foreign['error']
    assert not (out / 'zz_corrupt' / ROW_FILE).exists() and not (out / 'zz_foreign' / ROW_FILE).exists()
    used = {r['worker'] for r in rows}
    assert used <= {w[0] for w in workers.values()}
    assert len(used) > 1, used     # both workers took bags
    assert all(float(r['seconds']) > 0 for r in rows)
    md = (out / 'campaign.md').read_text()
    assert 'bags: 6, 4 validated, 2 failed' in md
    assert 'zz_corrupt' in md.split('## Failed bags')[1]
    assert '4 validated, 2 failed' in proc.stdout

    # Another displacement topic into the same folder: refused, not mixed with the results of the first.
    again = run_cli('campaign', str(campaign_dir / 'bags'), '--scheduler', address, '--out', str(out),
                    '--topic', '/other', '--no-plots')
    assert again.returncode == 2
    assert 'other settings (topic differ)' in one_line_error(again.stderr)


@pytest.mark.slow
def test_workers_that_cannot_see_a_path_are_named(cluster):
    from dask.distributed import Client

    from tyre_wave_ros.campaign.engine import EngineError, check_workers

    address, _, _ = cluster
    with Client(address, timeout='30s') as client:
        check_workers(client, [str(REPO / 'README.md')], [str(REPO)])
        with pytest.raises(EngineError, match=r'cannot see /nonexistent/bag.*same absolute paths'):
            check_workers(client, ['/nonexistent/bag'])


@pytest.mark.slow
def test_a_killed_worker_loses_nothing(tmp_path, cluster):
    """Kill a worker while it runs a bag: Dask gives the bag to another worker; every bag reported once."""
    from dask.distributed import Client

    address, _, cwd = cluster
    bags = tmp_path / 'bags'
    for i in range(6):
        _example(bags / f'b{i}', 10 + i, messages=16)
    victim, proc = _start_worker(address, cwd, 'victim')
    out = tmp_path / 'out'
    try:
        with Client(address, timeout='30s') as client:
            client.wait_for_workers(3, timeout=60)
            campaign = subprocess.Popen(
                [sys.executable, '-m', 'tyre_wave_ros.cli', 'campaign', str(bags), '--scheduler', address,
                 '--out', str(out), '--no-plots'],
                cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            deadline = time.monotonic() + 120
            while not client.processing(workers=[victim]).get(victim):
                assert time.monotonic() < deadline and campaign.poll() is None, 'the victim never got a bag'
                time.sleep(0.02)
            running = client.processing(workers=[victim])[victim]
            proc.kill()
            proc.wait(timeout=10)
        stdout, stderr = campaign.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert campaign.returncode == 0, stderr
    rows = _rows(out)
    assert sorted(r['output'] for r in rows) == [f'b{i}' for i in range(6)]   # all, none twice
    assert all(r['error'] == '' for r in rows)
    assert all((out / f'b{i}' / ROW_FILE).is_file() for i in range(6))
    lost = [k for k in running if 'validate-' in str(k)]
    assert lost, running
    rerun = next(r for r in rows if f'validate-{r["output"]}-' in str(lost[0]))
    assert rerun['worker'] != victim   # the bag the killed worker was running was done by another


@pytest.mark.long
@pytest.mark.slow
def test_local_cluster_interrupted_then_resumed(campaign_dir, tmp_path):
    """The default LocalCluster: interrupt a campaign, re-run it, get the same results without recomputing.

    The interrupt must land while bags remain. With only small bags the campaign could finish before the
    signal arrived (that once made this test fail), and Dask does not run one worker's tasks in submission
    order (tried: a bag submitted later finished first). A large bag of many spectra on one grid is quick
    (one transfer, then batched predictions), so two slow bags (:func:`_slow_bag`: a new exact evaluation per
    spectrum; one thread runs one bag at a time) are among them: whichever result comes first, at least one
    slow bag is still to do when the signal comes.
    """
    bags = campaign_dir / 'bags'
    out = tmp_path / 'out'
    single = next(_example(tmp_path / 'single' / 'x', 5).glob('*.db3'))      # a single .db3 file as a bag
    slow = [_slow_bag(tmp_path / name, offset) for name, offset in (('slow_a', 0.0), ('slow_b', 0.5))]
    inputs = [str(single), *map(str, slow), str(bags)]
    # SIGINT as in a terminal: a shell without job control starts a background job with SIGINT ignored, and
    # Python keeps an inherited SIG_IGN. Without this line `nohup make test ... &` failed here (the campaign
    # ran to its end), ten times out of ten on 15 Dec; with it, it passes.
    code = ('import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); '
            'from tyre_wave_ros.cli.main import main; sys.exit(main(sys.argv[1:]))')
    first = subprocess.Popen([sys.executable, '-c', code, 'campaign', *inputs, '--workers', '1', '--out', str(out),
                              '--no-plots'], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 180
    while not list(out.glob(f'*/{ROW_FILE}')):
        assert first.poll() is None and time.monotonic() < deadline, first.communicate()
        time.sleep(0.01)
    first.send_signal(signal.SIGINT)
    _, stderr = first.communicate(timeout=120)
    assert first.returncode == 130, stderr
    done = {p.parent.name: p.stat().st_mtime_ns for p in out.glob(f'*/{ROW_FILE}')}
    assert 1 <= len(done) < len(GOOD) + 3, done     # some, not all, of the seven good bags
    assert _rows(out)    # the table of what was done is there (written after every bag)

    # SIGTERM (a batch system's or kill's) as soon as the cluster is up, with a slow bag still to do: the same
    # clean stop, exit 143 (it died of the signal before, without a report and leaking semaphores).
    (out / 'campaign.csv').unlink()
    term = subprocess.Popen([sys.executable, '-c', code, 'campaign', *inputs, '--workers', '1', '--out', str(out),
                             '--no-plots'], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines = []
    while not any('Dask worker' in line for line in lines):
        lines.append(term.stderr.readline())
        assert lines[-1], (lines, term.communicate())
    term.send_signal(signal.SIGTERM)
    assert 'dashboard: off (--dashboard serves one)' in lines[-1], lines    # a local cluster, none asked for
    _, stderr = term.communicate(timeout=120)
    assert term.returncode == 143 and 'tyre-wave campaign: terminated' in stderr, (lines, stderr)
    assert 'Traceback' not in stderr and 'leaked' not in stderr, stderr
    assert {r['output'] for r in _rows(out)} >= set(done)      # the report again, with at least those bags
    done = {p.parent.name: p.stat().st_mtime_ns for p in out.glob(f'*/{ROW_FILE}')}
    assert len(done) < len(GOOD) + 3, done

    second = run_cli('campaign', *inputs, '--out', str(out), '--no-plots', '--dashboard',
                     timeout=300)   # default: a worker per CPU
    assert second.returncode == 1, second.stderr    # the corrupt and the foreign bag, tried again
    assert f'{len(done)} of {len(GOOD) + 5} bags done before' in second.stderr
    assert 'dashboard: http://' in second.stderr
    assert f'{len(done)} reused' in second.stdout
    # Finished bags were not recomputed; the others were, with the same numbers as validate alone.
    assert {p.parent.name: p.stat().st_mtime_ns for p in out.glob(f'*/{ROW_FILE}') if p.parent.name in done} == done
    rows = _rows(out)
    assert [r['output'] for r in rows] == ['x', 'slow_a', 'slow_b', *NAMES, 'zz_corrupt', 'zz_foreign']
    for row, name in zip(rows[3:3 + len(NAMES)], NAMES, strict=True):
        _check_against_validate(row, campaign_dir / 'reference' / name)
    assert rows[0]['error'] == rows[1]['error'] == rows[2]['error'] == '' and rows[-2]['error'] and rows[-1]['error']
    assert int(rows[1]['messages']) == int(rows[2]['messages']) == 8
    assert (out / 'campaign.md').is_file() and not list(out.glob('.*.tmp'))   # atomic: no temporary file left


def test_campaign_report_and_plots(tmp_path):
    """campaign.md statistics across bags, computed independently here, and both plots."""
    from tyre_wave_ros.campaign.bags import CampaignResult, write_campaign_report

    def row(name, level, bands, error=''):
        r = {'bag': f'/b/{name}', 'output': name, 'messages': 3, 'compared': 3, 'skipped': 0, 'worker': 'w',
             'seconds': 0.1, 'error': error, 'overall_level_error_db': level}
        r.update({c: (None if bands is None else bands[i % len(bands)]) for i, c in enumerate(BAND_COLUMNS)})
        return r

    rows = [row('a', -1.0, [0.5, -0.5]), row('b', 2.0, [1.5, None]), row('c', None, None, error='bag /b/c: bad')]
    written = write_campaign_report(CampaignResult(rows, 1, 2.0, 2), tmp_path)
    assert {p.name for p in written} == {'campaign.csv', 'campaign.md', 'campaign_level_error.png',
                                         'campaign_bands.png'}
    md = (tmp_path / 'campaign.md').read_text()
    assert 'bags: 3, 2 validated, 1 failed; 1 reused' in md
    assert 'mean +0.500 dB, standard deviation 1.500 dB, min -1.000 dB, max +2.000 dB over 2 bags' in md
    assert md.index('| `/b/b` |') < md.index('| `/b/a` |')        # worst first
    assert '| 20 | 2 | +1.000 | 0.500 | +0.500 | +1.500 |' in md     # band 0: 0.5 and 1.5
    assert '| 25 | 1 | -0.500 | 0.000 | -0.500 | -0.500 |' in md     # band 1: only bag a has it
    assert '- `/b/c`: bag /b/c: bad' in md
    csv_rows = _rows(tmp_path)
    assert csv_rows[1]['band_25_hz_db'] == '' and csv_rows[1]['band_20_hz_db'] == '1.5'


@pytest.mark.parametrize('failure', [OSError('the scheduler is gone'), TimeoutError('no worker left')])
def test_report_plots_a_cluster_fails_are_drawn_here(tmp_path, monkeypatch, failure):
    """A cluster that fails the plot tasks or never runs them: the plots are drawn here, the tasks cancelled."""
    from tyre_wave_ros.campaign import bags
    from tyre_wave_ros.campaign.bags import CampaignResult, write_campaign_report

    waited: list[float] = []
    cancelled: list[object] = []

    class Future:
        def result(self, timeout=None):
            waited.append(timeout)
            raise failure

    class LostCluster:
        def submit(self, *args, **kwargs):
            return Future()

        def cancel(self, futures):
            cancelled.extend(futures)

    monkeypatch.setattr(bags, 'REPORT_PLOTS_TIMEOUT_S', 0.5)
    rows = [{'bag': '/b/a', 'output': 'a', 'error': '', 'overall_level_error_db': 0.5, 'messages': 3,
             'compared': 3, 'skipped': 0, 'band_20_hz_db': 0.25},
            {'bag': '/b/b', 'output': 'b', 'error': 'bag /b/b: bad', 'overall_level_error_db': None}]
    written = write_campaign_report(CampaignResult(rows, 0, 1.0, 1), tmp_path, client=LostCluster())
    assert waited == [0.5] and len(cancelled) == 2       # a bounded wait, then both tasks cancelled
    assert {p.name for p in written} >= {'campaign_level_error.png', 'campaign_bands.png'}
    assert all(p.stat().st_size > 0 for p in written)
    assert 'campaign_bands.png' in (tmp_path / 'campaign.md').read_text()


def test_campaign_plots_keep_long_bag_names_inside_the_picture(tmp_path):
    """The left margin grows with the longest name: nothing is drawn at the picture's left edge, and it is wider."""
    from matplotlib.image import imread

    from tyre_wave_ros.campaign.plots import plot_campaign

    def draw(name_chars, folder):
        rows = [{'output': f'{i}'.rjust(name_chars, 'n'), 'error': '', 'overall_level_error_db': 0.5 * i}
                for i in range(4)]
        bands = np.tile(np.linspace(-1.0, 1.0, len(BAND_COLUMNS)), (4, 1))
        folder.mkdir()
        return {p.name: imread(p) for p in plot_campaign(rows, [c[5:-6] for c in BAND_COLUMNS], bands, folder)}

    short, long = draw(4, tmp_path / 'short'), draw(48, tmp_path / 'long')
    assert set(long) == {'campaign_level_error.png', 'campaign_bands.png'}
    for name, image in long.items():
        assert image.shape[1] > short[name].shape[1], name
        edge = image[:, :4, :3]
        assert np.all(edge > 0.99), f'{name}: something drawn at the left edge (a name cut off)'
        labels = image[:, 4:int(0.3 * image.shape[1]), :3]
        assert np.any(labels < 0.5), f'{name}: no bag names drawn'


@pytest.mark.slow
def test_multistart_fit_on_the_real_cluster(cluster, tmp_path):
    """``tyre-wave fit --starts`` on the same engine: the fits run on the scheduler's workers."""
    address, _, _ = cluster
    csv_path = tmp_path / 'measured.csv'
    truth = tmp_path / 'truth.yaml'
    truth.write_text(DEFAULT_CONFIG.read_text().replace('axial_stiffness_n_per_m: 4.5e6',
                                                        'axial_stiffness_n_per_m: 6.0e6'))
    proc = run_cli('stiffness', '--config', str(truth), '--quantity', 'sidewall_vertical_input', '--log-range', '5',
                   '800', '12', '--format', 'csv')
    csv_path.write_text(proc.stdout)
    proc = run_cli('fit', '--measured', 'sidewall_vertical_input', str(csv_path), '--parameter',
                   'sidewall.axial_stiffness_n_per_m', '--starts', '2', '--scheduler', address,
                   '--bound', 'sidewall.axial_stiffness_n_per_m', '3e6', '2e7', '--out', str(tmp_path / 'fit.yaml'),
                   timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert 'on 2 Dask worker(s)' in proc.stderr and 'dashboard: not available' in proc.stderr   # --no-dashboard
    assert 'multi-start: 2 starts, 2 fitted, 0 failed' in proc.stdout
    fitted = load_tyre_yaml(tmp_path / 'fit.yaml')
    assert fitted.sidewall.axial_stiffness_n_per_m == pytest.approx(6.0e6, rel=1e-4)


def _main(capsys, *args: str) -> tuple[int, str]:
    from tyre_wave_ros.cli.main import main

    try:
        code = main(list(args))
    except SystemExit as exc:   # argparse
        code = exc.code
    return code, capsys.readouterr().err


@pytest.mark.slow
def test_bad_arguments_exit_2(campaign_dir, tmp_path, capsys):
    bags = str(campaign_dir / 'bags')
    out = str(tmp_path / 'o')
    for args, text in [
        (['--workers', '0'], 'expected a whole number >= 1'),
        (['--workers', '2', '--scheduler', 'tcp://127.0.0.1:1'], 'not allowed with argument'),
        (['--scheduler', 'localhost:8786'], 'expected a Dask scheduler address such as tcp://host:8786'),
    ]:
        code, err = _main(capsys, 'campaign', bags, '--out', out, *args)
        assert code == 2 and text in err and len(err.strip().splitlines()) == 1, err
    code, err = _main(capsys, 'campaign', str(tmp_path / 'missing'), '--out', out)
    assert code == 2 and 'no such file or folder' in one_line_error(err)
    (tmp_path / 'empty').mkdir()
    code, err = _main(capsys, 'campaign', str(tmp_path / 'empty'), '--out', out)
    assert code == 2 and 'no bag in this folder' in one_line_error(err)


def test_heartbeat_failure_at_shutdown_is_the_only_record_dropped():
    """The filter of our LocalCluster's workers drops distributed's heartbeat failure and nothing else."""
    import logging

    from tyre_wave_ros.campaign.engine_plugins import HEARTBEAT_FAILURE, keep_record

    def record(name: str, message: str, level: int = logging.ERROR) -> logging.LogRecord:
        return logging.LogRecord(name, level, __file__, 1, message, None, None)

    assert not keep_record(record('distributed.worker', HEARTBEAT_FAILURE))
    assert keep_record(record('distributed.worker', 'Unexpected exception during heartbeat. Closing worker.'))
    assert keep_record(record('distributed.worker', HEARTBEAT_FAILURE + ' (and more)'))
    assert keep_record(record('distributed.nanny', HEARTBEAT_FAILURE))
    assert keep_record(record('tyre_wave_ros', HEARTBEAT_FAILURE))


def test_local_cluster_workers_get_the_filter(tmp_path):
    """dask_client's own LocalCluster registers the plugin on its workers (and so on restarted ones).

    Its workers start warm, without the profiler, and draw the campaign report's plots.

    In a subprocess, as the CLI runs it (a LocalCluster inside pytest leaves a socket for the GC to close).
    """
    code = ('from tyre_wave_ros.campaign import engine\n'
            'from tyre_wave_ros.campaign.engine_plugins import QuietHeartbeatAtShutdown, installed\n'
            'with engine.dask_client(workers=1, dashboard_address=None) as client:\n'
            '    print("WORKERS", sorted(set(client.run(installed).values())))\n'
            '    print("PLUGINS", QuietHeartbeatAtShutdown.name in client.run_on_scheduler(\n'
            '        lambda dask_scheduler: list(dask_scheduler.worker_plugins)))\n'
            '    warm = client.run(lambda: "tyre_wave_ros.campaign.bags" in __import__("sys").modules)\n'
            '    print("WARM", sorted(set(warm.values())))\n'
            '    profiler = client.run(lambda dask_worker: "profile" in dask_worker.periodic_callbacks)\n'
            '    print("PROFILER", sorted(set(profiler.values())))\n'
            '    import sys\n'
            '    from pathlib import Path\n'
            '    from tyre_wave_ros.campaign.bags import CampaignResult, write_campaign_report\n'
            '    rows = [{"bag": "/b/a", "output": "a", "error": "", "overall_level_error_db": 0.5,\n'
            '             "messages": 3, "compared": 3, "skipped": 0, "band_20_hz_db": 0.25}]\n'
            f'    written = write_campaign_report(CampaignResult(rows, 0, 1.0, 1), Path({str(tmp_path)!r}),\n'
            '                                    client=client)\n'
            '    print("REPORT", sorted(p.name for p in written), "matplotlib" in sys.modules)\n')
    done = subprocess.run([sys.executable, '-c', code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert 'WORKERS [True]' in done.stdout and 'PLUGINS True' in done.stdout, done.stdout
    assert 'WARM [True]' in done.stdout, done.stdout          # forked from the server that imported the package
    assert 'PROFILER [False]' in done.stdout, done.stdout     # no dashboard, so no profiler feeding it
    # The report's two plots were drawn on the worker: this process never imported matplotlib.
    assert ("REPORT ['campaign.csv', 'campaign.md', 'campaign_bands.png', 'campaign_level_error.png'] False"
            in done.stdout), done.stdout
    assert (tmp_path / 'campaign_bands.png').stat().st_size > 0


def test_unreachable_scheduler_is_one_clear_error(monkeypatch):
    from tyre_wave_ros.campaign import engine

    monkeypatch.setattr(engine, 'CONNECT_TIMEOUT_S', 1.0)
    address = f'tcp://127.0.0.1:{_free_port()}'
    with pytest.raises(engine.EngineError, match=f'cannot connect to the Dask scheduler at {address}'):
        with engine.dask_client(scheduler=address):
            pass


def test_find_bags_names_and_search(tmp_path):
    for rel in ('a/run', 'b/run'):
        make_bag(tmp_path / 'in' / rel, messages=2, bins=16)
    (tmp_path / 'in' / 'loose').mkdir()
    shutil.copy(next((tmp_path / 'in' / 'a' / 'run').glob('*.db3')), tmp_path / 'in' / 'loose' / 'one.db3')
    make_bag(tmp_path / 'in' / '.hidden' / 'x', messages=2, bins=16)
    out = tmp_path / 'in' / 'out'
    make_bag(out / 'old' / 'predictions', messages=2, bins=16)   # an earlier campaign's outputs are not inputs
    found = find_bags([tmp_path / 'in'], exclude=out)
    assert [name for _, name in found] == ['a__run', 'b__run', 'loose__one']
    assert all(p.is_absolute() for p, _ in found)
    # The same bag named twice is validated once; two bags of one name are refused.
    assert len(find_bags([tmp_path / 'in' / 'a' / 'run', tmp_path / 'in'], exclude=out)) == 3
    with pytest.raises(BagError, match="would both write the output folder 'run'"):
        find_bags([tmp_path / 'in' / 'a' / 'run', tmp_path / 'in' / 'b' / 'run'])
    with pytest.raises(BagError, match='not a bag'):
        find_bags([tmp_path / 'in' / 'a' / 'run' / 'metadata.yaml'])


def test_settings_identify_tyre_and_topics():
    tyre = default_tyre()
    a = BagJob('/b', 'b', '/o', tyre)
    assert a.settings() == BagJob('/b', 'b', '/o', default_tyre()).settings()
    assert a.settings() != BagJob('/b', 'b', '/o', tyre.replace(pressure_pa=2.1e5)).settings()
    assert a.settings() != BagJob('/b', 'b', '/o', tyre, measured_topic='/m').settings()
    assert os.path.basename(a.bag) == 'b'


@pytest.mark.slow
def test_bags_of_one_worker_share_the_transfer_function(campaign_dir, tmp_path):
    """validate_bag uses a cache it is given (an empty one too): one transfer for all bags of one grid."""
    from tyre_wave_ros.bag.validate import validate_bag
    from tyre_wave_ros.model.evaluation import HubForceCache

    cache = HubForceCache()
    for rel, name in zip(GOOD[:2], NAMES[:2], strict=True):
        validate_bag(campaign_dir / 'bags' / rel, default_tyre(), tmp_path / name, plots=False, cache=cache)
        assert len(cache) == 1
        assert (tmp_path / name / 'messages.csv').read_bytes() == \
            (campaign_dir / 'reference' / name / 'messages.csv').read_bytes()
