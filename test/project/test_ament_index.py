"""The pip (editable) install is a ROS package: the venv's ament index has what colcon would install.

``tools/setup_env.sh`` registers the package in the venv (the prefix that
``AMENT_PREFIX_PATH`` names) with the layout of a colcon install: the marker
``share/ament_index/resource_index/packages/tyre_wave_ros``, every data file of
setup.py under ``share/`` and every console script in ``lib/tyre_wave_ros/``, which
is where ``ros2 run``, ``ros2 pkg executables`` and ``ros2 launch`` look.  Checked
here with ``ament_index_python`` (what those commands use) and by running the node
found there.
"""

from __future__ import annotations

import os
import runpy
import subprocess
import sys
from pathlib import Path

import pytest

from helpers.node import NodeProcess, RosClient
from helpers.paths import REPO

VENV = Path(sys.executable).parent.parent


def _setup_arguments() -> dict:
    """Return the keyword arguments setup.py gives ``setuptools.setup`` (read as colcon reads them)."""
    import setuptools

    captured: dict = {}
    original = setuptools.setup
    setuptools.setup = lambda **kwargs: captured.update(kwargs)
    cwd = os.getcwd()
    try:
        os.chdir(REPO)
        runpy.run_path(str(REPO / 'setup.py'))
    finally:
        setuptools.setup = original
        os.chdir(cwd)
    return captured


def _console_scripts() -> set[str]:
    return {spec.split('=', 1)[0].strip() for spec in _setup_arguments()['entry_points']['console_scripts']}


@pytest.fixture()
def ament_prefix(monkeypatch: pytest.MonkeyPatch) -> Path:
    """Point ament_index_python at the venv alone, as ``export AMENT_PREFIX_PATH=$VIRTUAL_ENV`` does."""
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(VENV))
    return VENV


def test_the_venv_is_the_package_prefix_with_colcons_layout(ament_prefix):
    from ament_index_python.packages import (
        get_package_prefix,
        get_package_share_directory,
        get_packages_with_prefixes,
    )
    from ament_index_python.resources import get_resource

    assert get_packages_with_prefixes()['tyre_wave_ros'] == str(VENV)
    assert Path(get_package_prefix('tyre_wave_ros')) == VENV
    share = Path(get_package_share_directory('tyre_wave_ros'))
    assert share == VENV / 'share' / 'tyre_wave_ros'
    content, prefix = get_resource('packages', 'tyre_wave_ros')
    assert Path(prefix) == VENV
    # Every file colcon installs from setup.py's data_files, here the checkout's own file (edits show at once).
    data_files = _setup_arguments()['data_files']
    assert {destination for destination, _ in data_files} >= {
        'share/ament_index/resource_index/packages', 'share/tyre_wave_ros', 'share/tyre_wave_ros/launch',
        'share/tyre_wave_ros/config'}
    count = 0
    for destination, files in data_files:
        for path in files:
            installed = VENV / destination / Path(path).name
            assert installed.exists(), installed
            assert installed.samefile(REPO / path), installed
            count += 1
    assert count >= 10
    assert (share / 'package.xml').samefile(REPO / 'package.xml')
    assert sorted(p.name for p in (share / 'launch').glob('*.launch.py')) == sorted(
        p.name for p in (REPO / 'launch').glob('*.launch.py'))
    assert (share / 'config' / 'default_tyre.yaml').is_file()


def test_every_console_script_is_an_executable_of_the_package(ament_prefix):
    """What ``ros2 pkg executables tyre_wave_ros`` lists: the executable files in ``<prefix>/lib/<package>``."""
    from ament_index_python.packages import get_package_prefix

    lib = Path(get_package_prefix('tyre_wave_ros')) / 'lib' / 'tyre_wave_ros'
    executables = {p.name for p in lib.iterdir() if p.is_file() and os.access(p, os.X_OK)}
    expected = {'tyre_wave_node', 'tyre_wave_lifecycle_node', 'spectrum_estimator_node', 'tyre-wave'}
    assert executables == _console_scripts() == expected
    result = subprocess.run([str(lib / 'tyre-wave'), 'stiffness', '--quantity', 'sidewall_vertical_input',
                             '--frequencies-hz', '10'], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0 and '919253' in result.stdout, result.stdout + result.stderr


@pytest.mark.ros
def test_the_node_found_in_the_index_starts_with_the_installed_config(ament_prefix, ros_domain_id, monkeypatch):
    """``ros2 run tyre_wave_ros tyre_wave_node --ros-args --params-file <share>/config/front_left.yaml``."""
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    import helpers.node

    lib = Path(get_package_prefix('tyre_wave_ros')) / 'lib' / 'tyre_wave_ros'
    config = Path(get_package_share_directory('tyre_wave_ros')) / 'config' / 'front_left.yaml'
    monkeypatch.setattr(helpers.node, 'BIN', lib)          # NodeProcess runs <BIN>/tyre_wave_node: the indexed one
    proc = NodeProcess(['--params-file', str(config), '-p', 'surrogate.enabled:=false', '-r', '__ns:=/front_left'],
                       '/front_left')
    assert proc.command[0] == str(lib / 'tyre_wave_node')
    ros = RosClient('ament_index_client')
    try:
        response = ros.stiffness('/front_left', 'sidewall_vertical_input', [10.0], proc)
        assert response.success, response.message
        _, values = ros.wait_diagnostics('/front_left', lambda v: True)
        assert 'P=2.2 bar' in values['tyre'], values['tyre']
    finally:
        ros.close()
        rc = proc.stop()
    assert rc == 0, proc.output()
    proc.stdout_path.unlink(missing_ok=True)
