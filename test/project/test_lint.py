"""Lint in the suite, as ROS packages do (ament_flake8 / ament_pep257): ruff, and mypy as make lint runs it."""

from __future__ import annotations

import configparser
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from helpers.paths import BIN, REPO

#: The packages mypy.ini must check with every strict flag (no section of their own may relax one).
STRICT_PACKAGES = ('core', 'process', 'model', 'signal')


def test_ruff_clean():
    ruff = Path(sys.executable).parent / 'ruff'
    exe = str(ruff) if ruff.exists() else shutil.which('ruff')
    if exe is None:
        pytest.skip('ruff is not installed')
    result = subprocess.run([exe, 'check', '--no-cache', str(REPO)], capture_output=True, text=True, cwd=REPO)
    assert result.returncode == 0, result.stdout + result.stderr


def test_model_layer_imports_no_ros():
    """The model package must stay importable without ROS: no rclpy or message imports in it."""
    offenders = []
    for path in sorted((REPO / 'tyre_wave_ros' / 'model').rglob('*.py')):
        for line in path.read_text().splitlines():
            stripped = line.strip()
            if stripped.startswith(('import ', 'from ')) and any(
                    mod in stripped for mod in ('rclpy', 'tyre_wave_interfaces', 'rosbags', '_msgs')):
                offenders.append(f'{path.relative_to(REPO)}: {stripped}')
    assert not offenders, offenders


@pytest.mark.long
def test_mypy_clean():
    """Mypy with mypy.ini (strict for core, process, model, signal), from the venv, as make lint runs it."""
    mypy = BIN / 'mypy'
    if not mypy.exists():
        pytest.skip(f'mypy is not installed in {BIN} (requirements.txt pins it; tools/setup_env.sh installs it)')
    result = subprocess.run([str(mypy)], capture_output=True, text=True, cwd=REPO)
    assert result.returncode == 0, result.stdout + result.stderr


def test_mypy_config_is_strict_for_the_lower_packages():
    config = configparser.ConfigParser()
    config.read(REPO / 'mypy.ini')
    assert config.getboolean('mypy', 'strict')
    assert config.get('mypy', 'files') == 'tyre_wave_ros'
    patterns = [name.strip() for section in config.sections() if section.startswith('mypy-')
                for name in section.removeprefix('mypy-').split(',')]
    relaxed = [name for name in patterns if name.split('.')[0] == 'tyre_wave_ros'
               and (name.count('.') == 0 or name.split('.')[1] in (*STRICT_PACKAGES, '*'))]
    assert not relaxed, f'mypy.ini has a section of its own for {relaxed}'


def test_pre_commit_runs_ruff_and_mypy_from_the_venv_without_network():
    config = yaml.safe_load((REPO / '.pre-commit-config.yaml').read_text())
    assert [repo['repo'] for repo in config['repos']] == ['local']      # nothing to fetch
    hooks = {hook['id']: hook for hook in config['repos'][0]['hooks']}
    assert hooks['ruff']['entry'] == '.venv/bin/ruff check' and hooks['mypy']['entry'] == '.venv/bin/mypy'
    assert {hook['language'] for hook in hooks.values()} == {'system'}
    assert hooks['mypy']['pass_filenames'] is False                     # mypy.ini names the files
    makefile = (REPO / 'Makefile').read_text()
    lint = makefile.split('\nlint:', 1)[1].split('\n\n', 1)[0]
    assert '$(VENV)/bin/ruff check .' in lint and '$(VENV)/bin/mypy' in lint
