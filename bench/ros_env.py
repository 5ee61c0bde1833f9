"""What the ROS benchmarks share: a hermetic ROS domain, spinning a floor node until it is stopped, stopping one."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import tempfile
from typing import Any

__all__ = ['reserve_domain', 'spin_until_stopped', 'stop']


def reserve_domain(stack: contextlib.ExitStack) -> int:
    """Reserve a machine-wide unique ROS domain and LOCALHOST discovery (before rclpy is initialised)."""
    import domain_coordinator

    domain = stack.enter_context(domain_coordinator.domain_id())
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    os.environ.setdefault('ROS_LOG_DIR', tempfile.mkdtemp(prefix='tyre_wave_bench_log_'))
    return domain


def spin_until_stopped(node: Any) -> int:
    """Spin ``node`` until SIGINT or an external shutdown; destroy it and shut rclpy down; return 0."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def stop(proc: subprocess.Popen, timeout_s: float = 10.0) -> None:
    """Stop a node process as Ctrl-C does (SIGINT); kill it if it has not exited within ``timeout_s``."""
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
