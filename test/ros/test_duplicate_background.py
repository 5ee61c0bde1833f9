"""The duplicate-name check runs beside serving: the node answers before ``duplicate_check_s`` has passed.

``duplicate_check_s`` used to be a wait before the node created its service
(most of its start-up time).  Now the node serves at once and looks at the
ROS graph in the background for that long.  (Twins found during and after the
check: test_duplicate_warning.py; the refusal of a later node without
``allow_duplicate_name``: test_node_startup.py.)
"""

from __future__ import annotations

import time

import pytest

from helpers.node import RosClient

pytestmark = pytest.mark.ros

#: The longest check the setting allows: a node that waited for it before serving could not answer in time.
CHECK_S = 60.0


@pytest.fixture()
def ros(ros_domain_id):
    client = RosClient('duplicate_background_test')
    try:
        yield client
    finally:
        client.close()


def test_the_node_answers_before_its_duplicate_check_has_passed(ros, start_node):
    spawned = time.monotonic()
    proc = start_node('-p', f'duplicate_check_s:={CHECK_S}', namespace='/dup_bg_fast')
    response = ros.stiffness('/dup_bg_fast', 'sidewall_vertical_input', [10.0, 100.0], proc)
    answered_s = time.monotonic() - spawned
    assert response.success and len(response.value.real) == 2, response
    assert answered_s < CHECK_S / 2, answered_s          # the check has not passed: the node did not wait for it
    assert proc.proc.poll() is None, proc.output()
    assert proc.stop() == 0, proc.output()
