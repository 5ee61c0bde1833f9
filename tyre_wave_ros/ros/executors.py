"""rclpy's executors, quiet when a signal cuts their construction short; the choice by ``executor_threads``.

Also :class:`EventHandlerGroup`: a node's QoS event handlers as one waitable.

rclpy's ``Executor.__del__`` reads ``self._sigint_gc``, which the constructor
sets only once the context is checked: an executor built on a context a
signal has just shut down raised, and its ``__del__`` then printed
"Exception ignored ... AttributeError" with a traceback.  The subclasses here
give the attribute a class default.
"""

from __future__ import annotations

from typing import Any

from rclpy.callback_groups import CallbackGroup
from rclpy.event_handler import EventHandler
from rclpy.exceptions import InvalidHandle
from rclpy.executors import Executor, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.waitable import NumberOfEntities, Waitable

__all__ = ['EventHandlerGroup', 'QuietMultiThreadedExecutor', 'QuietSingleThreadedExecutor', 'executor_for']


class QuietSingleThreadedExecutor(SingleThreadedExecutor):
    """A SingleThreadedExecutor whose ``__del__`` stays quiet after a constructor cut short."""

    _sigint_gc: Any = None


class QuietMultiThreadedExecutor(MultiThreadedExecutor):
    """A MultiThreadedExecutor whose ``__del__`` stays quiet after a constructor cut short."""

    _sigint_gc: Any = None


def executor_for(threads: int) -> Executor:
    """Return a multi-threaded executor of ``threads`` threads if more than 1, else a single-threaded one."""
    return QuietMultiThreadedExecutor(num_threads=threads) if threads > 1 else QuietSingleThreadedExecutor()


class EventHandlerGroup(Waitable):
    """The QoS event handlers of one node as one waitable of the executor.

    rclpy makes each event handler (an incompatible-QoS warning, a message-lost
    count) a waitable of its own, and the executor pays its Python bookkeeping
    per waitable on every wake-up, i.e. on every request and every chunk; in one
    group it pays it once.  The handlers keep their callbacks and run, as
    before, on the executor's thread when their event fires; the group runs in
    the node's default callback group.
    """

    def __init__(self, callback_group: CallbackGroup) -> None:
        super().__init__(callback_group)
        self.handlers: list[EventHandler] = []
        self._entered: list[EventHandler] = []     # the handlers in the wait set being built
        self._ready: list[EventHandler] = []

    def is_ready(self, wait_set: Any) -> bool:
        """Return whether an event of a handler in the wait set fired."""
        self._ready = [h for h in self._entered if h.is_ready(wait_set)]
        return bool(self._ready)

    def take_data(self) -> list[tuple[EventHandler, Any]]:
        """Take the events of the handlers that fired."""
        ready, self._ready = self._ready, []
        return [(h, h.take_data()) for h in ready]

    async def execute(self, taken_data: list[tuple[EventHandler, Any]]) -> None:
        """Run the callbacks of the events taken."""
        for handler, data in taken_data or ():
            await handler.execute(data)

    def get_num_entities(self) -> NumberOfEntities:
        """Return one event per handler in the wait set being built."""
        return NumberOfEntities(num_events=len(self._entered))

    def add_to_wait_set(self, wait_set: Any) -> None:
        """Add every handler's event to ``wait_set``."""
        for h in self._entered:
            h.add_to_wait_set(wait_set)

    def __enter__(self) -> None:
        """Mark the handlers in use; a destroyed one is left out of this wait set."""
        self._entered = []
        for h in list(self.handlers):
            try:
                h.__enter__()
            except InvalidHandle:
                continue
            self._entered.append(h)

    def __exit__(self, *exc: Any) -> None:
        """Mark the handlers entered not in use."""
        for h in reversed(self._entered):
            h.__exit__(*exc)
