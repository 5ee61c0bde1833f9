"""The service events the node reads to count lost requests (ros/diagnostics.py RequestWatch, event_metadata).

The node takes its service's introspection events serialised and reads the
event type, client and sequence number at fixed CDR offsets; any other
encoding goes through rclpy's deserialisation.  Both must give what the typed
message holds, and both must count the requests a full queue dropped.
"""

from __future__ import annotations

import time

import pytest
from rclpy.serialization import serialize_message
from service_msgs.msg import ServiceEventInfo

from tyre_wave_ros.ros import diagnostics
from tyre_wave_ros.ros.diagnostics import event_metadata

pytestmark = pytest.mark.ros

EVENTS = [(ServiceEventInfo.REQUEST_RECEIVED, bytes(range(16)), 1),
          (ServiceEventInfo.RESPONSE_SENT, bytes(range(200, 216)), 2**40 + 7),
          (ServiceEventInfo.REQUEST_SENT, b'\xff' * 16, 2**63 - 1),
          (ServiceEventInfo.RESPONSE_RECEIVED, bytes(16), 0)]


def _event(service: str):
    """Return an empty event of ``service`` and one request it may carry (introspection of contents)."""
    from rcl_interfaces.srv import SetParameters

    from tyre_wave_interfaces.srv import GetDynamicStiffness

    if service == 'GetDynamicStiffness':
        return GetDynamicStiffness.Event(), GetDynamicStiffness.Request(frequencies_hz=[1.0, 2.0], quantity='x')
    return SetParameters.Event(), SetParameters.Request()


@pytest.mark.parametrize('event_type, gid, sequence_number', EVENTS)
@pytest.mark.parametrize('service', ['GetDynamicStiffness', 'SetParameters'])
@pytest.mark.parametrize('with_request', [False, True])
def test_the_fixed_offsets_read_what_the_typed_message_holds(service, with_request, event_type, gid,
                                                             sequence_number):
    event, request = _event(service)
    event.info.event_type = event_type
    event.info.stamp.sec, event.info.stamp.nanosec = 1_700_000_000, 999_999_999
    event.info.client_gid = list(gid)
    event.info.sequence_number = sequence_number
    if with_request:                      # the info comes first, whatever follows it
        event.request = [request]
    assert event_metadata(serialize_message(event)) == (event_type, gid, sequence_number)


def test_other_encodings_and_short_messages_are_left_to_deserialisation():
    from tyre_wave_interfaces.srv import GetDynamicStiffness

    event = GetDynamicStiffness.Event()
    event.info.sequence_number = 5
    data = serialize_message(event)
    assert data[:2] == b'\x00\x01'
    assert event_metadata(b'\x00\x00' + data[2:]) is None           # big-endian CDR
    assert event_metadata(b'\x00\x07' + data[2:]) is None           # XCDR2
    assert event_metadata(data[:40]) is None                        # cut inside sequence_number


@pytest.mark.parametrize('read', ['fixed offsets', 'deserialised'])
def test_requests_a_full_queue_dropped_are_counted(rclpy_context, monkeypatch, read):
    """Three requests of one client reach a server whose queue holds one: the one taken is number 3, 2 are lost."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile

    from tyre_wave_interfaces.srv import GetDynamicStiffness

    if read == 'deserialised':
        monkeypatch.setattr(diagnostics, 'event_metadata', lambda _data: None)
    server = Node('event_probe_server', context=rclpy_context, start_parameter_services=False)
    caller = Node('event_probe_client', context=rclpy_context, start_parameter_services=False)
    lost: list[int] = []
    answered: list[int] = []
    try:
        def answer(request, response):
            watch.drain()
            answered.append(1)
            return response

        service = server.create_service(GetDynamicStiffness, 'event_probe', answer, qos_profile=QoSProfile(depth=1))
        watch = diagnostics.RequestWatch(server, service, lost.append)
        client = caller.create_client(GetDynamicStiffness, 'event_probe')
        assert client.wait_for_service(timeout_sec=10.0)
        for _ in range(3):
            client.call_async(GetDynamicStiffness.Request(frequencies_hz=[1.0], quantity='x'))
        time.sleep(1.0)                                  # all three delivered; the queue keeps the last
        executor = SingleThreadedExecutor(context=rclpy_context)
        executor.add_node(server)
        deadline = time.monotonic() + 10.0
        while (not answered or not lost) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
            watch.drain()                               # as the node does every diagnostics period
        executor.shutdown()
        assert answered == [1]
        assert lost == [2] and watch.gaps.lost == 2
    finally:
        caller.destroy_node()
        server.destroy_node()
