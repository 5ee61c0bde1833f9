"""The QoS event handlers of a node as one waitable (ros/executors.py EventHandlerGroup, ros/startup.py).

The group must deliver the events as rclpy's own handlers do, and every way rclpy destroys an endpoint (plain,
lifecycle, the node itself) must find its handlers: rclpy removes them from its own list and fails otherwise.
"""

from __future__ import annotations

import time

import pytest


def test_an_incompatible_qos_event_reaches_its_callback_through_the_group(rclpy_context):
    from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    from tyre_wave_ros.ros.startup import CommandLineNode

    node = CommandLineNode('group_probe', context=rclpy_context, enable_rosout=False,
                           start_parameter_services=False)
    try:
        heard: list[str] = []
        pub = node.create_publisher(
            Float64, 'group_probe_topic', QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT),
            event_callbacks=PublisherEventCallbacks(incompatible_qos=lambda _: heard.append('publisher')))
        sub = node.create_subscription(
            Float64, 'group_probe_topic', lambda _: None,
            QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE),
            event_callbacks=SubscriptionEventCallbacks(incompatible_qos=lambda _: heard.append('subscription')))
        group = node._event_group
        assert group is not None
        own = [*pub.event_handlers, *sub.event_handlers]
        assert own and all(h in group.handlers for h in own)
        assert not any(h in list(node.waitables) for h in own)       # grouped, not one waitable each
        executor = SingleThreadedExecutor(context=rclpy_context)
        executor.add_node(node)
        deadline = time.monotonic() + 10.0
        while set(heard) != {'publisher', 'subscription'} and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        assert set(heard) == {'publisher', 'subscription'}, heard
        assert node.destroy_publisher(pub) and node.destroy_subscription(sub)
        assert not any(h in group.handlers for h in own)
        executor.spin_once(timeout_sec=0.05)                           # a wait set without them
        executor.shutdown()
    finally:
        node.destroy_node()


@pytest.mark.parametrize('rounds', [2])
def test_lifecycle_cleanup_destroys_the_grouped_endpoints(rclpy_context, rounds):
    """Configure, activate, deactivate, cleanup twice (rclpy's destroy_lifecycle_publisher bypasses the override)."""
    from rclpy.lifecycle import TransitionCallbackReturn

    from tyre_wave_ros.ros.lifecycle_node import TyreWaveLifecycleNode

    node = TyreWaveLifecycleNode(context=rclpy_context)
    try:
        for _ in range(rounds):
            for step in (node.trigger_configure, node.trigger_activate, node.trigger_deactivate,
                         node.trigger_cleanup):
                assert step() == TransitionCallbackReturn.SUCCESS, step.__name__
            live = {h for endpoint in (*node.publishers, *node.subscriptions) for h in endpoint.event_handlers}
            assert set(node._event_group.handlers) == live
    finally:
        node.destroy_node()
