"""The real node over DDS: displacement spectra in, hub force spectra out, one to one, counted on /diagnostics.

One ``tyre_wave_node`` subprocess serves the whole module (namespace
``/spectrum_test``); tests that change parameters restore them.
"""

from __future__ import annotations

import numpy as np
import pytest

from helpers.node import RosClient, SpectrumLink, managed_node
from helpers.paths import DEFAULT_CONFIG

pytestmark = pytest.mark.ros

NS = '/spectrum_test'
GRID = np.array([5.0, 80.0, 0.0, 250.0, 1000.0, 80.0])   # unsorted, a repeat, the static limit
COMPONENTS = ('total', 'contact_patch', 'free_belt', 'free_acoustic', 'forced_acoustic', 'circumferential')


@pytest.fixture(scope='module')
def node(ros_domain_id):
    # config/default_tyre.yaml is keyed 'tyre_wave_node:'; the node reads it in a namespace too.
    yield from managed_node(['--params-file', str(DEFAULT_CONFIG), '-p', 'diagnostics_period_s:=0.2',
                             '-p', 'surrogate.enabled:=false'], NS)    # compared with the exact library


@pytest.fixture(scope='module')
def ros(node):
    client = RosClient('spectrum_test_client')
    yield client
    client.close()


@pytest.fixture(scope='module')
def link(ros):
    return SpectrumLink(ros, NS)


@pytest.fixture()
def restore_tyre(ros):
    yield
    from tyre_wave_ros.model import default_tyre

    result = ros.set_parameters(NS, default_tyre().replace(surrogate__enabled=False).to_flat(), atomically=True)[0]
    assert result.successful, result.reason


def _displacement(scale: float = 1.0) -> np.ndarray:
    return scale * 1e-4 * np.exp(1j * np.linspace(0.0, 3.0, GRID.size)) * (1.0 + np.arange(GRID.size))


def _assert_hub_force(msg, tyre, frequency_hz, displacement_m) -> None:
    from tyre_wave_ros.model.hubforce import hub_force_spectrum, hub_force_transfer
    from tyre_wave_ros.ros.conversions import HUB_FORCE_FIELDS, hub_force_from_msg

    f, forces = hub_force_from_msg(msg)
    assert list(f) == list(frequency_hz)
    expected = hub_force_spectrum(hub_force_transfer(tyre, frequency_hz), displacement_m)
    assert {field for field, _ in HUB_FORCE_FIELDS} == set(forces)
    for field, attribute in HUB_FORCE_FIELDS:
        np.testing.assert_allclose(forces[field], getattr(expected, attribute), rtol=1e-12, atol=0, err_msg=field)


def test_one_spectrum_gives_the_library_hub_force_with_the_input_header(link):
    from tyre_wave_ros.model import default_tyre

    x = _displacement()
    msg = link.message(GRID, x, frame_id='front_left', stamp=(1234, 567_000_000))
    [answer] = link.send_and_collect([msg], expected=1)
    assert answer.header.frame_id == 'front_left'
    assert (answer.header.stamp.sec, answer.header.stamp.nanosec) == (1234, 567_000_000)
    _assert_hub_force(answer, default_tyre(), GRID, x)
    total = np.asarray(answer.total_n.real) + 1j * np.asarray(answer.total_n.imag)
    assert np.all(np.abs(total) > 0), 'a zero hub force would make this test vacuous'


def test_burst_is_answered_one_to_one_in_order_from_the_cache(ros, link):
    from tyre_wave_ros.model import default_tyre

    count = 300
    before = ros.current_diagnostics(NS)
    messages = [link.message(GRID, _displacement(1.0 + k), frame_id=f'wheel_{k % 4}') for k in range(count)]
    sent = [(m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) for m in messages]
    answers = link.send_and_collect(messages, expected=count)
    got = [(a.header.stamp.sec, a.header.stamp.nanosec, a.header.frame_id) for a in answers]
    assert got == sent                     # one to one, in order, stamps and frames preserved
    tyre = default_tyre()
    for k in (0, 1, count // 2, count - 1):
        _assert_hub_force(answers[k], tyre, GRID, _displacement(1.0 + k))
    # All on one grid: at most one transfer computation (none if an earlier test computed it).
    processed = int(before['spectra_processed']) + count
    _, after = ros.wait_diagnostics(NS, lambda v: int(v['spectra_processed']) >= processed)
    assert int(after['spectra_processed']) == processed
    assert int(after['spectra_rejected']) == int(before['spectra_rejected'])
    assert int(after['hub_force_cache_misses']) - int(before['hub_force_cache_misses']) <= 1
    assert int(after['hub_force_cache_hits']) - int(before['hub_force_cache_hits']) >= count - 1


def test_parameter_change_invalidates_the_cache(ros, link, restore_tyre):
    from tyre_wave_ros.model import default_tyre

    x = _displacement()
    [old] = link.send_and_collect([link.message(GRID, x)], expected=1)
    result = ros.set_parameters(NS, {'pressure_pa': 1.5e5, 'coupling.include_circumferential_term': True},
                                atomically=True)[0]
    assert result.successful, result.reason
    misses = int(ros.current_diagnostics(NS)['hub_force_cache_misses'])
    assert misses == 0                   # a parameter change empties the cache
    [new] = link.send_and_collect([link.message(GRID, x)], expected=1)
    _assert_hub_force(new, default_tyre().replace(pressure_pa=1.5e5, coupling__include_circumferential_term=True),
                      GRID, x)
    assert not np.allclose(np.asarray(new.total_n.real), np.asarray(old.total_n.real), rtol=1e-9)
    _, diag = ros.wait_diagnostics(NS, lambda v: int(v['hub_force_cache_misses']) >= 1)
    assert int(diag['hub_force_cache_misses']) == 1 and 'P=1.5 bar' in diag['tyre']


def _bad_messages(link):
    good_f, good_x = [10.0, 20.0, 30.0], [1e-4, 2e-4, 3e-4]
    mismatch = link.message(good_f, good_x[:2])
    ragged = link.message(good_f, good_x)
    ragged.displacement_m.imag = [0.0]
    return [
        ('length mismatch', mismatch, 'displacement_m has 2 values but frequencies_hz has 3'),
        ('real/imag mismatch', ragged, 'displacement_m: real has 3 values but imag has 1'),
        ('nan frequency', link.message([10.0, float('nan'), 30.0], good_x), 'frequencies_hz[1] = nan'),
        ('inf frequency', link.message([float('inf'), 20.0, 30.0], good_x), 'frequencies_hz[0] = inf'),
        ('negative frequency', link.message([10.0, 20.0, -30.0], good_x), 'frequencies_hz[2] = -30.0'),
        ('nan displacement', link.message(good_f, [1e-4, float('nan'), 3e-4]), 'displacement_m[1]'),
        ('inf displacement', link.message(good_f, [1e-4, 2e-4, complex(0, float('inf'))]), 'displacement_m[2]'),
        ('empty', link.message([], []), 'frequencies_hz is empty'),
    ]


def test_invalid_spectra_give_no_output_a_warning_and_a_count(ros, link, node):
    from tyre_wave_ros.model import default_tyre

    bad = _bad_messages(link)
    before = ros.current_diagnostics(NS)
    marker = link.message(GRID, _displacement(), frame_id='after_the_bad_ones')
    # Everything is on one reliable, ordered channel: the marker's answer comes after all bad ones were handled.
    answers = link.send_and_collect([m for _, m, _ in bad] + [marker], expected=1)
    assert [a.header.frame_id for a in answers] == ['after_the_bad_ones']
    _assert_hub_force(answers[0], default_tyre(), GRID, _displacement())
    rejected = int(before['spectra_rejected']) + len(bad)
    status, diag = ros.wait_diagnostics(NS, lambda v: int(v['spectra_rejected']) >= rejected)
    assert int(diag['spectra_rejected']) == rejected
    assert int(diag['spectra_processed']) == int(before['spectra_processed']) + 1
    assert 'frequencies_hz is empty' in diag['last_error']   # the last bad one
    # Each bad kind is rejected for the right reason: send them one by one.
    for what, msg, reason in bad:
        answers = link.send_and_collect([msg, link.message(GRID, _displacement(), frame_id='marker')], expected=1)
        assert [a.header.frame_id for a in answers] == ['marker'], what
        rejected += 1
        _, diag = ros.wait_diagnostics(NS, lambda v, n=rejected: int(v['spectra_rejected']) >= n)
        assert int(diag['spectra_rejected']) == rejected, what
        assert reason in diag['last_error'], (what, diag['last_error'])
    out = node.output()
    warnings = [line for line in out.splitlines() if 'no hub force for spectrum' in line]
    assert 1 <= len(warnings) < 2 * len(bad), out   # warned, and throttled
    assert node.proc.poll() is None


def test_diagnostics_name_the_tyre_and_the_counts(ros):
    status, values = ros.wait_diagnostics(NS, lambda v: True)
    assert status.name == f'{NS}/tyre_wave_node: tyre model'
    assert status.hardware_id == f'{NS}/tyre_wave_node'
    for key in ('tyre', 'requests', 'requests_failed', 'spectra_processed', 'spectra_rejected', 'last_error',
                'parameter_updates', 'parameter_updates_rejected', 'hub_force_cache_entries'):
        assert key in values, key
    assert values['namespace'] == NS
    assert status.level in (b'\x00', b'\x01', 0, 1)  # OK, or WARN right after rejected spectra


def test_qos_is_reliable_with_the_documented_depth(ros, link, node):
    from rclpy.qos import ReliabilityPolicy

    infos = ros.node.get_publishers_info_by_topic(link.output_topic)
    assert infos, link.output_topic
    for info in infos:
        assert info.qos_profile.reliability == ReliabilityPolicy.RELIABLE
    infos = ros.node.get_subscriptions_info_by_topic(link.input_topic)
    node_subs = [i for i in infos if i.node_name == 'tyre_wave_node']
    assert node_subs and all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in node_subs)
    # DDS discovery does not carry the history depth: check the parameter and the start-up line.
    assert ros.get_parameters(NS, ['qos_depth']) == {'qos_depth': 1000}
    assert (f'{link.input_topic} (reliable, volatile, keep_last 1000) -> {link.output_topic} '
            '(reliable, volatile, keep_last 1000)') in node.output()


def test_incompatible_qos_peers_are_named_in_a_warning(ros, link, node):
    """A best-effort publisher on the (reliable) input, a transient-local subscriber of the (volatile) output.

    The node keeps rclpy's incompatible-QoS warnings for its spectrum topics although it creates only the
    event handlers it needs (rclpy's defaults put two on every endpoint, each costing the executor time on
    every wake-up).
    """
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from tyre_wave_interfaces.msg import DisplacementSpectrum, HubForceSpectrum

    publisher = ros.node.create_publisher(DisplacementSpectrum, link.input_topic,
                                          QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    subscription = ros.node.create_subscription(HubForceSpectrum, link.output_topic, lambda msg: None,
                                                QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    try:
        wanted = (f"New publisher discovered on topic '{link.input_topic}', offering incompatible QoS. No messages "
                  'will be received from it. Last incompatible policy: RELIABILITY',
                  f"New subscription discovered on topic '{link.output_topic}', requesting incompatible QoS. No "
                  'messages will be sent to it. Last incompatible policy: DURABILITY')
        ros.spin_until(lambda: all(text in node.output() for text in wanted), timeout_s=10.0,
                       what='the incompatible-QoS warnings')
    finally:
        ros.node.destroy_publisher(publisher)
        ros.node.destroy_subscription(subscription)
