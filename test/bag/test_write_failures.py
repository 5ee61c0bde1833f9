"""A failed write or SIGTERM ends every writer in one line and leaves its outputs complete or absent.

The writes fail for real: under ``RLIMIT_FSIZE`` (``EFBIG``, everywhere), on a
small tmpfs (``ENOSPC``) and on a read-only one (``EROFS``) where the tests may
mount one.  For each writer: a fresh output folder is left absent, and (under
the file-size limit) the outputs of an earlier run stay exactly as they were.
``make-example-bag`` ended in "internal error: OperationalError: disk I/O
error" before.
"""

from __future__ import annotations

import shutil
import signal
import subprocess
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from helpers.bag import cli, make_bag, run_cli
from helpers.outputs import cli_command, error_line, run_limited, snapshot, tmpfs, wait_for, write_samples_csv
from helpers.paths import DEFAULT_CONFIG, REPO

#: Over 10 s in all: make test leaves it to .ci/run (and make test-all).
pytestmark = pytest.mark.long


@dataclass(frozen=True)
class Writer:
    """One writing command: its argv for an output ``out`` (given the inputs) and a file-size limit it exceeds."""

    name: str
    argv: Callable[[dict[str, Path], Path], list[object]]
    limit_bytes: int
    #: What its error line says besides the reason.
    says: str = 'nothing was changed there'
    #: Whether ``out`` is a folder that may hold an earlier run (else a new bag that must not exist).
    reruns: bool = True


WRITERS = [
    Writer('make-example-bag sqlite3', lambda i, out: ['make-example-bag', out, '--messages', '100'], 1 << 20,
           reruns=False),
    Writer('make-example-bag mcap', lambda i, out: ['make-example-bag', out, '--messages', '100', '--storage',
                                                    'mcap'], 1 << 20, reruns=False),
    Writer('validate sqlite3', lambda i, out: ['validate', i['bag'], '--out', out, '--overwrite', '--no-plots'],
           1 << 20),
    Writer('validate mcap', lambda i, out: ['validate', i['bag'], '--out', out, '--overwrite', '--storage', 'mcap'],
           1 << 20),
    Writer('validate psd', lambda i, out: ['validate', i['psd_bag'], '--topic', '/contact_patch/displacement_psd',
                                           '--out', out, '--overwrite', '--no-plots'], 64 << 10),
    Writer('estimate', lambda i, out: ['estimate', i['samples'], '--out', out, '--overwrite'], 256 << 10),
    Writer('force-psd', lambda i, out: ['force-psd', '--road-class', 'D', '--speed-kmh', '70', '--out', out],
           64 << 10, says='nothing was changed there'),
    Writer('figures', lambda i, out: ['figures', '--only', 'sidewall', '--quiet', '--out', out], 32 << 10),
    Writer('cleat', lambda i, out: ['cleat', '--height-mm', '10', '--length-mm', '20', '--speed-kmh', '30',
                                    '--out', out], 64 << 10),
    Writer('time-response', lambda i, out: ['time-response', i['samples'], '--out', out], 64 << 10),
    Writer('fit --out', lambda i, out: ['fit', '--measured', 'hub_force_per_displacement', i['measured'],
                                        '--parameter', 'pressure_pa', '--max-evaluations', '3', '--quiet',
                                        '--out', out / 'fitted.yaml'], 1024),
]


@pytest.fixture(scope='module')
def inputs(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp('write_failures')
    samples = write_samples_csv(root / 'samples.csv', seconds=20.0)
    assert cli('estimate', samples, '--out', root / 'psd') == 0
    measured = root / 'measured.csv'
    done = subprocess.run(cli_command('stiffness', '--config', 'config/front_left.yaml', '--quantity',
                                      'hub_force_per_displacement', '--log-range', '10', '1000', '12', '--format',
                                      'csv'), cwd=REPO, capture_output=True, text=True, timeout=120)
    measured.write_text(done.stdout)
    return {'bag': make_bag(root / 'bag', 'sqlite3', messages=64, bins=1024), 'samples': samples,
            'psd_bag': root / 'psd' / 'estimates', 'measured': measured, 'root': root}


def _earlier_run(writer: Writer, inputs: dict[str, Path], out: Path) -> dict[str, str]:
    """Write ``out`` as an earlier run with other inputs would have; return its snapshot."""
    if writer.name.startswith('fit'):
        out.mkdir()
        shutil.copy(DEFAULT_CONFIG, out / 'fitted.yaml')
    else:
        other = {**inputs, 'bag': make_bag(out.parent / 'other_bag', 'sqlite3', messages=5, bins=256)}
        argv = [str(a) for a in writer.argv(other, out)]
        if writer.name == 'force-psd':
            argv[argv.index('70')] = '30'
        if writer.name == 'estimate':
            argv[1] = str(write_samples_csv(out.parent / 'other.csv', seconds=6.0, seed=9))
        assert cli(*argv) == 0, argv
    return snapshot(out)


@pytest.mark.long
@pytest.mark.parametrize('writer', WRITERS, ids=lambda w: w.name)
def test_a_file_size_limit_is_one_line_and_nothing_changes(writer, inputs, tmp_path):
    fresh = tmp_path / 'new' / 'out'
    if writer.name.startswith('fit'):
        fresh.mkdir(parents=True)                  # fit --out names a file in an existing folder
    line = error_line(run_limited(*writer.argv(inputs, fresh), file_size_bytes=writer.limit_bytes))
    assert 'cannot write' in line and writer.says in line, line
    assert 'File too large' in line or 'disk I/O error' in line, line
    assert [p for p in (tmp_path / 'new').rglob('*') if not p.is_dir()] == [], snapshot(tmp_path / 'new')
    if not writer.name.startswith('fit'):
        assert not (tmp_path / 'new').exists(), snapshot(tmp_path / 'new')
    if writer.reruns:
        out = tmp_path / 'old'
        before = _earlier_run(writer, inputs, out)
        line = error_line(run_limited(*writer.argv(inputs, out), file_size_bytes=writer.limit_bytes))
        assert str(out) in line, line
        assert snapshot(out) == before


@pytest.mark.parametrize('read_only', [False, True], ids=['full', 'read-only'])
@pytest.mark.parametrize('writer', [w for w in WRITERS if w.name != 'fit --out'], ids=lambda w: w.name)
def test_a_full_or_read_only_file_system_is_one_line_and_leaves_nothing(writer, inputs, tmp_path, read_only):
    with tmpfs(tmp_path / 'fs', '64k', read_only) as mount:
        result = run_cli(*(str(a) for a in writer.argv(inputs, mount / 'out')))
        line = error_line(result)
        reason = 'Read-only file system' if read_only else ('No space left on device', 'database or disk is full')
        assert any(r in line for r in ((reason,) if read_only else reason)), line
        assert list(mount.iterdir()) == []


def test_fit_out_on_a_full_file_system_keeps_the_earlier_file(inputs, tmp_path):
    with tmpfs(tmp_path / 'fs', '4k') as mount:
        earlier = mount / 'fitted.yaml'
        earlier.write_text('# an earlier fit\n' + 'x' * 3000)        # the one page is taken
        writer = next(w for w in WRITERS if w.name == 'fit --out')
        line = error_line(run_cli(*(str(a) for a in writer.argv(inputs, mount))))
        assert 'No space left on device' in line and 'fitted.yaml' in line, line
        assert sorted(p.name for p in mount.iterdir()) == ['fitted.yaml']
        assert earlier.read_text().startswith('# an earlier fit')


# ---- SIGTERM while writing: exit 143, one line, the hidden staging folder gone

def _terminate_while_staging(argv: list[object], out: Path, prefix: str) -> None:
    """Start ``tyre-wave ARGV``, SIGTERM it once its hidden staging folder is in ``out``; check exit 143, one line."""
    proc = subprocess.Popen(cli_command(*argv), cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_for(lambda: out.is_dir() and any(p.name.startswith(prefix) for p in out.iterdir()), proc,
             what='the staging folder')
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert err.strip().splitlines()[-1] == f'tyre-wave {argv[0]}: terminated' and 'Traceback' not in err, err


@pytest.mark.long
def test_sigterm_while_drawing_figures_keeps_the_earlier_ones(tmp_path):
    out = tmp_path / 'out'
    assert cli('figures', '--only', 'sidewall', '--quiet', '--out', out) == 0
    before = snapshot(out)
    _terminate_while_staging(['figures', '--quiet', '--out', out], out, '.figures.partial-')
    assert snapshot(out) == before


def test_sigterm_while_estimating_leaves_nothing(tmp_path):
    big = write_samples_csv(tmp_path / 'big.csv', seconds=240.0)
    out = tmp_path / 'new' / 'out'
    _terminate_while_staging(['estimate', big, '--out', out], out, '.estimate.partial-')
    assert not (tmp_path / 'new').exists(), snapshot(tmp_path / 'new')
