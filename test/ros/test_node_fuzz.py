"""Fuzz test of the real node (issue 10, "Done when"): generated requests, spectra and parameter values.

Hypothesis drives the service, the spectrum topic and the parameter services
of one ``tyre_wave_node`` subprocess with generated arrays, strings and floats
(denormals, +-1e308, inf, NaN, huge strings, too many frequencies).  It asserts
what a client can see: the node never crashes (it stops cleanly with exit code
0 and no traceback at the end), every request is answered and every spectrum
accounted for (answered or counted as rejected, none lost), every answer is
finite or a refusal with a reason, and /diagnostics stays under a size bound.

Seeded and bounded: ``derandomize=True`` (the examples are the same on every
run), no example database, a few dozen examples per test (about 10-20 s in all).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from helpers.node import RosClient, SpectrumLink, managed_node, qualified
from helpers.paths import DEFAULT_CONFIG

hypothesis = pytest.importorskip('hypothesis')
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

pytestmark = pytest.mark.ros

NS = '/fuzz_test'
#: Bound of any one text the node publishes (tyre_wave_ros.ros.runtime.TEXT_LIMIT plus a suffix).
TEXT_BOUND = 2100
#: Bound of one DiagnosticStatus (name, message, keys and values), characters.
DIAGNOSTICS_BOUND = 8000
FUZZ = settings(derandomize=True, database=None, deadline=None, max_examples=30,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

SPECIAL = [0.0, -0.0, 5e-324, -5e-324, 2.2e-308, 1e-10, 1e-6, 10.0, 1e6, 1e40, 1e300, 1e308, -1e308,
           1.7976931348623157e308,
           math.inf, -math.inf, math.nan]
floats = st.one_of(st.sampled_from(SPECIAL), st.floats(allow_nan=True, allow_infinity=True),
                   st.floats(min_value=0.0, max_value=5000.0))
small_arrays = st.lists(floats, min_size=0, max_size=12)
arrays = st.one_of(small_arrays, small_arrays, small_arrays,
                   st.sampled_from([65537, 70_000]).map(lambda n: [10.0] * n))    # over max_frequencies
huge = st.sampled_from(['x' * 201, 'y' * 100_000, 'z' * 1_000_000])
strings = st.one_of(st.text(max_size=30), huge)


@pytest.fixture(scope='module')
def node(ros_domain_id):
    yield from managed_node(['--params-file', str(DEFAULT_CONFIG), '-p', 'diagnostics_period_s:=0.2'], NS)


@pytest.fixture(scope='module')
def ros(node):
    client = RosClient('fuzz_test_client')
    client.watch_diagnostics()
    yield client
    client.close()


@pytest.fixture(scope='module')
def link(ros):
    return SpectrumLink(ros, NS)


@pytest.fixture(scope='module')
def tally(ros, link):
    """Stamps of the spectra the spectrum fuzz test sent and of those answered, and the node's counts before it.

    Counted as soon as they are sent or seen, before any assertion: an example that fails (and that
    Hypothesis then runs again) still counts what it sent, and an answer that comes late counts when it comes.
    """
    return {'sent': set(), 'answered': set(), 'before': ros.current_diagnostics(NS)}


def _count_answers(tally, answers) -> None:
    tally['answered'] |= {(a.header.stamp.sec, a.header.stamp.nanosec) for a in answers} & tally['sent']


def _complex(spectrum) -> np.ndarray:
    return np.asarray(spectrum.real) + 1j * np.asarray(spectrum.imag)


def _assert_diagnostics_bounded(ros) -> None:
    statuses = [s for s in ros.diagnostics if s.name.startswith(qualified(NS, 'tyre_wave_node'))]
    ros.diagnostics.clear()
    for s in statuses:
        size = len(s.name) + len(s.message) + len(s.hardware_id) + sum(len(kv.key) + len(kv.value) for kv in s.values)
        assert size < DIAGNOSTICS_BOUND, f'a /diagnostics status of {size} characters'


@FUZZ
@given(quantity=st.one_of(st.sampled_from(['hub_force_per_displacement', 'sidewall_vertical_input',
                                            'sidewall_wavenumber_root1', 'belt_radial_line_input_mobility',
                                            'hub_force_circumferential']), strings),
       frequencies=arrays)
def test_every_request_is_answered_finite_or_refused_with_a_reason(ros, node, quantity, frequencies):
    response = ros.stiffness(NS, quantity, frequencies, node)
    if response.success:
        values = _complex(response.value)
        assert values.size == len(frequencies) == len(response.frequencies_hz)
        assert np.isfinite(values).all(), f'success=true with non-finite values for {quantity!r}'
        assert response.unit
    else:
        assert response.message, 'a refusal without a reason'
        assert len(response.message) < TEXT_BOUND, len(response.message)
    assert node.proc.poll() is None, node.output()
    _assert_diagnostics_bounded(ros)


@FUZZ
@given(frequencies=arrays, real=small_arrays, imag=small_arrays, frame_id=strings,
       same_length=st.booleans())
def test_every_spectrum_is_answered_finite_or_counted_as_rejected(ros, link, node, tally, frequencies, real, imag,
                                                                  frame_id, same_length):
    from builtin_interfaces.msg import Time
    from std_msgs.msg import Header

    from tyre_wave_interfaces.msg import DisplacementSpectrum

    if same_length and len(frequencies) < 100:      # mostly well-formed, so that answers are checked too
        n = len(frequencies)
        real = (real * (n // max(len(real), 1) + 1))[:n] if real else [1e-4] * n
        imag = (imag * (n // max(len(imag), 1) + 1))[:n] if imag else [0.0] * n
    sec, nanosec = link.next_stamp()
    msg = DisplacementSpectrum(header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id))
    msg.frequencies_hz = [float(f) for f in frequencies]
    msg.displacement_m.real = [float(v) for v in real]
    msg.displacement_m.imag = [float(v) for v in imag]
    sentinel = link.message([10.0, 100.0], [1e-4, 1e-4])
    tally['sent'] |= {(sec, nanosec), (sentinel.header.stamp.sec, sentinel.header.stamp.nanosec)}
    answers = link.send_and_collect([msg, sentinel], expected=1, settle_s=0.05)
    _count_answers(tally, answers)
    stamps = [(a.header.stamp.sec, a.header.stamp.nanosec) for a in answers]
    assert (sentinel.header.stamp.sec, sentinel.header.stamp.nanosec) in stamps
    mine = [a for a in answers if (a.header.stamp.sec, a.header.stamp.nanosec) == (sec, nanosec)]
    assert len(mine) <= 1
    for answer in mine:
        assert list(answer.frequencies_hz) == msg.frequencies_hz.tolist()
        for field in ('total_n', 'contact_patch_n', 'free_belt_n', 'free_acoustic_n', 'forced_acoustic_n',
                      'circumferential_n'):
            values = _complex(getattr(answer, field))
            assert values.size == len(frequencies) and np.isfinite(values).all(), field
    assert node.proc.poll() is None, node.output()
    _assert_diagnostics_bounded(ros)


def test_every_fuzzed_spectrum_was_answered_or_counted_as_rejected(ros, link, tally):
    before = tally['before']
    sent = len(tally['sent'])
    assert sent >= 30, 'the spectrum fuzz test did not run'

    def delta(values, key):
        return int(values[key]) - int(before[key])

    after = ros.wait_diagnostics(NS, lambda v: delta(v, 'spectra_processed') + delta(v, 'spectra_rejected')
                                 >= sent)[1]
    ros.spin_for(0.2)                               # an answer still on its way
    _count_answers(tally, link.received)
    assert delta(after, 'spectra_processed') + delta(after, 'spectra_rejected') == sent
    assert delta(after, 'spectra_processed') == len(tally['answered'])
    assert delta(after, 'spectra_lost') == 0


@settings(FUZZ, max_examples=15)
@given(pressure_pa=floats, max_frequencies=st.one_of(st.integers(), st.sampled_from([0, 1, 65536, 65537, 10**7])))
def test_parameter_values_are_applied_or_refused_and_serving_goes_on(ros, node, pressure_pa, max_frequencies):
    from tyre_wave_ros.model import default_tyre

    try:
        for values in ({'pressure_pa': pressure_pa}, {'max_frequencies': max_frequencies}):
            if isinstance(values.get('max_frequencies'), int) and not -2**63 <= max_frequencies < 2**63:
                continue                              # not representable as a ROS integer parameter
            [result] = ros.set_parameters(NS, values)
            assert result.successful or result.reason, values
        response = ros.stiffness(NS, 'hub_force_contact_patch', [10.0, 100.0], node)
        assert response.success or response.message
        if response.success:
            assert np.isfinite(_complex(response.value)).all()
    finally:
        [restored] = ros.set_parameters(NS, {'pressure_pa': default_tyre().pressure_pa, 'max_frequencies': 65536},
                                        atomically=True)
        assert restored.successful, restored.reason
    _assert_diagnostics_bounded(ros)
