"""tyre_wave_node's time domain over real DDS: DisplacementSamples in, HubForceSamples out, with a foreign client.

One node (the real executable, namespace ``/time_domain``) serves the module;
the test process builds the library's filter for the same tyre and rate once
and feeds it the same chunks.  Checks: one output per chunk with the input's
header and length; the output equals the library filter's to 1e-12 of the
largest total; a gap (a stamp 10 sample periods late) restarts the state
(counted on /diagnostics, and the output equals a filter started from rest);
bad chunks (NaN, empty, rate 0) are refused and counted, with no output; the
node still answers its service afterwards; after a parameter change a stream's
next chunk is the new tyre's filter from rest (counted, not a gap); a tyre
that cannot be certified (``time_domain.tolerance`` 1e-9) gives no output and
one counted refusal per chunk while the service keeps answering.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from helpers.estimator import samples_message, stamp_of
from helpers.node import RosClient, managed_node, qualified

pytestmark = [pytest.mark.ros, pytest.mark.long]     # a filter built in the node and one in the test: > 10 s

NS = '/time_domain'
RATE_HZ = 10_000.0
START_NS = 5_000_000_000
TOLERANCE = 1e-12          # of the largest |total| in the chunk: the node runs the same library code


@pytest.fixture(scope='module')
def node(ros_domain_id):
    yield from managed_node(['-p', 'diagnostics_period_s:=0.2', '-p', 'surrogate.enabled:=false'], NS)


@pytest.fixture(scope='module')
def library_filter():
    from tyre_wave_ros.model.parameters import default_tyre
    from tyre_wave_ros.model.time_domain import HubForceFilter

    return HubForceFilter(default_tyre(), RATE_HZ)


class Link:
    """A publisher of displacement samples and a subscriber of hub-force samples in the node's namespace."""

    def __init__(self, ros: RosClient) -> None:
        from tyre_wave_interfaces.msg import DisplacementSamples, HubForceSamples
        from tyre_wave_ros.ros.qos import spectrum_qos

        self.ros = ros
        self.received: list = []
        self.pub = ros.node.create_publisher(DisplacementSamples, qualified(NS, 'contact_patch/displacement_samples'),
                                             spectrum_qos(1000))
        self.sub = ros.node.create_subscription(HubForceSamples, qualified(NS, 'hub/force_samples'),
                                                self.received.append, spectrum_qos(1000))
        ros.spin_until(lambda: self.pub.get_subscription_count() > 0 and self.sub.get_publisher_count() > 0,
                       what='matching the sample topics')

    def send(self, messages: list, expected: int, timeout_s: float = 60.0) -> list:
        self.received.clear()
        for msg in messages:
            self.pub.publish(msg)
        self.ros.spin_until(lambda: len(self.received) >= expected, timeout_s,
                            f'{expected} HubForceSamples (got {len(self.received)})')
        self.ros.spin_for(0.3)
        out = list(self.received)
        self.received.clear()
        return out


@pytest.fixture(scope='module')
def link(node, ros_domain_id):
    ros = RosClient('time_domain_client')
    try:
        yield Link(ros)
    finally:
        ros.close()


def _chunks(rng: np.random.Generator, sizes: list[int], start_ns: int, frame: str) -> tuple[list, list]:
    messages, arrays, stamp = [], [], start_ns
    for n in sizes:
        x = 1e-3 * rng.standard_normal(n)
        messages.append(samples_message(stamp, RATE_HZ, x, frame))
        arrays.append(x)
        stamp += round(n * 1e9 / RATE_HZ)
    return messages, arrays


def _check_equal(out, expected) -> None:
    fields = {'total_n': 'total', 'contact_patch_n': 'contact_patch', 'free_belt_n': 'free_belt',
              'free_acoustic_n': 'free_acoustic', 'forced_acoustic_n': 'forced_acoustic',
              'circumferential_n': 'circumferential'}
    scale = max(float(np.max(np.abs(expected.total))), 1e-300)
    for name, output in fields.items():
        np.testing.assert_allclose(np.asarray(getattr(out, name)), getattr(expected, output), rtol=0,
                                   atol=TOLERANCE * scale, err_msg=name)
    parts = [np.asarray(getattr(out, f)) for f in list(fields)[1:]]
    total = parts[0].copy()
    for p in parts[1:]:
        total = total + p
    np.testing.assert_array_equal(np.asarray(out.total_n), total)      # total is the exact sum, in order


def test_one_output_per_chunk_with_stamps_kept_equal_to_the_library(link, library_filter):
    rng = np.random.default_rng(30)
    sizes = [500, 137, 1, 999, 500, 263]
    messages, arrays = _chunks(rng, sizes, START_NS, 'front_left')
    out = link.send(messages, len(messages))
    assert len(out) == len(messages)
    reference = copy.deepcopy(library_filter)
    reference.reset()
    for msg, x, got in zip(messages, arrays, out, strict=True):
        assert stamp_of(got) == stamp_of(msg) and got.header.frame_id == 'front_left'
        assert got.sample_rate_hz == RATE_HZ and len(got.total_n) == x.size
        _check_equal(got, reference.process(x))


def test_a_gap_restarts_the_state_and_is_counted(link, library_filter):
    rng = np.random.default_rng(31)
    before = link.ros.current_diagnostics(NS)
    first, xs = _chunks(rng, [500, 500], START_NS + 10**10, 'rear_right')
    late = START_NS + 10**10 + round(1000 * 1e9 / RATE_HZ) + round(10 * 1e9 / RATE_HZ)   # 10 sample periods late
    second, ys = _chunks(rng, [500], late, 'rear_right')
    out = link.send(first + second, 3)
    assert [stamp_of(m) for m in out] == [stamp_of(m) for m in first + second]
    fresh = copy.deepcopy(library_filter)
    fresh.reset()
    _check_equal(out[2], fresh.process(ys[0]))      # from rest: the state before the gap is gone
    _, values = link.ros.wait_diagnostics(
        NS, lambda v: int(v['samples_restarts_gap']) == int(before['samples_restarts_gap']) + 1)
    assert 'gap' in values['samples_last_warning'], values['samples_last_warning']


def test_bad_chunks_are_refused_counted_and_the_node_keeps_serving(link):
    before = link.ros.current_diagnostics(NS)
    bad = [samples_message(START_NS, RATE_HZ, [0.0, float('nan')], 'bad'),
           samples_message(START_NS, RATE_HZ, [], 'bad'),
           samples_message(START_NS, 0.0, [1e-3], 'bad')]
    good, _ = _chunks(np.random.default_rng(32), [50], START_NS + 2 * 10**10, 'after_bad')
    out = link.send(bad + good, 1)
    assert [m.header.frame_id for m in out] == ['after_bad']
    _, values = link.ros.wait_diagnostics(
        NS, lambda v: int(v['samples_chunks_rejected']) == int(before['samples_chunks_rejected']) + 3)
    assert 'sample_rate_hz' in values['samples_last_warning'] or 'displacement_m' in values['samples_last_warning']
    answer = link.ros.stiffness(NS, 'hub_force_per_displacement', [10.0, 100.0])
    assert answer.success, answer.message
    assert values['time_domain_runs'].startswith('the causal twin'), values['time_domain_runs']


def test_a_parameter_change_starts_the_new_tyre_from_rest(link, library_filter):
    from tyre_wave_ros.model.parameters import default_tyre
    from tyre_wave_ros.model.time_domain import HubForceFilter

    rng = np.random.default_rng(33)
    before = link.ros.current_diagnostics(NS)
    old, _ = _chunks(rng, [300], START_NS + 3 * 10**10, 'param_wheel')
    link.send(old, 1)
    [result] = link.ros.set_parameters(NS, {'pressure_pa': 2.3e5})
    assert result.successful, result.reason
    follow, ys = _chunks(rng, [400], START_NS + 3 * 10**10 + round(300 * 1e9 / RATE_HZ), 'param_wheel')
    [out] = link.send(follow, 1)
    _check_equal(out, HubForceFilter(default_tyre().replace(pressure_pa=2.3e5), RATE_HZ).process(ys[0]))
    _, values = link.ros.wait_diagnostics(
        NS, lambda v: int(v['samples_restarts_parameters']) == int(before['samples_restarts_parameters']) + 1)
    assert values['samples_restarts_gap'] == before['samples_restarts_gap']


def test_a_tyre_that_cannot_be_certified_is_refused_per_chunk(link):
    before = link.ros.current_diagnostics(NS)
    [result] = link.ros.set_parameters(NS, {'time_domain.tolerance': 1e-9})     # no FIR model gets this close
    assert result.successful, result.reason
    link.received.clear()
    chunks, _ = _chunks(np.random.default_rng(34), [200, 200], START_NS + 4 * 10**10, 'uncertified')
    for msg in chunks:
        link.pub.publish(msg)
    _, values = link.ros.wait_diagnostics(
        NS, lambda v: int(v['samples_chunks_refused_uncertified'])
        == int(before['samples_chunks_refused_uncertified']) + 2, timeout_s=90.0)
    assert 'time_domain.tolerance' in values['samples_last_warning'], values['samples_last_warning']
    link.ros.spin_for(0.3)
    assert link.received == []
    answer = link.ros.stiffness(NS, 'hub_force_per_displacement', [10.0])
    assert answer.success, answer.message


def test_the_queue_bound_drops_and_counts_in_order_and_streams_expire(ros_domain_id):
    """The adapter alone (no DDS): chunks that arrive while the filter is built wait, up to the bound."""
    import time

    from tyre_wave_ros.model.parameters import default_tyre
    from tyre_wave_ros.ros.time_domain import TimeDomainService

    published: list[int] = []
    service = TimeDomainService(lambda header, rate, samples: published.append(stamp_of(SimpleHeader(header))),
                                None, max_queued_chunks=3, idle_s=0.5)
    try:
        service.set_tyre(default_tyre().replace(pressure_pa=2.1e5))       # not built yet: takes seconds
        messages, _ = _chunks(np.random.default_rng(35), [100] * 11, START_NS, 'queued')
        for msg in messages[:10]:
            service.submit(msg)
        assert service.wait_idle(180.0)
        c = service.counters
        assert c.chunks_dropped_queue_full in (6, 7), c      # 3 wait, 1 is being built for (if taken already)
        assert c.chunks_published == 10 - c.chunks_dropped_queue_full
        assert published == [stamp_of(m) for m in messages[:c.chunks_published]]     # in order
        service.submit(messages[10])                         # after the dropped ones: a gap for the stream
        assert service.wait_idle(30.0)
        assert c.restarts_gap == 1 and 'a gap' in c.last_problem, c
        time.sleep(0.7)
        values = service.diagnostics()
        assert values['samples_streams_expired'] == 1 and values['samples_streams'] == ''
    finally:
        service.close()


class SimpleHeader:
    """A message-like holder of a header, for :func:`stamp_of`."""

    def __init__(self, header) -> None:
        self.header = header
