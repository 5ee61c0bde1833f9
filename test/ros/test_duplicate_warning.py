"""Two nodes with one name, then one: the survivor stops warning once the other has exited, even when it was killed.

A killed process stays in the ROS graph until its DDS lease expires (tens of
seconds with Fast DDS), and the surviving node counted the graph's entry: it
reported ``nodes_with_this_name`` 2 and ``WARN`` long after the other had
gone.  A twin now counts while it is heard on ``/diagnostics``.

The duplicate check runs beside serving (``duplicate_check_s`` after start):
a twin found during it is reported, and so is one started after it.
"""

from __future__ import annotations

import time

import pytest

from helpers.node import RosClient, status_values

pytestmark = [pytest.mark.ros, pytest.mark.long]

NS = '/dup_warning'
PERIOD_S = 0.2
#: A long start-up check: the twin below starts within it.
CHECK_S = 60.0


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


def test_a_twin_is_reported_during_its_check_and_after_the_first_nodes_check(ros_domain_id, start_node):
    ros = RosClient('duplicate_background_test')
    try:
        _both_report_the_twin(ros, start_node)
    finally:
        ros.close()


def _both_report_the_twin(ros, start_node):
    ns = '/dup_bg_late'
    # The first node's check is over at once (0 s): the twin below starts after it.
    first = start_node('-p', 'duplicate_check_s:=0.0', '-p', 'diagnostics_period_s:=0.2', namespace=ns)
    ros.wait_diagnostics(ns, lambda v: v['instance'].endswith(f':{first.proc.pid}'), 30.0)
    ros.diagnostics.clear()
    second = start_node('-p', 'allow_duplicate_name:=true', '-p', f'duplicate_check_s:={CHECK_S}', namespace=ns)
    # Both reports are collected in one pass, as they come.
    reports: dict[int, object] = {}

    def both_report_two() -> bool:
        while ros.diagnostics:
            status = ros.diagnostics.pop(0)
            values = status_values(status)
            if status.name.startswith(f'{ns}/tyre_wave_node:') and values['nodes_with_this_name'] == '2':
                reports.setdefault(int(values['instance'].rsplit(':', 1)[1]), status)
        return first.proc.pid in reports and second.proc.pid in reports

    try:
        ros.spin_until(both_report_two, 30.0, 'both nodes reporting two nodes with their name')
    except AssertionError:
        raise AssertionError(f'reports from {sorted(reports)} of {first.proc.pid}, {second.proc.pid}:\n'
                             f'{first.output()}\n{second.output()}') from None
    for status in reports.values():
        assert status.level == b'\x01' and f'2 nodes named {ns}/tyre_wave_node' in status.message, status
    ros.spin_until(lambda: f'2 nodes named {ns}/tyre_wave_node are running' in first.output(), 10.0,
                   "the first node's warning")
    assert f'2 nodes named {ns}/tyre_wave_node are running' in second.output(), second.output()
    assert second.stop() == 0 and first.stop() == 0
