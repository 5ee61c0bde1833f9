"""rclpy's executors, quiet when a signal cuts their construction short; the choice by ``executor_threads``.

rclpy's ``Executor.__del__`` reads ``self._sigint_gc``, which the constructor
sets only once the context is checked: an executor built on a context a
signal has just shut down raised, and its ``__del__`` then printed
"Exception ignored ... AttributeError" with a traceback.  The subclasses here
give the attribute a class default.
"""

from __future__ import annotations

from typing import Any

from rclpy.executors import Executor, MultiThreadedExecutor, SingleThreadedExecutor

__all__ = ['QuietMultiThreadedExecutor', 'QuietSingleThreadedExecutor', 'executor_for']


class QuietSingleThreadedExecutor(SingleThreadedExecutor):
    """A SingleThreadedExecutor whose ``__del__`` stays quiet after a constructor cut short."""

    _sigint_gc: Any = None


class QuietMultiThreadedExecutor(MultiThreadedExecutor):
    """A MultiThreadedExecutor whose ``__del__`` stays quiet after a constructor cut short."""

    _sigint_gc: Any = None


def executor_for(threads: int) -> Executor:
    """Return a multi-threaded executor of ``threads`` threads if more than 1, else a single-threaded one."""
    return QuietMultiThreadedExecutor(num_threads=threads) if threads > 1 else QuietSingleThreadedExecutor()
