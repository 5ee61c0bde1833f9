"""Both nodes under ``use_sim_time``: /diagnostics on wall time with or without a /clock, stamps on the node's clock.

A timer on the node's clock stands still under ``use_sim_time`` until a
``/clock`` arrives, and the nodes' diagnostics were silent then.  They run on
the steady clock now; each DiagnosticArray is still stamped with the node's
(simulated) time, as every stamp of a simulation is.
"""

from __future__ import annotations

import time

import pytest

from helpers.estimator import EstimatorProcess
from helpers.node import RosClient, stop_process

pytestmark = [pytest.mark.ros, pytest.mark.long]

PERIOD_S = 0.2


class Diagnostics:
    """The DiagnosticArray messages of one node, with their stamps, and a /clock publisher."""

    def __init__(self, ros: RosClient, prefix: str) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        self.ros = ros
        self.arrays: list = []
        self._prefix = prefix
        ros.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_array, 50)
        self._clock = ros.node.create_publisher(Clock, '/clock', QoSProfile(depth=1,
                                                                             reliability=ReliabilityPolicy.RELIABLE))

    def _on_array(self, msg) -> None:
        if any(s.name.startswith(self._prefix) for s in msg.status):
            self.arrays.append((time.monotonic(), msg))

    def wait(self, count: int, timeout_s: float = 30.0) -> list:
        """Wait for ``count`` more arrays of the node; return them as (arrival time, message)."""
        first = len(self.arrays)
        self.ros.spin_until(lambda: len(self.arrays) >= first + count, timeout_s,
                            f'{count} diagnostics of {self._prefix} (got {len(self.arrays) - first})')
        return self.arrays[first:first + count]

    def publish_clock(self, seconds: int) -> None:
        from rosgraph_msgs.msg import Clock

        msg = Clock()
        msg.clock.sec = seconds
        self._clock.publish(msg)


def _check(ros: RosClient, prefix: str, proc) -> None:
    diagnostics = Diagnostics(ros, prefix)
    # Started (its start-up line), however long that takes on a loaded machine; from then on the period counts.
    ros.spin_until(lambda: 's of wall time' in proc.output() or proc.proc.poll() is not None, 90.0, 'the start-up')
    # No /clock at all: the diagnostics still come every period of wall time, stamped with time 0.
    arrays = diagnostics.wait(6)
    assert proc.proc.poll() is None, proc.output()
    spacing = (arrays[-1][0] - arrays[0][0]) / (len(arrays) - 1)
    assert spacing < 10 * PERIOD_S, spacing
    assert all(m.header.stamp.sec == 0 and m.header.stamp.nanosec == 0 for _, m in arrays[1:])
    # A /clock that stands still at 5000 s: the diagnostics go on every period, stamped 5000 s.
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline:
        diagnostics.publish_clock(5000)
        [(_, msg)] = diagnostics.wait(1)
        if msg.header.stamp.sec == 5000:
            break
    assert msg.header.stamp.sec == 5000, msg.header.stamp
    diagnostics.publish_clock(5000)
    arrays = diagnostics.wait(5)
    assert all(m.header.stamp.sec == 5000 for _, m in arrays[1:]), [m.header.stamp for _, m in arrays]


def test_the_tyre_node_reports_under_sim_time_without_a_clock(ros_domain_id, start_node):
    proc = start_node('-p', 'use_sim_time:=true', '-p', f'diagnostics_period_s:={PERIOD_S}', namespace='/sim_time')
    ros = RosClient('sim_time_tyre_test')
    try:
        _check(ros, '/sim_time/tyre_wave_node:', proc)
    finally:
        ros.close()
    assert proc.stop() == 0, proc.output()


def test_the_estimator_reports_under_sim_time_without_a_clock(ros_domain_id):
    proc = EstimatorProcess(['-p', 'use_sim_time:=true', '-p', f'diagnostics_period_s:={PERIOD_S}'], '/sim_time')
    ros = RosClient('sim_time_estimator_test')
    try:
        _check(ros, '/sim_time/spectrum_estimator_node:', proc)
    finally:
        ros.close()
        stop_process(proc)
