"""The real node under bad input and load: refusals instead of inf/NaN, counted losses, bounded text and work.

Regression tests of issue 10 points 3 (node side), 4, 10, 11 and 12, and of
issue 9 point 8 (``total_n`` is the exact sum of the component fields).  One
``tyre_wave_node`` subprocess serves the module (namespace ``/runtime_test``),
with a shallow input history (``qos_depth`` 10) so that a burst overflows it
and losses can be provoked.  Tests that change parameters restore them.
"""

from __future__ import annotations

import re
import time

import numpy as np
import pytest

from helpers.node import RosClient, SpectrumLink, managed_node, qualified
from helpers.paths import DEFAULT_CONFIG

pytestmark = pytest.mark.ros

NS = '/runtime_test'
DEPTH = 10
GRID = np.array([5.0, 80.0, 250.0, 1000.0])
#: Upper bound of any text the node publishes (tyre_wave_ros.ros.runtime.TEXT_LIMIT plus a suffix).
TEXT_BOUND = 2100


@pytest.fixture(scope='module')
def node(ros_domain_id):
    # surrogate.enabled false: these tests need long exact evaluations and compare with the exact library
    # to 1e-12 (the node's certified surrogate is tested in test_node_surrogate.py).
    yield from managed_node(['--params-file', str(DEFAULT_CONFIG), '-p', 'diagnostics_period_s:=0.2',
                             '-p', f'qos_depth:={DEPTH}', '-p', 'surrogate.enabled:=false',
                             '-p', 'executor_threads:=3'], NS)


@pytest.fixture(scope='module')
def ros(node):
    client = RosClient('runtime_test_client')
    yield client
    client.close()


@pytest.fixture(scope='module')
def link(ros):
    return SpectrumLink(ros, NS)


@pytest.fixture()
def restore_tyre(ros):
    yield
    from tyre_wave_ros.model import default_tyre

    result = ros.set_parameters(NS, {**default_tyre().replace(surrogate__enabled=False).to_flat(),
                                     'max_frequencies': 65536}, atomically=True)[0]
    assert result.successful, result.reason


def _complex(spectrum) -> np.ndarray:
    return np.asarray(spectrum.real) + 1j * np.asarray(spectrum.imag)


def _exchange(link, bad_messages, good_message):
    """Send ``bad_messages`` then ``good_message``; return every answer received up to the good one's."""
    answers = link.send_and_collect([*bad_messages, good_message], expected=1, settle_s=0.3)
    stamps = [(a.header.stamp.sec, a.header.stamp.nanosec) for a in answers]
    good = (good_message.header.stamp.sec, good_message.header.stamp.nanosec)
    assert good in stamps, 'the valid spectrum after the bad ones was not answered'
    return answers


# -- issue 10 point 3: a non-finite result is a refusal --
def test_overflowing_spectrum_is_refused_not_published_as_inf(ros, link):
    before = ros.current_diagnostics(NS)
    bad = link.message(GRID, np.full(GRID.size, 1e305 + 0j), frame_id='overflow')
    good = link.message(GRID, np.full(GRID.size, 1e-4 + 0j), frame_id='good')
    answers = _exchange(link, [bad], good)
    assert [a.header.frame_id for a in answers] == ['good'], 'an overflowing spectrum was published'
    for answer in answers:
        assert np.isfinite(_complex(answer.total_n)).all()
    after = ros.wait_diagnostics(NS, lambda v: int(v['spectra_rejected']) > int(before['spectra_rejected']))[1]
    assert int(after['spectra_processed']) == int(before['spectra_processed']) + 1
    assert 'overflow' in after['last_error'] and "'overflow'" in after['last_error'], after['last_error']


def test_non_finite_service_value_is_a_refusal_with_a_reason(ros, node):
    # sidewall_wavenumber_root1 is NaN at 1e300 Hz in the model (or refused there by the model's range check).
    response = ros.stiffness(NS, 'sidewall_wavenumber_root1', [100.0, 1e300], node)
    assert not response.success, f'answered success=true with {list(response.value.real)}'
    assert response.message and len(response.message) < TEXT_BOUND
    assert '1e+300' in response.message, response.message
    assert ros.stiffness(NS, 'sidewall_wavenumber_root1', [100.0], node).success, 'the node stopped serving'


# -- issue 9 point 8: total_n is the exact sum of the fields; circumferential_n is 0 unless included --
@pytest.mark.parametrize('include', [False, True])
def test_total_is_exactly_the_sum_of_the_component_fields(ros, link, restore_tyre, include):
    result = ros.set_parameters(NS, {'coupling.include_circumferential_term': include})[0]
    assert result.successful, result.reason
    x = 1e-4 * np.exp(1j * np.linspace(0.0, 2.0, GRID.size))
    [answer] = link.send_and_collect([link.message(GRID, x)], expected=1)
    parts = [_complex(getattr(answer, f)) for f in ('contact_patch_n', 'free_belt_n', 'free_acoustic_n',
                                                     'forced_acoustic_n', 'circumferential_n')]
    total = _complex(answer.total_n)
    # Exact (bit for bit), summed in the order the .msg states.
    np.testing.assert_array_equal(total, parts[0] + parts[1] + parts[2] + parts[3] + parts[4])
    circumferential = parts[4]
    if include:
        assert np.all(np.abs(circumferential) > 0), 'an included term of zero would make this test vacuous'
    else:
        np.testing.assert_array_equal(circumferential, np.zeros(GRID.size))


def test_message_definition_says_what_each_field_holds():
    from helpers.paths import REPO

    text = (REPO / 'tyre_wave_interfaces' / 'msg' / 'HubForceSpectrum.msg').read_text()
    comment = ' '.join(line.lstrip('# ').strip() for line in text.splitlines() if line.startswith('#'))
    assert 'all zeros when it is false' in comment
    assert ('exactly the sum of the five fields above, added in this order: contact_patch_n + free_belt_n + '
            'free_acoustic_n + forced_acoustic_n + circumferential_n') in re.sub(r'\s+', ' ', comment)


# -- issue 10 point 4: input lost before the node takes it is counted --
def test_spectra_lost_in_a_burst_are_counted_on_diagnostics(ros, link):
    before = ros.current_diagnostics(NS)
    grid = np.linspace(1.0, 2000.0, 1024)            # a new grid: the first spectrum costs a transfer (~70 ms)
    x = np.full(grid.size, 1e-5 + 0j)
    sent = 300                                       # 30 x the node's input history
    for _ in range(sent):
        link.pub.publish(link.message(grid, x))

    def settled(values):
        done = int(values['spectra_processed']) + int(values['spectra_lost'])
        return done - int(before['spectra_processed']) - int(before.get('spectra_lost', 0)) >= sent

    after = ros.wait_diagnostics(NS, settled, timeout_s=30.0)[1]
    processed = int(after['spectra_processed']) - int(before['spectra_processed'])
    lost = int(after['spectra_lost']) - int(before['spectra_lost'])
    assert processed + lost == sent, (processed, lost)
    assert lost > 0, 'no loss provoked: the test would be vacuous'
    assert int(after['spectra_rejected']) == int(before['spectra_rejected'])
    link.received.clear()


# -- issue 10 point 10: echoed client strings are truncated --
def test_huge_client_strings_are_not_echoed_whole(ros, link, node):
    huge = 'q' * 1_000_000
    response = ros.stiffness(NS, huge, [10.0], node)
    assert not response.success and len(response.message) < TEXT_BOUND, len(response.message)
    assert 'q' * 200 in response.message and '1000000 characters' in response.message
    bad = link.message([10.0, 20.0], [1e-4], frame_id='f' * 1_000_000)       # length mismatch
    _exchange(link, [bad], link.message([10.0], [1e-4]))
    values = ros.current_diagnostics(NS)
    assert sum(len(v) for v in values.values()) < 3 * TEXT_BOUND, {k: len(v) for k, v in values.items()}
    assert 'f' * 200 in values['last_error'] and 'f' * 201 not in values['last_error']
    longest = max(len(line) for line in node.output().splitlines())
    assert longest < TEXT_BOUND + 200, longest


# -- issue 10 point 11: internal errors are logged throttled, failing grids are not recomputed --
#: A tyre whose parameters are each valid but for which the belt model has no answer (radial balance fails).
UNSERVABLE_TYRE = {'sidewall.length_m': 0.215, 'sidewall.half_angle_rad': 0.07, 'belt.radius_m': 0.501,
                   'belt.axial_stiffness_circumferential_n_per_m': 1.96e4, 'cavity.adiabatic_index': 1.96}


def test_failing_grid_is_computed_once_and_logged_at_most_once(ros, link, node, restore_tyre):
    [accepted] = ros.set_parameters(NS, UNSERVABLE_TYRE, atomically=True)
    assert accepted.successful, accepted.reason
    before = ros.current_diagnostics(NS)
    log_before = len(node.output().splitlines())

    def delta(values, key):
        return int(values.get(key, 0)) - int(before.get(key, 0))

    # The first spectrum alone: its grid is computed (and refused) while nothing else waits; then the other 39
    # in batches of at most half the node's 10-deep input history, each sent once the node has taken the ones
    # before, so the history never overflows however slow the node is on a loaded machine (sent all at once,
    # some were lost while the first computation ran; at a fixed pace, some were lost by a node slower than it).
    sent = 0
    for batch in (1, 4, 5, 5, 5, 5, 5, 5, 5):
        for _ in range(batch):
            link.pub.publish(link.message(GRID, np.full(GRID.size, 1e-4 + 0j)))
        sent += batch
        ros.wait_diagnostics(NS, lambda v, n=sent: delta(v, 'spectra_rejected') + delta(v, 'spectra_lost') >= n)
    for _ in range(20):
        response = ros.stiffness(NS, 'hub_force_per_displacement', GRID, node)
        assert not response.success and 'radial_balance' in response.message, response.message

    after = ros.wait_diagnostics(
        NS, lambda v: delta(v, 'spectra_rejected') + delta(v, 'spectra_lost') >= 40
        and delta(v, 'requests_failed') >= 20)[1]
    assert delta(after, 'spectra_lost') == 0, after
    assert delta(after, 'spectra_rejected') == 40 and 'radial_balance' in after['last_error']
    assert delta(after, 'hub_force_cache_misses') == 1, 'the failing grid was computed again'
    assert delta(after, 'service_cache_misses') == 1, 'the failing request was computed again'
    new_lines = node.output().splitlines()[log_before:]
    noisy = [line for line in new_lines if '[ERROR]' in line or '[WARN]' in line]
    assert len(noisy) <= 3, '\n'.join(noisy[:10])


# -- issue 10 point 12: bounded requests, a huge request blocks neither spectra nor parameters --
def test_max_frequencies_cannot_exceed_what_the_node_serves(ros, node, restore_tyre):
    from tyre_wave_ros.ros.tyre_node import MAX_FREQUENCIES_LIMIT

    [refused] = ros.set_parameters(NS, {'max_frequencies': 10_000_000})
    assert not refused.successful
    [accepted] = ros.set_parameters(NS, {'max_frequencies': MAX_FREQUENCIES_LIMIT})
    assert accepted.successful, accepted.reason
    response = ros.stiffness(NS, 'hub_force_contact_patch', np.linspace(1.0, 100.0, MAX_FREQUENCIES_LIMIT + 1),
                             node)
    assert not response.success and f'at most {MAX_FREQUENCIES_LIMIT}' in response.message


@pytest.mark.long
@pytest.mark.slow
def test_long_request_blocks_neither_spectra_nor_parameters_and_keeps_its_tyre(ros, link, node, restore_tyre):
    from tyre_wave_interfaces.srv import GetDynamicStiffness
    from tyre_wave_ros.model import default_tyre, quantities
    from tyre_wave_ros.ros.tyre_node import MAX_FREQUENCIES_LIMIT

    # The largest request the node takes (MAX_FREQUENCIES_LIMIT) of its slowest quantity, on a tyre whose
    # side-wall average takes the most Gauss-Hermite nodes (64 instead of 9, about four times the work), so
    # that the request lasts well over the 0.8 s this test needs to show anything even on a fast machine.
    quantity = 'belt_radial_line_input_mobility'
    slow_tyre = {'sidewall.width_fluctuation_samples': 64}
    [slowed] = ros.set_parameters(NS, slow_tyre)
    assert slowed.successful, slowed.reason
    f = np.linspace(3.0, 2500.0, MAX_FREQUENCIES_LIMIT)
    client = ros.client(GetDynamicStiffness, qualified(NS, 'get_dynamic_stiffness'), node)
    t0 = time.monotonic()
    future = client.call_async(GetDynamicStiffness.Request(frequencies_hz=f.tolist(), quantity=quantity))
    ros.spin_for(0.3)                                   # the request is in the node
    t1 = time.monotonic()
    answered = link.send_and_collect([link.message(GRID, np.full(GRID.size, 1e-4 + 0j)) for _ in range(5)],
                                     expected=5, settle_s=0.0)
    t2 = time.monotonic()
    [changed] = ros.set_parameters(NS, {'pressure_pa': 1.5e5})     # while the request is evaluated
    t3 = time.monotonic()
    assert changed.successful, changed.reason
    ros.spin_until(future.done, 60.0, 'the answer to the long request')
    t4 = time.monotonic()
    assert len(answered) == 5
    # Not a speed test: a blocked callback waits for the whole request; a free one takes a small part of it.
    assert t4 - t0 > 0.8, f'the request took {t4 - t0:.2f} s: too short to show anything'
    assert t2 - t1 < 0.5 * (t4 - t0), f'spectra waited {t2 - t1:.2f} s behind a {t4 - t0:.2f} s request'
    assert t3 - t2 < 0.5 * (t4 - t0), f'a parameter update waited {t3 - t2:.2f} s behind a {t4 - t0:.2f} s request'
    response = future.result()
    assert response.success, response.message
    values = _complex(response.value)
    sample = np.arange(0, f.size, 997)
    tyre = default_tyre().replace(sidewall__width_fluctuation_samples=64)    # the tyre when the request came
    expected, _ = quantities.evaluate(quantity, tyre, f[sample])
    np.testing.assert_allclose(values[sample], expected, rtol=1e-12)
