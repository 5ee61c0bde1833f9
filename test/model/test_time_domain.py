"""The streaming hub-force filter (model/time_domain.py, model/fir.py, docs/time_domain.md).

One filter of the default tyre's causal twin at 20 kHz is built once for the module.  Checks: the
impulse response is causal by construction and the certificate is checked again on 20 000 random
in-band frequencies not used by the design (error <= the stated bound <= 1e-3, relative to
|H_total|); 20 sines of random in-band frequencies reach the exact transfer's amplitude and phase in
steady state within 1e-3 of |H_total|; a constant displacement gives H(0) d (relative 1e-3); random
chunking equals one call within 1e-12 of the peak; the total is the exact sum of the components;
linearity within 1e-12; bad samples and rates give one line and leave the state unchanged.
"""

from __future__ import annotations

import numpy as np
import pytest

from tyre_wave_ros.model.hubforce import hub_force_transfer
from tyre_wave_ros.model.parameters import default_tyre
from tyre_wave_ros.model.time_domain import (
    OUTPUTS,
    HubForceFilter,
    HubForceSamples,
    TimeDomainError,
    causal_twin,
    fft_hub_force,
    twin_difference,
)

FS = 10000.0
TOL = 1e-3
CHUNK_TOL = 1e-12
COMPONENTS = OUTPUTS[:-1]


@pytest.fixture(scope='module')
def flt() -> HubForceFilter:
    return HubForceFilter(default_tyre(), FS)


def _exact(tyre, f):
    h = hub_force_transfer(tyre, f, chunk_size=8192)
    return {name: getattr(h, name) for name in OUTPUTS}


def test_twin_is_causal_and_plain(flt):
    twin = flt.tyre
    assert twin.damping.causal
    assert twin.coupling.belt_sidewall_stiffness == 'plain' and twin.coupling.hub_sidewall_stiffness == 'plain'
    assert causal_twin(twin) is twin
    diff, where = twin_difference(default_tyre(), 3000.0)
    assert diff > 0.1 and 0.0 <= where <= 3000.0                # the twin is a different tyre, stated
    assert twin_difference(twin, 3000.0) == (0.0, 0.0)


def test_certified_band_and_impulse_causal(flt):
    assert flt.certified and flt.max_relative_error <= TOL
    assert flt.band_hz == (0.0, 3000.0)
    imp = flt.impulse_response(flt.taps + 10)
    assert isinstance(imp, HubForceSamples) and imp.total.size == flt.taps + 10
    assert np.all(imp.total[flt.taps:] == 0.0)
    # the first sample answers the impulse at t = 0: nothing before it exists in an FIR; the response is the taps
    np.testing.assert_array_equal(imp.total[:flt.taps], np.asarray(flt.design.taps).sum(axis=0))


def test_certificate_on_random_frequencies(flt):
    rng = np.random.default_rng(30)
    f = rng.uniform(0.0, flt.band_hz[1], 20000)
    got = flt.transfer(f)
    exact = _exact(flt.tyre, f)
    scale = np.abs(exact['total'])
    for name in (*flt.design.components, 'total'):
        err = float(np.max(np.abs(got[name] - exact[name]) / scale))
        assert err <= flt.max_relative_error <= TOL, f'{name}: {err:.3g} > bound {flt.max_relative_error:.3g}'


def test_sines_reach_exact_transfer(flt):
    rng = np.random.default_rng(7)
    f = np.sort(rng.uniform(5.0, flt.band_hz[1], 20))
    while np.min(np.diff(f)) < 20.0:
        f = np.sort(rng.uniform(5.0, flt.band_hz[1], 20))
    phase = rng.uniform(0, 2 * np.pi, 20)
    n_steady = 8000
    n = flt.taps + n_steady
    t = np.arange(n) / FS
    x = np.sum(1e-4 * np.cos(2 * np.pi * f[:, None] * t[None, :] + phase[:, None]), axis=0)
    flt.reset()
    y = flt.process(x)
    flt.reset()
    ts = t[flt.taps:]
    basis = np.concatenate([np.cos(2 * np.pi * f[None, :] * ts[:, None] + phase),
                            -np.sin(2 * np.pi * f[None, :] * ts[:, None] + phase)], axis=1)
    exact = _exact(flt.tyre, f)
    for name in ('total', 'contact_patch', 'free_belt'):
        coef = np.linalg.lstsq(basis, getattr(y, name)[flt.taps:], rcond=None)[0]
        amp = (coef[:20] + 1j * coef[20:]) / 1e-4                       # complex gain at each frequency
        err = np.abs(amp - exact[name]) / np.abs(exact['total'])
        assert err.max() <= TOL, f'{name}: {err.max():.3g} at {f[np.argmax(err)]:.1f} Hz'


def test_constant_displacement_gives_static_force(flt):
    h0 = _exact(flt.tyre, [0.0])['total'][0]
    assert abs(h0.imag) <= 1e-9 * abs(h0)
    step = flt.step_response(flt.taps + 100)
    assert abs(step.total[-1] - h0.real) <= TOL * abs(h0)
    d = 2e-3
    flt.reset()
    y = flt.process(np.full(flt.taps + 5000, d))
    flt.reset()
    np.testing.assert_allclose(y.total[flt.taps:], d * step.total[-1], rtol=1e-12)
    assert abs(y.total[-1] - d * h0.real) <= TOL * abs(d * h0)


def test_chunks_sum_and_linearity(flt):
    rng = np.random.default_rng(3)
    x = 1e-3 * rng.standard_normal(9000)
    z = 1e-3 * rng.standard_normal(9000)
    flt.reset()
    whole = flt.process(x)
    flt.reset()
    parts, i = [], 0
    while i < x.size:
        k = int(rng.integers(0, 1800))
        parts.append(flt.process(x[i:i + k]))
        i += k
    peak = float(np.max(np.abs(whole.total)))
    for name in OUTPUTS:
        chunked = np.concatenate([getattr(p, name) for p in parts])
        assert np.max(np.abs(chunked - getattr(whole, name))) <= CHUNK_TOL * peak, name
    total = whole.contact_patch + whole.free_belt + whole.free_acoustic + whole.forced_acoustic + whole.circumferential
    np.testing.assert_array_equal(whole.total, total)
    flt.reset()
    yz = flt.process(z)
    flt.reset()
    both = flt.process(2.0 * x - 0.5 * z)
    flt.reset()
    assert np.max(np.abs(both.total - (2.0 * whole.total - 0.5 * yz.total))) <= CHUNK_TOL * 2 * peak


def test_fresh_filters_share_the_design_and_keep_their_own_state(flt):
    """One filter per stream: ``fresh()`` shares the taps' spectra and starts at rest; streams do not mix."""
    rng = np.random.default_rng(5)
    x, z = 1e-3 * rng.standard_normal(3000), 1e-3 * rng.standard_normal(3000)
    flt.reset()
    alone_x = flt.process(x).total
    flt.reset()
    alone_z = flt.process(z).total
    flt.reset()
    a, b = flt.fresh(), flt.fresh()
    assert a._conv.spectra is flt._conv.spectra and a._conv.delay is not b._conv.delay
    outs_a, outs_b = [], []
    for i in range(0, 3000, 500):                      # interleaved, as the node serves two wheels
        outs_a.append(a.process(x[i:i + 500]).total)
        outs_b.append(b.process(z[i:i + 500]).total)
    peak = float(np.max(np.abs(alone_x)))
    assert np.max(np.abs(np.concatenate(outs_a) - alone_x)) <= CHUNK_TOL * peak
    assert np.max(np.abs(np.concatenate(outs_b) - alone_z)) <= CHUNK_TOL * float(np.max(np.abs(alone_z)))


def test_matches_offline_fft_in_band(flt):
    """A band-limited record: the filter and the exact transfer times the spectrum agree within the tolerance."""
    rng = np.random.default_rng(11)
    n = 4096
    spectrum = np.zeros(n // 2 + 1, dtype=complex)
    keep = np.fft.rfftfreq(n, 1 / FS) <= 0.9 * flt.band_hz[1]
    spectrum[keep] = rng.standard_normal(keep.sum()) + 1j * rng.standard_normal(keep.sum())
    spectrum[0] = 0.0
    x = np.concatenate([np.fft.irfft(spectrum, n) * np.hanning(n), np.zeros(flt.taps)])
    x *= 1e-3 / np.max(np.abs(x))
    flt.reset()
    y = flt.process(x).total
    flt.reset()
    ref = fft_hub_force(flt.tyre, x, FS, pad_s=0.0).total
    assert np.max(np.abs(y - ref)) <= TOL * np.max(np.abs(ref))


def test_bad_input_leaves_state(flt):
    flt.reset()
    a = flt.process(np.ones(700))
    with pytest.raises(TimeDomainError, match='displacement sample 3 is nan'):
        flt.process(np.array([0.0, 1.0, 2.0, np.nan]))
    with pytest.raises(TimeDomainError, match='1-D'):
        flt.process(np.ones((2, 2)))
    b = flt.process(np.ones(700))
    flt.reset()
    ref = flt.process(np.ones(1400))
    flt.reset()
    peak = float(np.max(np.abs(ref.total)))
    np.testing.assert_allclose(np.concatenate([a.total, b.total]), ref.total, rtol=0, atol=CHUNK_TOL * peak)
    for bad in (0.0, -1.0, float('nan'), float('inf'), 'x'):
        with pytest.raises(TimeDomainError, match='sample rate'):
            HubForceFilter(default_tyre(), bad)
