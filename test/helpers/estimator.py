"""Helpers for the estimator-chain tests: the estimator executable as a subprocess, a sample publisher."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from helpers.node import NodeProcess
from helpers.paths import BIN, REPO


class EstimatorProcess(NodeProcess):
    """The real ``spectrum_estimator_node`` executable in a subprocess (stop/output as NodeProcess)."""

    def __init__(self, args: Sequence[str], namespace: str = '') -> None:  # noqa: D107 - as NodeProcess
        self.namespace = namespace
        exe = BIN / 'spectrum_estimator_node'
        cmd = [str(exe)] if exe.exists() else [sys.executable, '-m', 'tyre_wave_ros.ros.estimator_node']
        ros_args = list(args) + (['-r', f'__ns:={namespace}'] if namespace else [])
        self.command = cmd + ['--ros-args'] + ros_args
        self.stdout_path = Path(tempfile.mkstemp(prefix='spectrum_estimator_', suffix='.log')[1])
        self._log = self.stdout_path.open('wb')
        self.proc = subprocess.Popen(self.command, stdout=self._log, stderr=subprocess.STDOUT, cwd=REPO,
                                     env=dict(os.environ))


def samples_message(stamp_ns: int, rate_hz: float, values: Any, frame_id: str = 'test_wheel') -> Any:
    """Build a DisplacementSamples (no validation, so tests can send bad ones)."""
    from builtin_interfaces.msg import Time
    from std_msgs.msg import Header

    from tyre_wave_interfaces.msg import DisplacementSamples

    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    msg = DisplacementSamples(header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id))
    msg.sample_rate_hz = float(rate_hz)
    msg.displacement_m = np.asarray(values, dtype=float).tolist()
    return msg


def stamp_of(msg: Any) -> int:
    """Return a message's header stamp in ns."""
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
