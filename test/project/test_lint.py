"""Lint in the suite, as ROS packages do (ament_flake8 / ament_pep257), here with ruff."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from helpers.paths import REPO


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
