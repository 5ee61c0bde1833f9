"""tools/setup_env.sh: missing system prerequisites are named with the command that installs them."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from helpers.paths import REPO


def _fake_path(tmp_path, keep):
    bin_dir = tmp_path / 'bin'
    bin_dir.mkdir()
    for name in keep:
        # The real CPython 3.11 behind this venv (a pyenv shim on PATH would need pyenv's PATH).
        found = str(Path(sys.base_prefix) / 'bin' / 'python3.11') if name == 'python3.11' else shutil.which(name)
        if not Path(found or '/nonexistent').exists():
            found = None
        if found is None:
            pytest.skip(f'{name} is not on this machine')
        os.symlink(found, bin_dir / name)
    return str(bin_dir)


@pytest.mark.parametrize(('missing', 'message'), [
    ('cmake', 'cmake (apt-get install cmake)'),
    ('c++', 'a C++ compiler (apt-get install g++)'),
])
def test_missing_prerequisite_is_named(tmp_path, missing, message):
    tools = {'python3.11', 'dirname', 'cmake', 'c++', 'g++', 'cc', 'gcc'}
    if missing == 'c++':
        tools -= {'c++', 'g++'}
    else:
        tools.discard(missing)
    env = {'PATH': _fake_path(tmp_path, sorted(tools)), 'HOME': str(tmp_path)}
    result = subprocess.run(['/bin/bash', str(REPO / 'tools' / 'setup_env.sh')], env=env, capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 1, result.stdout + result.stderr
    assert 'missing system prerequisites' in result.stderr and message in result.stderr, result.stderr
    assert 'Traceback' not in result.stderr
    assert not (tmp_path / '.venv').exists()


def _ament_index_step() -> str:
    """Return the Python of setup_env.sh's step that registers the package in the venv's ament index."""
    text = (REPO / 'tools' / 'setup_env.sh').read_text()
    return text.split('"$py" - "$root" "$venv" <<\'PY\'', 1)[1].split('\n', 1)[1].split('\nPY\n', 1)[0]


def test_ament_index_step_installs_colcons_layout_and_replaces_a_stale_one(tmp_path):
    """Run on a stand-in venv: the layout of a colcon install, as links into the checkout and to bin/ scripts."""
    venv = tmp_path / 'venv'
    (venv / 'bin').mkdir(parents=True)
    for script in ('tyre_wave_node', 'tyre_wave_lifecycle_node', 'spectrum_estimator_node', 'tyre-wave'):
        (venv / 'bin' / script).write_text('#!/bin/sh\necho "$0"\n')
        (venv / 'bin' / script).chmod(0o755)
    stale = venv / 'share' / 'tyre_wave_ros' / 'launch' / 'removed.launch.py'
    stale.parent.mkdir(parents=True)
    stale.write_text('')
    (venv / 'lib' / 'tyre_wave_ros').mkdir(parents=True)
    (venv / 'lib' / 'tyre_wave_ros' / 'old_executable').write_text('')
    for _ in range(2):                                   # a second run finds its own output and replaces it
        result = subprocess.run([sys.executable, '-', str(REPO), str(venv)], input=_ament_index_step(),
                                capture_output=True, text=True, timeout=60)
        assert result.returncode == 0, result.stderr
    assert (venv / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'tyre_wave_ros').samefile(
        REPO / 'resource' / 'tyre_wave_ros')
    share = venv / 'share' / 'tyre_wave_ros'
    assert (share / 'package.xml').samefile(REPO / 'package.xml')
    assert sorted(p.name for p in (share / 'launch').iterdir()) == sorted(p.name for p in (REPO / 'launch').glob(
        '*.launch.py'))
    assert sorted(p.name for p in (share / 'config').glob('*.yaml')) == sorted(p.name for p in (REPO / 'config').glob(
        '*.yaml'))
    assert (share / 'config' / 'estimator' / 'spectrum_estimator.yaml').is_file()
    assert (share / 'docs' / 'example_displacement_spectrum.csv').is_file()
    lib = venv / 'lib' / 'tyre_wave_ros'
    assert sorted(p.name for p in lib.iterdir()) == ['spectrum_estimator_node', 'tyre-wave', 'tyre_wave_lifecycle_node',
                                                     'tyre_wave_node']
    run = subprocess.run([str(lib / 'tyre_wave_node')], capture_output=True, text=True, timeout=30)
    assert run.stdout.strip() == str(lib / 'tyre_wave_node')           # runs the venv's bin/ script
    assert os.readlink(lib / 'tyre_wave_node') == '../../bin/tyre_wave_node'   # relative: moves with the venv
    assert not any(p.is_symlink() and not p.exists() for p in venv.rglob('*'))       # no dangling link
