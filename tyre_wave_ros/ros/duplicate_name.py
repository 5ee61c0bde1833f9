"""Another ``tyre_wave_node`` with the same fully qualified name: looked for in the background while serving.

Two nodes with one name both answer every request and every spectrum, so the
second one usually means a forgotten namespace.  Each node names itself on
``/diagnostics`` by an *instance* text ``<start time ns>:<host>:<pid>``.  The
check is off the start-up path: the node serves at once, and
:meth:`DuplicateNames.watch` looks at the ROS graph on a timer for
``duplicate_check_s`` after start (and the diagnostics go on counting after
that).  A twin found in the graph is counted, warned about and reported on
``/diagnostics`` at once.  Only a twin heard on ``/diagnostics`` decides who
stops (the graph can still list a node that has just stopped): the node that
started later stops with an error as soon as it hears the earlier one, unless
``allow_duplicate_name`` is true.  While running, :meth:`DuplicateNames.refresh`
counts them for the diagnostics, warns when the count rises and says so when
it is back to one.  There a twin counts while it is heard on ``/diagnostics``;
a graph entry never heard counts only for a start-up's grace (a starting twin
may be silent for its first diagnostics period), since a process that was
killed stays in the graph until its DDS lease expires, tens of seconds, and
the surviving node would go on warning about a node that has exited.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Callable

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.timer import Timer

from ..model.parameters import ParameterError
from .diagnostics import DIAGNOSTICS_TOPIC
from .qos import NO_SUBSCRIPTION_EVENTS

__all__ = ['KNOWN_TWIN_S', 'LOOK_PERIOD_S', 'DuplicateNames', 'instance_text', 'started_key']

#: Seconds a twin heard on /diagnostics stays known: a graph entry of a known twin that has gone silent is
#: taken as that twin's leftover (a killed process is listed until its DDS lease expires), not as a new node.
KNOWN_TWIN_S = 60.0
#: Seconds between two looks at the ROS graph during ``duplicate_check_s`` after start.
LOOK_PERIOD_S = 0.1


def instance_text() -> str:
    """Return this process's instance text ``<start time ns>:<host>:<pid>`` (who started first, if two meet)."""
    return f'{time.time_ns()}:{socket.gethostname()}:{os.getpid()}'


def started_key(instance: str) -> tuple[int, str, int] | None:
    """Return the sort key (start time ns, host, pid) of a node instance text ``ns:host:pid``, None if malformed."""
    try:
        started, host, pid = instance.split(':')
        return int(started), host, int(pid)
    except ValueError:
        return None


class DuplicateNames:
    """Count the nodes with ``node``'s fully qualified name; refuse to be the later of two unless allowed.

    Parameters
    ----------
    node
        The node; its ``allow_duplicate_name``, ``duplicate_check_s`` and
        ``diagnostics_period_s`` parameters are declared (all read-only).
    instance
        The node's instance text (:func:`instance_text`, taken when its construction began).
    status_name
        The name of the node's DiagnosticStatus, by which a twin is recognised.
    """

    def __init__(self, node: Node, instance: str, status_name: str) -> None:
        self._node = node
        self.instance = instance
        self._status_name = status_name
        self._allow = bool(node.get_parameter('allow_duplicate_name').value)
        self._period_s = float(node.get_parameter('diagnostics_period_s').value)
        self._twins: dict[str, float] = {}   # instance -> monotonic time last seen on /diagnostics
        self._check_s = float(node.get_parameter('duplicate_check_s').value)
        self._unheard_since: float | None = None     # since when the graph lists nodes never heard
        self._look_timer: Timer | None = None        # the start-up look at the graph (watch)
        self._look_until = 0.0
        self._on_change: Callable[[], None] | None = None
        #: Nodes with this name at the last count (this one included).
        self.count = 1
        self._watch = node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics, 10,
                                               event_callbacks=NO_SUBSCRIPTION_EVENTS)

    def watch(self, started: float, on_change: Callable[[], None] | None = None) -> None:
        """Look for twins in the background until ``duplicate_check_s`` after ``started`` (monotonic s).

        Returns at once: a timer on the steady clock looks at the graph every
        :data:`LOOK_PERIOD_S` (at least once, also for ``duplicate_check_s`` 0)
        and counts again (:meth:`refresh`); when the count changes,
        ``on_change()`` runs (the node publishes its diagnostics at once, so
        that the twin hears it).  A later twin's refusal needs no timer: it
        stops as soon as it hears this node on ``/diagnostics``.
        """
        self._look_until = started + self._check_s
        self._on_change = on_change
        self._look_timer = self._node.create_timer(LOOK_PERIOD_S, self._look,
                                                   clock=Clock(clock_type=ClockType.STEADY_TIME))

    @property
    def watching(self) -> bool:
        """Whether the start-up look at the graph is still running (:meth:`watch`)."""
        return self._look_timer is not None

    def _look(self) -> None:
        """One look at the graph during the start-up check; the timer ends once ``duplicate_check_s`` has passed."""
        if time.monotonic() >= self._look_until and self._look_timer is not None:
            self._node.destroy_timer(self._look_timer)
            self._look_timer = None
        before = self.count
        if self.refresh() != before and self._on_change is not None:
            self._on_change()

    def nodes_with_the_name(self) -> int:
        """Return how many nodes (this one included) have the node's fully qualified name.

        The larger of what the ROS graph lists and what /diagnostics showed
        in the last three diagnostics periods (discovery may lag behind).
        """
        node = self._node
        me = (node.get_name(), node.get_namespace())
        listed = sum(1 for entry in node.get_node_names_and_namespaces() if tuple(entry) == me)
        recent = time.monotonic() - 3 * self._period_s - 1.0
        return max(listed, 1 + sum(1 for seen in self._twins.values() if seen > recent))

    def running(self) -> int:
        """Return how many nodes (this one included) with the name are running, as the diagnostics report it.

        The twins heard on /diagnostics in the last three diagnostics periods
        (and a second), plus the graph's entries of the name never heard, but
        those only for ``duplicate_check_s`` + 2 s + three periods (and a
        second) after they appeared: as long as a starting twin stays silent.
        """
        node = self._node
        now = time.monotonic()
        me = (node.get_name(), node.get_namespace())
        listed = sum(1 for entry in node.get_node_names_and_namespaces() if tuple(entry) == me)
        recent_s = 3 * self._period_s + 1.0
        heard = sum(1 for seen in self._twins.values() if now - seen <= recent_s)
        known = sum(1 for seen in self._twins.values() if now - seen <= KNOWN_TWIN_S)
        unheard = listed - 1 - known
        if unheard <= 0:
            self._unheard_since = None
            return 1 + heard
        if self._unheard_since is None:
            self._unheard_since = now
        grace_s = self._check_s + 2.0 + recent_s
        return 1 + heard + (unheard if now - self._unheard_since <= grace_s else 0)

    def refresh(self) -> int:
        """Count the running nodes with the name again; warn when there are more, say so when one is left."""
        count = self.running()
        if count > 1 and count > self.count:
            self._node.get_logger().warning(self._text(count))
        elif count == 1 and self.count > 1:
            self._node.get_logger().info(f'only this node named {self._node.get_fully_qualified_name()} is '
                                         'running again (the other has exited)')
        self.count = count
        return count

    def text(self) -> str:
        """Return the warning about the nodes with the name at the last count."""
        return self._text(self.count)

    def _text(self, count: int) -> str:
        return (f'{count} nodes named {self._node.get_fully_qualified_name()} are running; each answers every '
                'request and spectrum (start them in different namespaces)')

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        """Notice another node with this name by its diagnostics; the later one stops unless duplicates are allowed.

        Raises
        ------
        ParameterError
            (out of the executor, so that main exits with code 2) this node
            started after the other and ``allow_duplicate_name`` is false.
        """
        for status in msg.status:
            if status.name != self._status_name:
                continue
            other = next((kv.value for kv in status.values if kv.key == 'instance'), '')
            theirs, mine = started_key(other), started_key(self.instance)
            if other == self.instance or theirs is None:
                continue
            self._twins[other] = time.monotonic()
            if not self._allow and mine is not None and theirs < mine:
                pid, host = other.split(':')[2], other.split(':')[1]
                raise ParameterError(f'another node named {self._node.get_fully_qualified_name()} (pid {pid} on '
                                     f'{host}) is already running, so both would answer every request and '
                                     'spectrum; start this one in its own namespace (-r __ns:=/front_left), stop the '
                                     'other, or give -p allow_duplicate_name:=true')
