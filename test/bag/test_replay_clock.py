"""``tyre-wave replay --clock``: the bag's record time on /clock, followed by a real node under ``use_sim_time``."""

from __future__ import annotations

import threading

import pytest

from helpers.bag import cli, make_bag, read_topic
from helpers.node import RosClient

pytestmark = [pytest.mark.ros, pytest.mark.long]

INPUT = '/contact_patch/displacement_spectrum'


def test_replay_publishes_the_bag_time_and_a_sim_time_node_follows_it(tmp_path, start_node):
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    bag = make_bag(tmp_path / 'example', 'sqlite3', messages=30, bins=16)    # one message every 0.1 s
    record_ns = [t for t, _ in read_topic(bag, INPUT)]
    first, last = record_ns[0], record_ns[-1]
    proc = start_node('-p', 'use_sim_time:=true', '-p', 'diagnostics_period_s:=0.1', namespace='/clocked')
    ros = RosClient('replay_clock_test')
    clock_ns: list[int] = []
    stamps_ns: list[int] = []

    def on_diagnostics(msg) -> None:
        if any(s.name.startswith('/clocked/tyre_wave_node:') for s in msg.status):
            stamps_ns.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)

    ros.node.create_subscription(Clock, '/clock', lambda m: clock_ns.append(m.clock.sec * 1_000_000_000
                                                                             + m.clock.nanosec),
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    ros.node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 50)
    result: list[int] = []
    # Rate 1: 3 s of bag time in 3 s, so that the node's diagnostics (every 0.1 s) are stamped along the way.
    replay = threading.Thread(target=lambda: result.append(cli('replay', bag, '--namespace', '/clocked', '--rate',
                                                               '1', '--clock', '--wait', '30')))
    try:
        replay.start()
        while replay.is_alive():
            ros.spin_for(0.05)
        ros.spin_for(0.5)
    finally:
        replay.join(60)
        ros.close()
    assert proc.stop() == 0, proc.output()
    assert result == [0], proc.output()
    # /clock: the bag's record times, never backwards, from the first message to the last, 40 times a second.
    assert clock_ns and clock_ns == sorted(clock_ns)
    assert first <= min(clock_ns) and max(clock_ns) == last
    assert set(record_ns) <= set(clock_ns)                     # each message's time just before it is sent
    between = [t for t in clock_ns if first < t < last and t not in record_ns]
    assert len(between) >= 40, len(between)                    # 3 s at 40 Hz, interpolated between messages
    # The node's time followed: its diagnostics during the replay are stamped with bag times.
    followed = [t for t in stamps_ns if first <= t <= last]
    assert len(followed) >= 10, (stamps_ns[:5], first, last)
    assert followed == sorted(followed)


def test_a_bad_clock_rate_is_refused_in_one_line(tmp_path):
    from helpers.bag import one_line_error, run_cli

    result = run_cli('replay', str(tmp_path / 'no_bag'), '--clock', '--clock-hz', '0')
    assert result.returncode == 2
    line = one_line_error(result.stderr)
    assert '--clock-hz' in line and '0.1 to 1000' in line, line
