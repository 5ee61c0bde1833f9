"""The test fixture's isolation: a node in another ROS domain is invisible to this test process."""

from __future__ import annotations

import os

import pytest

from helpers.node import wait_for_service
from helpers.paths import DEFAULT_CONFIG

pytestmark = pytest.mark.ros


def test_environment_is_hermetic(ros_domain_id):
    assert os.environ['ROS_DOMAIN_ID'] == str(ros_domain_id)
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


def test_node_in_another_domain_is_not_seen(rclpy_context, start_node, ros_domain_id):
    import domain_coordinator
    import rclpy
    from rclpy.node import Node

    from tyre_wave_interfaces.srv import GetDynamicStiffness

    with domain_coordinator.domain_id() as other:
        assert other != ros_domain_id
        proc = start_node('--params-file', str(DEFAULT_CONFIG), namespace='/elsewhere',
                          env={'ROS_DOMAIN_ID': str(other)})
        # A client in the other domain sees the node: the check below can fail.
        other_context = rclpy.Context()
        rclpy.init(context=other_context, domain_id=other)
        try:
            there = Node('probe_there', context=other_context, start_parameter_services=False)
            wait_for_service(there, there.create_client(GetDynamicStiffness, proc.service_name()), proc)
            there.destroy_node()
        finally:
            rclpy.try_shutdown(context=other_context)
        # A client in this test's domain does not.
        here = Node('probe_here', context=rclpy_context, start_parameter_services=False)
        client = here.create_client(GetDynamicStiffness, proc.service_name())
        assert not client.wait_for_service(timeout_sec=2.0), 'a node in another ROS domain was visible'
        here.destroy_node()
        assert proc.stop() == 0
