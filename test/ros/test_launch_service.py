"""Both launch files run by launch's own ``LaunchService``, as ``ros2 launch`` runs them, with the real nodes.

``launch`` and ``launch_ros`` are not on PyPI, so these tests run only where they are
installed into the venv (for example with the real Jazzy CLI of a throw-away clone);
elsewhere test_launch.py and test_psd_launch.py check the same files against stand-ins.
The launch files and executables are found through the ament index of the venv
(``tools/setup_env.sh`` registers the package there), so this is also what
``ros2 launch tyre_wave_ros FILE`` does after ``make setup``.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

# launch.launch_service, not launch: the checkout's launch/ folder is importable as a namespace package ``launch``.
pytest.importorskip('launch.launch_service', reason='launch is not installed in this venv (not on PyPI)')
pytest.importorskip('launch_ros', reason='launch_ros is not installed in this venv (not on PyPI)')

pytestmark = [pytest.mark.ros, pytest.mark.slow]

VENV = Path(sys.executable).parent.parent
WHEELS = ('front_left', 'front_right', 'rear_left', 'rear_right')

#: What ``ros2 launch PACKAGE FILE ARGS`` does (ros2launch.api.launch_a_launch_file): the file, found in the
#: package's share folder, included with the ``name:=value`` arguments, in a LaunchService whose return code is
#: the exit code.
RUNNER = '''
import os, sys
import launch
from ament_index_python.packages import get_package_share_directory
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import AnyLaunchDescriptionSource

path = os.path.join(get_package_share_directory('tyre_wave_ros'), 'launch', sys.argv[1])
arguments = sys.argv[2:]
service = launch.LaunchService(argv=arguments, noninteractive=True)
service.include_launch_description(launch.LaunchDescription([IncludeLaunchDescription(
    AnyLaunchDescriptionSource(path), launch_arguments=[tuple(a.split(':=', 1)) for a in arguments])]))
sys.exit(service.run())
'''


def _environment() -> dict[str, str]:
    prefix = os.environ.get('AMENT_PREFIX_PATH')
    return {**os.environ, 'AMENT_PREFIX_PATH': f'{VENV}{os.pathsep}{prefix}' if prefix else str(VENV),
            'RCUTILS_COLORIZED_OUTPUT': '0', 'PYTHONUNBUFFERED': '1'}


def _start(launch_file: str, *arguments: str) -> subprocess.Popen[str]:
    """Start the launch in a process group of its own (so that nothing it started can outlive the test)."""
    return subprocess.Popen([sys.executable, '-c', RUNNER, launch_file, *arguments], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=_environment(), start_new_session=True)


def _end(proc: subprocess.Popen[str], timeout_s: float = 60.0) -> str:
    """Wait for the launch to end (Ctrl-C to its group, then SIGKILL, past ``timeout_s``); return its output."""
    try:
        return proc.communicate(timeout=timeout_s)[0]
    except subprocess.TimeoutExpired:
        for sig, wait_s in ((signal.SIGINT, 20.0), (signal.SIGKILL, 10.0)):
            try:
                os.killpg(proc.pid, sig)
                return proc.communicate(timeout=wait_s)[0] + f'\n(ended by {sig.name} after {timeout_s} s)'
            except subprocess.TimeoutExpired:
                continue
            except ProcessLookupError:
                break
        return proc.communicate()[0]


def _launch(launch_file: str, *arguments: str, timeout_s: float = 120.0) -> tuple[int, str]:
    """Run the launch to its end; return its exit code and output."""
    proc = _start(launch_file, *arguments)
    out = _end(proc, timeout_s)
    return proc.returncode, out


def _bad_tyre(tmp_path: Path, wheel: str) -> Path:
    """Return a params file for ``wheel`` that parses but that the node refuses (a negative pressure)."""
    path = tmp_path / f'{wheel}.yaml'
    path.write_text('tyre_wave_node:\n  ros__parameters:\n    pressure_pa: -1.0e5\n')
    return path


@pytest.mark.parametrize('launch_file', ['four_wheels.launch.py', 'psd_chain.launch.py'])
def test_a_wheel_refusing_its_params_file_makes_the_launch_exit_1(ros_domain_id, tmp_path, launch_file):
    bad = _bad_tyre(tmp_path, 'rear_left')
    returncode, out = _launch(launch_file, f'rear_left_params:={bad}')
    assert returncode == 1, out
    assert 'the rear_left tyre_wave_node exited with code 2; shutdown_on_error ended the launch' in out, out
    assert re.search(r'pressure_pa', out), out          # the node's own one-line reason is shown too
    if launch_file == 'four_wheels.launch.py':
        # (The estimators of psd_chain, stopped while still importing, may print a KeyboardInterrupt traceback.)
        assert 'Traceback' not in out, out


def test_shutdown_on_error_false_keeps_the_failure_out_of_the_exit_code_until_the_end(ros_domain_id, tmp_path):
    """With ``shutdown_on_error:=false`` the other wheels run on; Ctrl-C then ends the launch as usual."""
    bad = _bad_tyre(tmp_path, 'front_right')
    proc = _start('four_wheels.launch.py', f'front_right_params:={bad}', 'shutdown_on_error:=false')
    lines = _read_until(proc, lambda seen: sum('loaded tyre' in line for line in seen) == 3
                        and any('exited with code 2' in line or 'process has died' in line for line in seen))
    # Not at once: launch writes 'process has died' from the coroutine that then marks the process ended, and
    # a SIGINT between the two (launch keeps Python's KeyboardInterrupt handler) ends that coroutine, so launch
    # waits for the dead process for good (SIGTERM, SIGKILL, a hang). Reacting to the line within microseconds
    # hits that window of launch itself; a Ctrl-C from a terminal does not.
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    out = ''.join(lines) + _end(proc)
    assert 'shutdown_on_error ended the launch' not in out, out
    assert proc.returncode == 0, out


def _read_until(proc: subprocess.Popen[str], done, timeout_s: float = 90.0) -> list[str]:
    """Return the launch's output lines up to the first at which ``done(lines)`` holds (fail on exit or time-out)."""
    lines: list[str] = []
    deadline = time.monotonic() + timeout_s
    assert proc.stdout is not None
    while not done(lines):
        line = proc.stdout.readline()
        if not line:
            pytest.fail(f'the launch ended (code {proc.wait()}) before it was ready:\n{"".join(lines)}')
        lines.append(line)
        if time.monotonic() > deadline:
            pytest.fail(f'not ready within {timeout_s} s:\n{"".join(lines)}{_end(proc, 0.1)}')
    return lines


@pytest.mark.parametrize('launch_file', ['four_wheels.launch.py', 'psd_chain.launch.py'])
def test_an_unknown_argument_is_refused_before_anything_starts(ros_domain_id, launch_file):
    returncode, out = _launch(launch_file, 'use_simtime:=true', timeout_s=60.0)
    assert returncode == 1, out
    assert f'{launch_file}: unknown launch argument use_simtime:=...' in out, out
    assert 'process started' not in out, out


def test_log_level_debug_with_a_namespace_gives_no_rcl_debug_lines(ros_domain_id):
    proc = _start('four_wheels.launch.py', 'namespace:=/vehicle1', 'log_level:=debug', 'use_sim_time:=true')
    lines = _read_until(proc, lambda seen: sum('loaded tyre' in line for line in seen) == 4)
    time.sleep(1.0)                        # rcl's debug lines come steadily once the nodes run: give them time
    proc.send_signal(signal.SIGINT)
    out = ''.join(lines) + _end(proc)
    assert proc.returncode == 0, out
    for wheel in WHEELS:
        assert f'[vehicle1.{wheel}.tyre_wave_node]: loaded tyre' in out, out
    rcl = re.findall(r'\[DEBUG\] \[[\d.]+\] \[(?:rcl|rmw)[^\]]*\]', out)
    assert rcl == [], rcl[:5]
