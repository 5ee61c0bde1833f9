"""Parameter-uncertainty bands in the real node (issue 27 point 3): off by default, the library's delta method on.

One ``tyre_wave_node`` subprocess (namespace ``/uncertainty_test``, exact model:
the bands are compared with the exact library to 1e-9) serves the module, a
foreign rclpy client sets ``uncertainty.file`` at run time as ``ros2 param set``
does.  The fitted file is written here with the library's writer
(:func:`~tyre_wave_ros.model.uncertainty.uncertainty_yaml`) after the tyre block,
as ``tyre-wave fit --out`` writes it.  Expected bands: the library's
:func:`~tyre_wave_ros.model.prediction_bands.delta_bands` of the same quantity,
tyre (the uncertainty centred on it) and frequencies.  The two tests that start
a second node (start-up refusal, the lifecycle node) are long tests.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import yaml

from helpers.node import NO_SURROGATE, RosClient, managed_node, qualified
from tyre_wave_ros.model.hubforce import hub_force_transfer
from tyre_wave_ros.model.parameters import default_tyre, dump_tyre_yaml, spec_by_name
from tyre_wave_ros.model.prediction_bands import QuantityResponse, delta_bands
from tyre_wave_ros.model.uncertainty import ParameterUncertainty, uncertainty_yaml

pytestmark = pytest.mark.ros

NS = '/uncertainty_test'
F = np.array([20.0, 63.0, 160.0, 400.0, 1000.0])
QUANTITY = 'sidewall_vertical_input'
PAIR = ('pressure_pa', 'sidewall.shear_modulus_pa')
TYRE = default_tyre().replace(surrogate__enabled=False)
#: Relative agreement of the node's bands with the library's (same model calls; rounding only).
REL = 1e-9


def _uncertainty() -> ParameterUncertainty:
    sd = np.array([0.03, 0.08])                      # sigma of ln p: 3 % and 8 %
    corr = np.array([[1.0, 0.4], [0.4, 1.0]])
    flat = TYRE.to_flat()
    return ParameterUncertainty(
        names=PAIR, log_scale=(True, True), values=tuple(float(flat[n]) for n in PAIR),
        covariance=corr * np.outer(sd, sd), unseen=(False, False), determined=(True, True),
        at_bound=(False, False), absolute_errors=False, degrees_of_freedom=30, residual_variance=1.0,
        condition_number=12.0, lower=tuple(float(spec_by_name(n).minimum) for n in PAIR),
        upper=tuple(float(spec_by_name(n).maximum) for n in PAIR))


def _centred(tyre):
    flat = tyre.to_flat()
    return dataclasses.replace(_uncertainty(), values=tuple(float(flat[n]) for n in PAIR))


@pytest.fixture(scope='module')
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp('uncertainty')
    fitted = folder / 'fitted.yaml'
    dump_tyre_yaml(TYRE, fitted, header='fitted by the test')
    with fitted.open('a', encoding='utf-8') as stream:
        stream.write(uncertainty_yaml(_uncertainty()))
    plain = folder / 'plain.yaml'
    dump_tyre_yaml(TYRE, plain)
    unknown = folder / 'unknown.yaml'
    block = _uncertainty().to_block()
    block['parameters'] = ['pressure_pa', 'sidewall.shear_modulus_typo']
    unknown.write_text(yaml.safe_dump({'tyre_wave_uncertainty': {'ros__parameters': block}}))
    return {'fitted': str(fitted), 'plain': str(plain), 'unknown': str(unknown), 'folder': str(folder)}


@pytest.fixture(scope='module')
def node(ros_domain_id):
    yield from managed_node([*NO_SURROGATE, '-p', 'diagnostics_period_s:=0.2'], NS)


@pytest.fixture(scope='module')
def ros(node):
    client = RosClient('uncertainty_test_client')
    yield client
    client.close()


@pytest.fixture(scope='module')
def psd_link(ros):
    from tyre_wave_interfaces.msg import DisplacementPsd, HubForcePsd
    from tyre_wave_ros.ros.tyre_node import spectrum_qos

    got: list = []
    pub = ros.node.create_publisher(DisplacementPsd, qualified(NS, 'contact_patch/displacement_psd'), spectrum_qos(10))
    ros.node.create_subscription(HubForcePsd, qualified(NS, 'hub/force_psd'), got.append, spectrum_qos(10))
    ros.spin_until(lambda: pub.get_subscription_count() > 0, what='the node subscribing to displacement_psd')

    def send() -> object:
        got.clear()
        msg = DisplacementPsd(frequencies_hz=[float(v) for v in F], psd_m2_per_hz=[1e-8] * F.size, averages=8,
                              window='hann')
        pub.publish(msg)
        ros.spin_until(lambda: bool(got), 20.0, 'a HubForcePsd')
        return got[-1]
    return send


@pytest.fixture()
def bands_on(ros, files):
    assert _set(ros, {'uncertainty.file': files['fitted']}).successful
    yield
    result = _set(ros, {'uncertainty.file': '', 'uncertainty.confidence': 0.95,
                        **{k: v for k, v in TYRE.to_flat().items() if k in PAIR}}, atomically=True)
    assert result.successful, result.reason


def _set(ros, values, atomically=False):
    results = ros.set_parameters(NS, values, atomically=atomically)
    assert len(results) == 1 or all(r.successful for r in results[:-1])
    return results[-1]


def _library(tyre, confidence=0.95, f=F):
    return delta_bands(QuantityResponse(QUANTITY, f), tyre, _centred(tyre), confidence, frequency_hz=f)


def test_bands_are_off_by_default(ros, psd_link):
    answer = ros.stiffness(NS, QUANTITY, F)
    assert answer.success, answer.message
    assert (list(answer.lower_modulus), list(answer.upper_modulus), answer.band_confidence) == ([], [], 0.0)
    assert ros.get_parameters(NS, ['uncertainty.file', 'uncertainty.confidence']) == {
        'uncertainty.file': '', 'uncertainty.confidence': 0.95}
    msg = psd_link()
    assert (list(msg.total_level_db_lower), list(msg.total_level_db_upper), msg.band_confidence) == ([], [], 0.0)


def test_service_bands_are_the_library_delta_bands_and_bracket_the_value(ros, bands_on):
    answer = ros.stiffness(NS, QUANTITY, F)
    assert answer.success and answer.message == '', answer.message
    modulus = np.hypot(answer.value.real, answer.value.imag)
    lower, upper = np.asarray(answer.lower_modulus), np.asarray(answer.upper_modulus)
    assert lower.size == upper.size == F.size and answer.band_confidence == 0.95
    assert np.all(lower < modulus) and np.all(modulus < upper)
    b = _library(TYRE)
    np.testing.assert_allclose(lower, 10 ** (b.level_lower_db / 20), rtol=REL, atol=0)
    np.testing.assert_allclose(upper, 10 ** (b.level_upper_db / 20), rtol=REL, atol=0)
    # another confidence: the same covariance, a narrower band
    assert _set(ros, {'uncertainty.confidence': 0.68}).successful
    narrow = ros.stiffness(NS, QUANTITY, F)
    b68 = _library(TYRE, 0.68)
    np.testing.assert_allclose(narrow.lower_modulus, 10 ** (b68.level_lower_db / 20), rtol=REL, atol=0)
    np.testing.assert_allclose(narrow.upper_modulus, 10 ** (b68.level_upper_db / 20), rtol=REL, atol=0)
    assert narrow.band_confidence == 0.68 and np.all(np.asarray(narrow.lower_modulus) > lower)


def test_a_bad_file_or_confidence_is_refused_in_one_line_and_the_bands_stay(ros, files, bands_on):
    before = ros.stiffness(NS, QUANTITY, F)
    for values, fragment in (
            ({'uncertainty.file': files['folder'] + '/missing.yaml'}, 'missing.yaml'),
            ({'uncertainty.file': files['folder']}, 'not a regular file'),
            ({'uncertainty.file': files['plain']}, 'tyre_wave_uncertainty'),
            ({'uncertainty.file': files['unknown']}, 'sidewall.shear_modulus_typo'),
            ({'uncertainty.confidence': 1.0}, 'open range (0, 1)'),
            ({'uncertainty.confidence': 0.0}, 'open range (0, 1)'),
            ({'uncertainty.confidence': float('nan')}, 'open range (0, 1)')):
        result = _set(ros, values)
        assert not result.successful, values
        name = next(iter(values))
        assert f"parameter '{name}'" in result.reason and fragment in result.reason, result.reason
        assert '\n' not in result.reason, result.reason
    assert ros.get_parameters(NS, ['uncertainty.file', 'uncertainty.confidence']) == {
        'uncertainty.file': files['fitted'], 'uncertainty.confidence': 0.95}
    after = ros.stiffness(NS, QUANTITY, F)
    assert after.success
    assert list(after.lower_modulus) == list(before.lower_modulus)
    assert list(after.upper_modulus) == list(before.upper_modulus)
    # a file and a tyre change refused together: neither is taken
    result = _set(ros, {'uncertainty.file': files['plain'], 'pressure_pa': 2.4e5}, atomically=True)
    assert not result.successful and 'uncertainty.file' in result.reason
    assert ros.get_parameters(NS, ['pressure_pa'])['pressure_pa'] == TYRE.pressure_pa


def test_hub_force_psd_carries_the_band_of_its_level(ros, psd_link, bands_on):
    msg = psd_link()
    level = np.asarray(msg.total_level_db)
    lower, upper = np.asarray(msg.total_level_db_lower), np.asarray(msg.total_level_db_upper)
    assert lower.size == upper.size == F.size and msg.band_confidence == 0.95
    assert np.all(lower < level) and np.all(level < upper)
    # the PSD's level is 20 log10 |H_total| + 10 log10 S: its band is the library's band of H_total
    b = delta_bands(lambda t: hub_force_transfer(t, F).total, TYRE, _centred(TYRE), 0.95, frequency_hz=F)
    half = b.level_upper_db - b.level_db
    np.testing.assert_allclose(upper - level, half, rtol=REL, atol=1e-12)
    np.testing.assert_allclose(level - lower, half, rtol=REL, atol=1e-12)


def test_a_tyre_change_moves_the_band_centre(ros, bands_on):
    before = ros.stiffness(NS, QUANTITY, F)
    moved_tyre = TYRE.replace(pressure_pa=2.6e5)
    assert _set(ros, {'pressure_pa': 2.6e5}).successful
    after = ros.stiffness(NS, QUANTITY, F)
    assert after.success, after.message
    centre_before = np.sqrt(np.asarray(before.lower_modulus) * np.asarray(before.upper_modulus))
    centre_after = np.sqrt(np.asarray(after.lower_modulus) * np.asarray(after.upper_modulus))
    np.testing.assert_allclose(centre_after, np.hypot(after.value.real, after.value.imag), rtol=1e-12)
    assert np.all(np.abs(centre_after / centre_before - 1) > 1e-3)
    b = _library(moved_tyre)
    np.testing.assert_allclose(after.lower_modulus, 10 ** (b.level_lower_db / 20), rtol=REL, atol=0)
    np.testing.assert_allclose(after.upper_modulus, 10 ** (b.level_upper_db / 20), rtol=REL, atol=0)


@pytest.mark.long     # a second node process: with it the module takes over 10 s
def test_a_bad_file_at_start_up_is_refused_in_one_line(start_node, files):
    proc = start_node('-p', f'uncertainty.file:={files["plain"]}', namespace='/uncertainty_bad_start')
    rc = proc.proc.wait(60)
    lines = [line for line in proc.output().splitlines() if line.strip()]
    assert rc == 2 and len(lines) == 1, proc.output()
    assert "parameter 'uncertainty.file'" in lines[0] and 'tyre_wave_uncertainty' in lines[0], lines[0]


@pytest.mark.long     # a second node process: with it the module takes over 10 s
def test_the_lifecycle_node_takes_the_file_at_configure(ros, files):
    import subprocess
    import sys

    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState

    from helpers.paths import BIN

    ns = '/uncertainty_lifecycle'
    exe = BIN / 'tyre_wave_lifecycle_node'
    cmd = [str(exe)] if exe.exists() else [sys.executable, '-m', 'tyre_wave_ros.ros.lifecycle_node']
    proc = subprocess.Popen([*cmd, '--ros-args', *NO_SURROGATE, '-p', f'uncertainty.file:={files["fitted"]}',
                             '-p', 'uncertainty.confidence:=0.9', '-r', f'__ns:={ns}'],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        def change(transition_id: int) -> bool:
            request = ChangeState.Request(transition=Transition(id=transition_id))
            name = qualified(ns, 'tyre_wave_node/change_state')
            return bool(ros.call(ChangeState, name, request, idempotent=False).success)

        assert change(Transition.TRANSITION_CONFIGURE) and change(Transition.TRANSITION_ACTIVATE)
        answer = ros.stiffness(ns, QUANTITY, F)
        assert answer.success and answer.band_confidence == 0.9, answer.message
        b = _library(TYRE, 0.9)
        np.testing.assert_allclose(answer.lower_modulus, 10 ** (b.level_lower_db / 20), rtol=REL, atol=0)
        np.testing.assert_allclose(answer.upper_modulus, 10 ** (b.level_upper_db / 20), rtol=REL, atol=0)
        refused = ros.set_parameters(ns, {'uncertainty.confidence': 1.5})[0]
        assert not refused.successful and 'open range (0, 1)' in refused.reason
    finally:
        proc.terminate()
        out = proc.communicate(timeout=15)[0].decode(errors='replace')
    assert proc.returncode == 0 and 'Traceback' not in out, out
