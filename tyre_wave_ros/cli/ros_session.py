"""What the ROS client subcommands share: names, an rclpy session of their own, the interfaces, timeouts.

``rclpy`` and the interface packages are imported inside the functions only, so
that importing this module (and the subcommand modules that use it) needs no ROS.
"""

from __future__ import annotations

import os
import re
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import SimpleNamespace
from typing import Any

import numpy as np

from .arguments import MAX_WAIT_S, CliError

__all__ = ['DEFAULT_TIMEOUT_S', 'RosSession', 'check_timeout', 'interfaces', 'qualified_name', 'ros_session']

#: Seconds a client subcommand waits for the node to appear, and again for each answer, unless told.
DEFAULT_TIMEOUT_S = 5.0
_NAME = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')


def qualified_name(namespace: str, relative: str) -> str:
    """Return ``relative`` in ``namespace`` as an absolute ROS name; raise :class:`CliError` if invalid.

    An absolute ``relative`` (``/vehicle/wheel/stiffness``) is returned as it is, after the same check.
    """
    parts = [p for p in namespace.strip().split('/') if p]
    for part in parts:
        if not _NAME.fullmatch(part):
            raise CliError(f'--namespace {namespace!r} is not a valid ROS namespace (letters, digits, _ and /; '
                           'each part starts with a letter or _)')
    names = [p for p in relative.strip().split('/') if p]
    if not names or not all(_NAME.fullmatch(p) for p in names):
        raise CliError(f'{relative!r} is not a valid ROS name (letters, digits, _ and /; each part starts with a '
                       'letter or _)')
    return '/' + '/'.join(names if relative.strip().startswith('/') else [*parts, *names])


class RosSession:
    """An rclpy context of its own with one node and an executor."""

    def __init__(self, rclpy: Any, name: str) -> None:
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        self.context = rclpy.Context()
        rclpy.init(args=['tyre-wave'], context=self.context)
        self.node = Node(f'{name}_{os.getpid()}', context=self.context, start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, done: Callable[[], bool], deadline: float) -> bool:
        """Process callbacks until ``done()`` or the monotonic ``deadline``; return ``done()``."""
        while not done():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return done()
            self.executor.spin_once(timeout_sec=min(0.05, remaining))
        return True


@contextmanager
def ros_session(name: str) -> Iterator[RosSession]:
    """Yield a :class:`RosSession`; turn a missing ROS installation into :class:`CliError`; always clean up."""
    try:
        import rclpy
        from rclpy.executors import ExternalShutdownException
    except ImportError as exc:
        raise CliError(f'this subcommand needs ROS 2 (rclpy), which is not importable here: {exc}') from None
    session = RosSession(rclpy, name)
    try:
        yield session
    except ExternalShutdownException:
        raise KeyboardInterrupt from None
    finally:
        session.executor.shutdown()
        session.node.destroy_node()
        rclpy.try_shutdown(context=session.context)


def interfaces() -> Any:
    """Return the interface modules as ``.msg`` and ``.srv``; :class:`CliError` if they are not importable."""
    try:
        from tyre_wave_interfaces import msg, srv
    except ImportError as exc:
        raise CliError(f'the tyre_wave_interfaces package is not importable here: {exc}') from None
    return SimpleNamespace(msg=msg, srv=srv)


def check_timeout(timeout_s: float) -> float:
    """Return ``timeout_s`` if it is > 0 and at most :data:`.arguments.MAX_WAIT_S` (a day); else :class:`CliError`.

    Called first by every client subcommand, before any ROS work: a timeout of
    ``1e300`` s would wait for ever as surely as ``inf`` (refused too).
    """
    if not (np.isfinite(timeout_s) and 0 < timeout_s <= MAX_WAIT_S):
        raise CliError(f'--timeout must be a positive number of seconds, at most {MAX_WAIT_S:g} (a day), got '
                       f'{timeout_s:g}')
    return timeout_s
