"""The node builds the certified surrogate in the background and then answers from it (issue 11, point 3).

One real ``tyre_wave_node`` (surrogate enabled, the default) in ``/sur_test``:
/diagnostics goes from ``building`` to ``ready`` with build time, samples and
bound; service answers and hub-force spectra then agree with the exact library
within the certified bound; a pressure change rebuilds for the new tyre and
answers stay right (exact until the new surrogate is ready, never the old one).
"""

from __future__ import annotations

import numpy as np
import pytest

from helpers.node import RosClient, SpectrumLink, managed_node
from helpers.paths import DEFAULT_CONFIG

pytestmark = [pytest.mark.ros, pytest.mark.slow]

NS = '/sur_test'
READY_TIMEOUT_S = 90.0      # a build takes 1-3 s on a quiet machine; the test machine may be busy
FREQS = [0.0, 3.0, 51.7, 107.7, 228.0, 1000.0, 2999.5]


@pytest.fixture(scope='module')
def node(ros_domain_id):
    yield from managed_node(['--params-file', str(DEFAULT_CONFIG), '-p', 'diagnostics_period_s:=0.2'], NS)


@pytest.fixture(scope='module')
def ros(node):
    client = RosClient('surrogate_test_client')
    client.stiffness(NS, 'hub_force_per_displacement', [1.0], node)
    yield client
    client.close()


def _values(response) -> np.ndarray:
    return np.asarray(response.value.real) + 1j * np.asarray(response.value.imag)


def _ready(ros, pressure_bar: str) -> dict[str, str]:
    _, diag = ros.wait_diagnostics(NS, lambda v: v.get('surrogate_state') == 'ready' and f'P={pressure_bar} bar'
                                   in v['tyre'], READY_TIMEOUT_S)
    return diag


def _check_answers(ros, tyre, bound: float) -> None:
    from tyre_wave_ros.model import quantities

    for name in ('hub_force_per_displacement', 'hub_force_free_acoustic', 'belt_radial_line_input_mobility',
                 'sidewall_vertical_input', 'sidewall_wavenumber_root2'):
        response = ros.stiffness(NS, name, FREQS)
        assert response.success, response.message
        exact, _ = quantities.evaluate(name, tyre, FREQS, method='exact')
        got = _values(response)
        nonzero = exact != 0
        assert np.all(got[~nonzero] == 0), name
        err = np.abs(got[nonzero] - exact[nonzero]) / np.abs(exact[nonzero])
        assert err.max() <= max(bound, 1e-12), f'{name}: {err.max():.3g} > certified {bound:.3g}'


def test_surrogate_ready_on_diagnostics_then_used(ros):
    from tyre_wave_ros.model import default_tyre

    diag = _ready(ros, '2')
    for key in ('surrogate_build_time_s', 'surrogate_samples', 'surrogate_certified_bound', 'surrogate_panels'):
        assert key in diag, key
    bound = float(diag['surrogate_certified_bound'])
    assert 0 < bound <= 1e-7
    assert int(diag['surrogate_samples']) > 1000
    assert diag['surrogate_uncertified_panels'] == '0'
    before = int(diag['surrogate_answers'])
    _check_answers(ros, default_tyre(), bound)
    _, after = ros.wait_diagnostics(NS, lambda v: int(v['surrogate_answers']) >= before + 5)
    assert int(after['surrogate_answers']) >= before + 5


def test_spectra_from_the_surrogate_within_bound(ros):
    from tyre_wave_ros.model import default_tyre
    from tyre_wave_ros.model.hubforce import hub_force_transfer
    from tyre_wave_ros.ros.conversions import hub_force_from_msg

    bound = float(_ready(ros, '2')['surrogate_certified_bound'])
    link = SpectrumLink(ros, NS)
    grid = np.linspace(0.5, 2999.0, 257)
    x = 1e-4 * np.exp(1j * np.linspace(0, 3, grid.size))
    (msg,) = link.send_and_collect([link.message(grid, x)], 1)
    f, forces = hub_force_from_msg(msg)
    exact = hub_force_transfer(default_tyre(), grid).total * x
    err = np.abs(forces['total_n'] - exact) / np.abs(exact)
    assert err.max() <= bound


def test_parameter_change_rebuilds_for_the_new_tyre(ros):
    from tyre_wave_ros.model import default_tyre

    _ready(ros, '2')     # the first build done (this test may be the first of the module on its worker)
    results = ros.set_parameters(NS, {'pressure_pa': 1.7e5})
    assert [r.successful for r in results] == [True], results
    tyre = default_tyre().replace(pressure_pa=1.7e5)
    _check_answers(ros, tyre, 1e-7)         # exact while building, the new surrogate once ready
    diag = _ready(ros, '1.7')
    assert int(diag['surrogate_builds']) >= 2
    _check_answers(ros, tyre, float(diag['surrogate_certified_bound']))
    results = ros.set_parameters(NS, {'pressure_pa': 2.0e5})
    assert [r.successful for r in results] == [True], results
