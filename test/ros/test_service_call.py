"""The client's side of the service: a request whose answer is lost is sent again (ros/service_call.py).

A lost answer is made for real: the first request goes out before any server
exists (DDS delivers it to no one; the service is volatile), the server
appears a moment later. Without the resend the call gets no answer; with it,
the second request is answered.  The logic of the resend (doubling waits,
first answer wins, the pending requests removed) is checked on a stub client
and executor with a clock of their own, so exactly and at no cost in time.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterator

import pytest

from tyre_wave_ros.ros import service_call
from tyre_wave_ros.ros.service_call import call_until_answered

SERVICE = '/service_call_test/get_dynamic_stiffness'


class Clock:
    """A monotonic clock that only the stub executor moves: the resend's timing checked exactly."""

    def __init__(self) -> None:
        self.now_s = 0.0

    def monotonic(self) -> float:
        return self.now_s


@pytest.fixture()
def clock(monkeypatch) -> Clock:
    fake = Clock()
    monkeypatch.setattr(service_call, 'time', fake)
    return fake


class StubFuture:
    def __init__(self, clock: Clock, answer_at: float | None, answer: object) -> None:
        self.clock, self.sent_at, self.answer_at, self.answer = clock, clock.now_s, answer_at, answer

    def done(self) -> bool:
        return self.answer_at is not None and self.clock.now_s >= self.answer_at

    def result(self) -> object:
        assert self.done()
        return self.answer


class StubClient:
    """Loses the answers to the first ``lost`` requests; answers the others after ``delay_s``."""

    def __init__(self, clock: Clock, lost: int, delay_s: float = 0.0) -> None:
        self.clock, self.lost, self.delay_s = clock, lost, delay_s
        self.futures: list[StubFuture] = []
        self.removed: list[StubFuture] = []

    def call_async(self, request: object) -> StubFuture:
        answer_at = None if len(self.futures) < self.lost else self.clock.now_s + self.delay_s
        self.futures.append(StubFuture(self.clock, answer_at, ('answer', len(self.futures), request)))
        return self.futures[-1]

    def remove_pending_request(self, future: StubFuture) -> None:
        self.removed.append(future)


class StubExecutor:
    """Spinning moves the clock by the time asked (at most 50 ms a step, as the resend loop asks)."""

    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self.steps_s: list[float] = []

    def spin_once(self, timeout_sec: float) -> None:
        assert 0 < timeout_sec <= 0.05
        self.steps_s.append(timeout_sec)
        self.clock.now_s += timeout_sec


def test_lost_answers_are_asked_again_with_doubling_waits_and_the_pending_requests_removed(clock):
    client = StubClient(clock, lost=3)
    answer = call_until_answered(StubExecutor(clock), client, 'req', 5.0, first_resend_s=0.1)
    assert answer == ('answer', 3, 'req')
    # Resends after 0.1, 0.2 and 0.4 s without an answer: at 0.1, 0.3 and 0.7 s.
    assert [f.sent_at for f in client.futures] == pytest.approx([0.0, 0.1, 0.3, 0.7], abs=1e-9)
    assert client.removed == client.futures[:3]


def test_a_slow_answer_to_the_first_request_wins_over_the_resend(clock):
    client = StubClient(clock, lost=0, delay_s=0.15)
    answer = call_until_answered(StubExecutor(clock), client, 'req', 5.0, first_resend_s=0.1)
    assert answer[1] == 0 and len(client.futures) == 2       # sent again at 0.1 s, the first answer kept
    assert clock.now_s == pytest.approx(0.15, abs=1e-9)
    assert client.removed == [client.futures[1]]


def test_no_answer_by_the_deadline_is_none_and_nothing_stays_pending(clock):
    client = StubClient(clock, lost=100)
    assert call_until_answered(StubExecutor(clock), client, 'req', 0.5, first_resend_s=0.1) is None
    assert clock.now_s == pytest.approx(0.5, abs=1e-9)       # no spin past the deadline
    assert [f.sent_at for f in client.futures] == pytest.approx([0.0, 0.1, 0.3], abs=1e-9)
    assert client.removed == client.futures
    with pytest.raises(ValueError, match='first_resend_s must be > 0 s'):
        call_until_answered(StubExecutor(clock), client, 'req', 0.5, first_resend_s=0.0)


# ---------------------------------------------------------------------------
# Over real DDS
# ---------------------------------------------------------------------------

@pytest.fixture()
def late_server(ros_domain_id: int) -> Iterator[dict]:
    """Yield a bare rclpy server of ``get_dynamic_stiffness`` in a context and thread of its own, started on demand."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from tyre_wave_interfaces.srv import GetDynamicStiffness

    state: dict = {'requests': 0, 'stop': threading.Event()}

    def serve(request, response):
        state['requests'] += 1
        response.success, response.frequencies_hz, response.unit = True, request.frequencies_hz, 'N/m^2'
        response.value.real = [2.0 * f for f in request.frequencies_hz]
        response.value.imag = [0.0] * len(request.frequencies_hz)
        return response

    def run() -> None:
        context = rclpy.Context()
        rclpy.init(context=context)
        node = Node('late_server', context=context, start_parameter_services=False)
        node.create_service(GetDynamicStiffness, SERVICE, serve)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        try:
            while not state['stop'].is_set():
                executor.spin_once(timeout_sec=0.05)
        finally:
            executor.shutdown()
            node.destroy_node()
            rclpy.try_shutdown(context=context)

    thread = threading.Thread(target=run, daemon=True)
    state['start'] = thread.start
    try:
        yield state
    finally:
        state['stop'].set()
        if thread.is_alive():
            thread.join(10.0)


@pytest.mark.ros
@pytest.mark.parametrize('resend', [True, False], ids=['resent', 'sent_once'])
def test_a_request_sent_before_the_server_exists_is_answered_only_if_sent_again(rclpy_context, late_server, resend):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from tyre_wave_interfaces.srv import GetDynamicStiffness

    node = Node('early_client', context=rclpy_context, start_parameter_services=False)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    try:
        client = node.create_client(GetDynamicStiffness, SERVICE)
        assert not client.service_is_ready()
        request = GetDynamicStiffness.Request(frequencies_hz=[10.0, 20.0], quantity='sidewall_vertical_input')
        threading.Timer(0.2, late_server['start']).start()        # after the first request went out
        # Sent again after 1, 3 and 7 s, in case discovery is slow; the request sent once waits 2.5 s.
        answer = call_until_answered(executor, client, request, time.monotonic() + (10.0 if resend else 2.5),
                                     1.0 if resend else math.inf)
        if resend:
            assert answer is not None and list(answer.value.real) == [20.0, 40.0]
            assert late_server['requests'] >= 1
        else:
            assert answer is None and late_server['requests'] == 0
    finally:
        executor.shutdown()
        node.destroy_node()
