"""The colcon path: the README's colcon command builds both packages, and the result imports.

This stands in for a Jazzy workspace: the pip-installed ROS 2 in the venv is
the underlay (``AMENT_PREFIX_PATH``), the checkout is copied to
``<ws>/src/tyre_wave_ros`` (the README clones it), the README's ``ln -s`` line
links the interface package beside it, and the build command is taken verbatim
from the README.

Under ``make test`` the interface package is built with its C and Python
generators only (``TYRE_WAVE_INTERFACES_C_ONLY=ON`` in the environment, read by
its CMakeLists.txt; 18 instead of 34 CPU-s, the longest test of the suite).
``.ci/run`` runs this test again with ``TYRE_WAVE_INTERFACES_C_ONLY=OFF``: every
generator, as a Jazzy install builds it. The C++ headers are checked to be there
exactly when they were asked for.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from helpers.paths import REPO

#: Slow (a full colcon build of both packages): `.ci/run` runs it after `make test`, which leaves it out.
pytestmark = [pytest.mark.slow, pytest.mark.colcon]

_IGNORE = shutil.ignore_patterns('.venv', '.git', 'build', 'install', 'log', '__pycache__', '*.egg-info',
                                 '.pytest_cache', '.ruff_cache', 'figures', 'out')


def _readme_line(pattern: str) -> str:
    """Return the one line of the README's Jazzy section that matches ``pattern``."""
    text = (REPO / 'README.md').read_text()
    section = text.split('## On a normal ROS 2 Jazzy install (colcon)', 1)[1].split('\n## ', 1)[0]
    lines = re.findall(pattern, section, flags=re.M)
    assert len(lines) == 1, f'expected one line {pattern!r} in the README\'s colcon section, found {lines}'
    return lines[0].strip()


def readme_colcon_command() -> str:
    """Return the README's colcon build command (the line in its Jazzy section)."""
    return _readme_line(r'^(colcon build(?: .*)?)$')


def readme_link_command() -> str:
    """Return the README's line that links the interface package into the workspace's src/."""
    return _readme_line(r'^(ln -s \S+ src/\S+)$')


def test_readme_colcon_command_builds_and_imports(tmp_path):
    venv = Path(sys.executable).parent.parent
    if not (venv / 'bin' / 'colcon').exists():
        pytest.skip('colcon is not installed in this venv')
    ws = tmp_path / 'ws'
    shutil.copytree(REPO, ws / 'src' / 'tyre_wave_ros', ignore=_IGNORE)
    link = subprocess.run(['bash', '-c', readme_link_command()], cwd=ws, capture_output=True, text=True, timeout=60)
    assert link.returncode == 0, link.stderr
    env = dict(os.environ)
    env.update(VIRTUAL_ENV=str(venv), PATH=f'{venv / "bin"}{os.pathsep}{env.get("PATH", "")}',
               AMENT_PREFIX_PATH=str(venv))
    env.pop('PYTHONPATH', None)
    c_only = env.setdefault('TYRE_WAVE_INTERFACES_C_ONLY', 'ON').upper() in ('ON', '1', 'TRUE', 'YES')
    command = readme_colcon_command()
    build = subprocess.run(['bash', '-c', command], cwd=ws, env=env, capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, f'{command}\n{build.stdout[-4000:]}\n{build.stderr[-4000:]}'

    install = ws / 'install'
    # ros2 run layout: executables in lib/<package>, data in share/<package>.
    assert (install / 'tyre_wave_ros' / 'lib' / 'tyre_wave_ros' / 'tyre_wave_node').exists()
    assert (install / 'tyre_wave_ros' / 'lib' / 'tyre_wave_ros' / 'tyre-wave').exists()
    assert (install / 'tyre_wave_ros' / 'lib' / 'tyre_wave_ros' / 'spectrum_estimator_node').exists()
    assert (install / 'tyre_wave_ros' / 'share' / 'tyre_wave_ros' / 'config' / 'default_tyre.yaml').exists()
    # Where the README's colcon section points send-spectrum.
    share = install / 'tyre_wave_ros' / 'share' / 'tyre_wave_ros'
    assert (share / 'docs' / 'example_displacement_spectrum.csv').exists()
    assert list((install / 'tyre_wave_ros' / 'share' / 'tyre_wave_ros' / 'launch').glob('*.launch.py'))
    assert (install / 'tyre_wave_interfaces' / 'share' / 'ament_index' / 'resource_index' / 'packages'
            / 'tyre_wave_interfaces').exists()
    cpp_header = (install / 'tyre_wave_interfaces' / 'include' / 'tyre_wave_interfaces' / 'tyre_wave_interfaces'
                  / 'msg' / 'hub_force_spectrum.hpp')
    c_header = cpp_header.with_suffix('.h')
    assert c_header.exists(), c_header
    assert cpp_header.exists() is not c_only, (f'TYRE_WAVE_INTERFACES_C_ONLY={env["TYRE_WAVE_INTERFACES_C_ONLY"]}, '
                                               f'{cpp_header} exists: {cpp_header.exists()}')

    probe = (
        'import tyre_wave_interfaces.msg as m, tyre_wave_interfaces.srv as s, tyre_wave_ros\n'
        'from rclpy.serialization import serialize_message, deserialize_message\n'
        'msg = m.DisplacementSpectrum(frequencies_hz=[1.0, 2.0])\n'
        'msg.displacement_m.real = [1e-3, 2e-3]; msg.displacement_m.imag = [0.0, -1e-3]\n'
        'back = deserialize_message(serialize_message(msg), m.DisplacementSpectrum)\n'
        'assert list(back.displacement_m.imag) == [0.0, -1e-3]\n'
        'print(m.__file__); print(tyre_wave_ros.__file__); print(s.GetDynamicStiffness.Request().quantity == "")\n')
    run = subprocess.run(['bash', '-c', f'. install/setup.sh && python -c \'{probe}\''], cwd=ws, env=env,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    lines = run.stdout.split()
    assert lines[0].startswith(str(install / 'tyre_wave_interfaces')), lines
    assert lines[1].startswith(str(install / 'tyre_wave_ros')), lines
    assert lines[2] == 'True'
