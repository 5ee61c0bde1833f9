"""The plotting child of ``validate`` (bag/plot_worker.py): the same PNGs as drawn in-process.

A failed child falls back to in-process drawing with one warning line, and no child is left behind.

Each case runs in a fresh interpreter: the child is used only by the first validate of a process that has not
imported matplotlib and runs one thread (``plot_worker.worthwhile``), which a pytest worker is not.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from helpers.bag import make_bag
from helpers.paths import REPO

PNGS = ('spectrum.png', 'third_octave.png', 'level_difference.png')

SCRIPT = r'''
import json, multiprocessing, os, sys
from pathlib import Path

from tyre_wave_ros.bag import plot_worker
from tyre_wave_ros.bag.validate import validate_bag
from tyre_wave_ros.model.parameters import default_tyre

mode, bag, out = sys.argv[1], sys.argv[2], Path(sys.argv[3])
if mode == 'error':          # the child cannot draw (as a child whose matplotlib import fails)
    def _child(conn, parent_end):
        parent_end.close()
        conn.send(('error', 'ImportError: no matplotlib here'))
    plot_worker._child = _child
elif mode == 'crash':        # the child dies at once
    def _child(conn, parent_end):
        os._exit(3)
    plot_worker._child = _child
warnings = []
tyre = default_tyre()
validate_bag(bag, tyre, out / 'first', warn=warnings.append)
used = list(plot_worker._STARTED)
alive = [p.pid for p in multiprocessing.active_children()]
validate_bag(bag, tyre, out / 'second', warn=warnings.append)        # the second of a process: in-process
print(json.dumps({'started': used, 'alive_after_first': alive, 'warnings': warnings,
                  'started_after_second': list(plot_worker._STARTED)}))
'''


def _run(mode: str, bag: Path, out: Path) -> dict:
    proc = subprocess.run([sys.executable, '-c', SCRIPT, mode, str(bag), str(out)], capture_output=True, text=True,
                          cwd=REPO, timeout=180)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope='module')
def bag(tmp_path_factory) -> Path:
    return make_bag(tmp_path_factory.mktemp('plots') / 'bag', messages=6, bins=256)


# The two failures are long tests (CI runs them): each is a fresh interpreter validating twice with plots.
@pytest.mark.parametrize('mode', ['ok', pytest.param('error', marks=pytest.mark.long),
                                  pytest.param('crash', marks=pytest.mark.long)])
def test_child_plots_equal_in_process_plots(bag, tmp_path, mode):
    """The child draws with the same code as the parent: byte-identical PNGs; a failing child changes nothing."""
    report = _run(mode, bag, tmp_path)
    assert len(report['started']) == 1, report                      # the first validate started a child
    assert report['started_after_second'] == report['started']      # the second did not
    assert report['alive_after_first'] == [], report                # reaped when validate returned
    if mode == 'ok':
        assert report['warnings'] == []
    else:
        expected = 'ImportError: no matplotlib here' if mode == 'error' else 'exit code 3'
        assert len(report['warnings']) == 1 and expected in report['warnings'][0], report
        assert report['warnings'][0].startswith('warning: the plotting process failed')
    for name in PNGS:
        first, second = (tmp_path / run / name for run in ('first', 'second'))
        assert first.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
        assert first.read_bytes() == second.read_bytes(), name
    assert not any(p.name.startswith('.validate.partial-') for p in (tmp_path / 'first').iterdir())
