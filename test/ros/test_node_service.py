"""The real node over DDS: get_dynamic_stiffness equals the library; parameter updates apply or change nothing.

One ``tyre_wave_node`` subprocess serves the whole module (namespace
``/svc_test``, ``max_frequencies`` 64); tests that change parameters restore them.
"""

from __future__ import annotations

import numpy as np
import pytest

from helpers.node import RosClient, managed_node
from helpers.paths import DEFAULT_CONFIG

pytestmark = pytest.mark.ros

NS = '/svc_test'
MAX_FREQUENCIES = 64
# Unsorted, with a repeat and the static limit: answers must come back in request order.
FREQS = [250.5, 10.0, 0.0, 1000.0, 3.0, 10.0]
DEFAULT_PRESSURE = 2.0e5


@pytest.fixture(scope='module')
def node(ros_domain_id):
    # config/default_tyre.yaml is keyed 'tyre_wave_node:'; the node reads it in a namespace too.
    # surrogate.enabled false: these tests compare with the exact library to 1e-12 (the surrogate's
    # answers are tested against its certified bound in test_node_surrogate.py).
    yield from managed_node(['--params-file', str(DEFAULT_CONFIG), '-p', f'max_frequencies:={MAX_FREQUENCIES}',
                             '-p', 'diagnostics_period_s:=0.2', '-p', 'surrogate.enabled:=false'], NS)


@pytest.fixture(scope='module')
def ros(node):
    client = RosClient('service_test_client')
    client.stiffness(NS, '', [1.0], node)  # waits until the service is there
    yield client
    client.close()


@pytest.fixture()
def restore_tyre(ros):
    """Put the default tyre back after a test that changes parameters."""
    yield
    from tyre_wave_ros.model import default_tyre

    results = ros.set_parameters(NS, default_tyre().replace(surrogate__enabled=False).to_flat(), atomically=True)
    assert results[0].successful, results[0].reason


def _values(response) -> np.ndarray:
    return np.asarray(response.value.real) + 1j * np.asarray(response.value.imag)


def _assert_matches_library(ros, tyre, names=None) -> dict[str, np.ndarray]:
    from tyre_wave_ros.model import quantities

    answers = {}
    for name in names or quantities.names():
        response = ros.stiffness(NS, name, FREQS)
        assert response.success, f'{name}: {response.message}'
        expected, unit = quantities.evaluate(name, tyre, FREQS)
        assert response.unit == unit, name
        assert list(response.frequencies_hz) == FREQS, name
        np.testing.assert_allclose(_values(response), expected, rtol=1e-12, atol=0, equal_nan=True, err_msg=name)
        answers[name] = _values(response)
    return answers


def test_every_quantity_equals_the_library(ros):
    from tyre_wave_ros.model import default_tyre, quantities

    names = quantities.names()
    assert names, 'no quantities registered'
    _assert_matches_library(ros, default_tyre(), names)
    # Asking again (now from the node's cache) gives the same numbers.
    _assert_matches_library(ros, default_tyre(), names[:3])


@pytest.mark.parametrize(('frequencies', 'quantity', 'expected'), [
    ([], None, 'frequencies_hz is empty'),
    ([10.0, float('nan')], None, 'frequencies_hz[1] = nan'),
    ([float('inf')], None, 'frequencies_hz[0] = inf'),
    ([10.0, 20.0, -1.0], None, 'frequencies_hz[2] = -1.0'),
    ([1.0] * (MAX_FREQUENCIES + 1), None, f'at most {MAX_FREQUENCIES} are allowed'),
    ([10.0], 'no_such_quantity', "unknown quantity 'no_such_quantity'"),
    ([10.0], '', "unknown quantity ''"),
], ids=['empty', 'nan', 'inf', 'negative', 'too_many', 'unknown', 'blank'])
def test_bad_request_is_answered_with_reason_and_node_keeps_serving(ros, node, frequencies, quantity, expected):
    from tyre_wave_ros.model import default_tyre, quantities

    name = quantity if quantity is not None else quantities.names()[0]
    before = ros.current_diagnostics(NS)
    response = ros.stiffness(NS, name, frequencies)
    assert response.success is False
    assert expected in response.message, response.message
    assert len(response.value.real) == 0
    # Counted on /diagnostics, with the reason as the last error.
    failed = int(before['requests_failed']) + 1
    _, after = ros.wait_diagnostics(NS, lambda v: int(v['requests_failed']) >= failed)
    assert int(after['requests_failed']) == failed
    assert expected in after['last_error']
    # The node keeps serving; exactly the maximum is accepted.
    good = quantities.names()[0]
    ok = ros.stiffness(NS, good, [5.0] * MAX_FREQUENCIES)
    assert ok.success, ok.message
    np.testing.assert_allclose(_values(ok), quantities.evaluate(good, default_tyre(), [5.0] * MAX_FREQUENCIES)[0],
                               rtol=1e-12, equal_nan=True)
    assert node.proc.poll() is None


def test_pressure_update_changes_answers_as_the_library_says(ros, restore_tyre):
    from tyre_wave_ros.model import default_tyre, quantities

    before = _assert_matches_library(ros, default_tyre())
    results = ros.set_parameters(NS, {'pressure_pa': 1.5e5})
    assert [r.successful for r in results] == [True], results
    assert ros.get_parameters(NS, ['pressure_pa']) == {'pressure_pa': 1.5e5}
    after = _assert_matches_library(ros, default_tyre().replace(pressure_pa=1.5e5))
    changed = [n for n in quantities.names() if not np.allclose(before[n], after[n], rtol=1e-9, equal_nan=True)]
    assert changed, 'no quantity depends on pressure_pa: the update had no effect'
    _, diag = ros.wait_diagnostics(NS, lambda v: 'P=1.5 bar' in v['tyre'])
    assert int(diag['parameter_updates']) >= 1


def test_atomic_update_of_two_parameters_that_are_only_valid_together(ros, restore_tyre):
    from tyre_wave_ros.model import default_tyre

    # A hub radius of 0.35 m alone is outside the 0.3 m belt; with a 0.4 m belt it is fine.
    change = {'belt.radius_m': 0.4, 'cavity.hub_radius_m': 0.35}
    results = ros.set_parameters(NS, change, atomically=True)
    assert results[0].successful, results[0].reason
    assert ros.get_parameters(NS, list(change)) == change
    _assert_matches_library(ros, default_tyre().replace(belt__radius_m=0.4, cavity__hub_radius_m=0.35))


@pytest.mark.parametrize(('change', 'atomically', 'reason'), [
    ({'cavity.hub_radius_m': 0.35}, False, 'the hub radius must be smaller than the belt radius'),
    ({'contact.length_m': 0.95}, False, 'shorter than half the belt circumference'),
    ({'pressure_pa': -1.0}, False, ''),                 # outside the descriptor's range (rclpy)
    ({'pressure_pa': 'high'}, False, ''),               # wrong type (rclpy)
    ({'coupling.hub_sidewall_stiffness': 'stiff'}, False, "'coupling.hub_sidewall_stiffness'"),
    ({'qos_depth': 5}, False, 'read-only'),             # read-only node setting (rclpy)
    ({'pressure_pa': 1.5e5, 'cavity.hub_radius_m': 0.35}, True, 'hub radius'),   # one bad: nothing applied
], ids=['inconsistent_hub', 'inconsistent_contact', 'out_of_range', 'wrong_type', 'bad_choice', 'read_only',
        'atomic_one_bad'])
def test_rejected_update_changes_nothing(ros, restore_tyre, change, atomically, reason):
    from tyre_wave_ros.model import default_tyre, quantities

    probe = [n for n in quantities.names() if n.startswith('sidewall_vertical')] or quantities.names()[:1]
    before = _assert_matches_library(ros, default_tyre(), probe)
    params_before = ros.get_parameters(NS, [*change, 'pressure_pa'])
    results = ros.set_parameters(NS, change, atomically=atomically)
    assert results and not any(r.successful for r in results), results
    assert all(r.reason for r in results)
    assert reason in results[0].reason, results[0].reason
    assert ros.get_parameters(NS, [*change, 'pressure_pa']) == params_before
    after = _assert_matches_library(ros, default_tyre(), probe)
    for name in probe:
        np.testing.assert_array_equal(after[name], before[name])


def test_rejected_tyre_update_is_counted_on_diagnostics(ros):
    before = ros.current_diagnostics(NS)
    result = ros.set_parameters(NS, {'cavity.hub_radius_m': 0.5})[0]
    assert not result.successful
    rejected = int(before['parameter_updates_rejected']) + 1
    status, diag = ros.wait_diagnostics(NS, lambda v: int(v['parameter_updates_rejected']) >= rejected)
    assert int(diag['parameter_updates_rejected']) == rejected
    assert 'parameter update rejected' in diag['last_error'] and 'hub radius' in diag['last_error']
    assert "'Pinnington (2006) measured tyre" in diag['tyre'] and 'P=2 bar' in diag['tyre']


def test_max_frequencies_is_a_runtime_setting(ros, restore_tyre):
    from tyre_wave_ros.model import quantities

    name = quantities.names()[0]
    try:
        assert ros.set_parameters(NS, {'max_frequencies': 2})[0].successful
        bad = ros.stiffness(NS, name, [1.0, 2.0, 3.0])
        assert not bad.success and 'at most 2 are allowed' in bad.message
        assert ros.stiffness(NS, name, [1.0, 2.0]).success
    finally:
        assert ros.set_parameters(NS, {'max_frequencies': MAX_FREQUENCIES})[0].successful
    assert ros.stiffness(NS, name, [1.0, 2.0, 3.0]).success
