"""Two nodes with one name, then one: the survivor stops warning once the other has exited, even when it was killed.

A killed process stays in the ROS graph until its DDS lease expires (tens of
seconds with Fast DDS), and the surviving node counted the graph's entry: it
reported ``nodes_with_this_name`` 2 and ``WARN`` long after the other had
gone.  A twin now counts while it is heard on ``/diagnostics``.
"""

from __future__ import annotations

import time

import pytest

from helpers.node import RosClient

pytestmark = [pytest.mark.ros, pytest.mark.long]

NS = '/dup_warning'
PERIOD_S = 0.2


@pytest.mark.long
def test_the_survivor_stops_warning_once_the_other_was_killed(ros_domain_id, start_node):
    ros = RosClient('duplicate_warning_test')
    try:
        first = start_node('-p', f'diagnostics_period_s:={PERIOD_S}', namespace=NS)
        ros.wait_diagnostics(NS, lambda v: True, 30.0)
        second = start_node('-p', 'allow_duplicate_name:=true', '-p', f'diagnostics_period_s:={PERIOD_S}',
                            namespace=NS)
        ros.wait_diagnostics(NS, lambda v: v['nodes_with_this_name'] == '2', 30.0)
        assert second.proc.poll() is None, second.output()
        second.proc.kill()                                  # no goodbye on DDS: the graph keeps listing it
        second.proc.wait()
        killed = time.monotonic()
        ros.diagnostics.clear()
        status, _ = ros.wait_diagnostics(
            NS, lambda v: v['instance'].endswith(f':{first.proc.pid}') and v['nodes_with_this_name'] == '1', 10.0)
        assert time.monotonic() - killed < 10.0
        assert status.level == b'\x00', status                       # OK again
        # ... and stays so: no warning about two nodes in its later reports or in its log.
        ros.diagnostics.clear()
        ros.spin_for(2.0)
        later = [s for s in ros.diagnostics if s.name.startswith(f'{NS}/tyre_wave_node:')]
        assert later and all(s.level == b'\x00' for s in later), later
        out = first.output()
        assert out.count('2 nodes named') == 1, out
        assert 'only this node named /dup_warning/tyre_wave_node is running again' in out, out
        assert first.stop() == 0, out
    finally:
        ros.close()
