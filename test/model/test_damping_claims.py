"""The paper's Section 2-5 claims with the causal damping law (docs/damping.md, "What the causal law changes").

The claim tests of test_sidewall_claims, test_belt_claims, test_hubforce, test_strip and
test_sidewall_wavenumbers run here a second time, unchanged (same assertions, same
tolerances), with ``damping.law: causal``: this module's fixtures ``table1``, ``base``,
``model`` and ``hub`` are those tests' fixtures for the causal tyres, and their modules'
``TYRE`` is the causal default tyre while they run.  The claims that cannot hold with the
same tolerance are listed in :data:`MOVED` with the reason; the numbers of every claim under
both laws are computed by :func:`claim_rows` and must be the table of docs/damping.md
(``PYTHONPATH=test:test/model python test/model/test_damping_claims.py`` prints it).
"""

from __future__ import annotations

import re

import numpy as np
import pytest
import test_belt_claims
import test_hubforce
import test_strip
from scipy.signal import argrelmax, find_peaks
from test_belt_claims import (  # noqa: F401 - collected here with the causal fixtures
    test_infinite_belt_like_above_300hz,
    test_n1_translation_near_80hz,
    test_point_mobility_m0_dominates_below_300hz,
    test_point_mobility_m0_is_line_mobility_over_width,
    test_point_mobility_passive_and_symmetric,
    test_rigid_body_rotation_near_50hz,
    test_ring_frequency_dip_180_to_200hz,
    test_transfer_troughs_at_sidewall_stiffness_peaks,
)
from test_hubforce import (  # noqa: F401
    test_circumferential_term_size,
    test_contact_zone_is_the_largest_component_except_below_90hz,
    test_free_acoustic_peak_near_230hz,
    test_free_belt_n1_near_80hz_and_modes_below_150hz,
    test_hub_stiffness_signs_are_positive_statically,
    test_total_is_sum_of_included_components,
)
from test_sidewall_claims import (  # noqa: F401
    test_fig3_dip_is_a_force_driven_resonance,
    test_fig4_horizontal_static_much_lower,
    test_fig4_paper_equations_are_not_reciprocal,
    test_fig4_vertical_over_horizontal_high_frequency,
    test_fig5_pressure_matters_little_above_ring_frequency,
    test_fig5_pressure_proportional_only_for_inextensible_membrane,
    test_fig5_pressure_raises_static_stiffness_less_than_proportionally,
    test_fig6_horizontal_vs_angle,
    test_fig8_thickness,
)
from test_sidewall_wavenumbers import test_root1_flat_then_tension_dominated  # noqa: F401
from test_strip import (  # noqa: F401
    test_fig12_belt_wavenumber_reduces_transmitted_force,
    test_small_belt_wavenumber_leaves_static_stiffness,
    test_width_average_acts_like_damping,
)

from helpers.paths import DEFAULT_CONFIG, REPO, TABLE1_CONFIG
from tyre_wave_ros.model import belt as bm
from tyre_wave_ros.model import cavity, load_tyre_yaml
from tyre_wave_ros.model import hubforce as hf
from tyre_wave_ros.model.sidewall import sidewall_stiffness_matrices, sidewall_wavenumbers
from tyre_wave_ros.model.strip import free_shear_wavenumber, sidewall_circumferential_stiffness

CAUSAL = {'damping.law': 'causal'}
DOC = REPO / 'docs' / 'damping.md'

#: Claim tests that cannot pass with the causal law and the same tolerance, and why (numbers: docs/damping.md).
MOVED = {
    'test_sidewall_claims.test_fig3_static_vertical_stiffness':
        'the static value (1.42e6) is still within 15 % of 1.5e6, but |K| is not flat to 5 % up to 50 Hz: a '
        'causal law with eta = 0.1-0.15 over 1 Hz-3 kHz stiffens by 49 % from 0 to 50 Hz (Kramers-Kronig)',
    'test_sidewall_claims.test_fig3_dip_near_220_hz':
        'the tension (eta_2 = 0.1 in Table 1) is referenced at 0 Hz and stiffens with frequency: dip at 313 Hz',
    'test_sidewall_claims.test_fig3_sharp_peaks_from_ring_frequency': 'same reason: first peak 505 Hz (400 +- 20 %)',
    'test_sidewall_claims.test_fig7_vertical_vs_angle':
        'the in-plane static stiffness is the relaxed A_s / l_s, 0.64 of the 100 Hz value: 3.0e6, not 4.5e6',
    'test_belt_claims.test_stiffness_like_below_n1': '|K| spreads by 9.4 % below 20 Hz (5 % asserted): dispersion',
    'test_hubforce.test_forced_acoustic_near_80_and_200hz': 'its 200 Hz maximum moves to 213 Hz (+-10 Hz asserted)',
    'test_hubforce.test_zero_hz_is_static_limit':
        'by design: the relaxation below 1 Hz makes H(0.05 Hz) differ from H(0) by more than 1e-5',
    'test_hubforce.test_line_contact_limit_is_continuous': 'its 0 Hz ratio is 1.91 (2 +- 2 %): larger O(l_ct^2) term',
    'test_cavity.test_free_acoustic_peak_fixed_by_geometry':
        'its reference is the lossless c_0 at 100 Hz; the bulk modulus at 230 Hz is 2 % stiffer: 230.2 Hz '
        '(the paper\'s 230 Hz claim itself holds better)',
    'test_strip.test_fig10_11_simple_stiffness_at_low_frequency':
        'asserts S_s (1 + i eta)/l_s at 1 Hz, the paper\'s law by definition',
    'test_strip.test_fig10_11_resonances_only_below_coincidence':
        'asserts the peaks of c_s from the paper\'s S_s; with S_s(f) they are at 321 and 392 Hz',
    'test_strip.test_fig11_almost_no_force_transferred_above_coincidence':
        'the modulus keeps rising above 1 kHz: 0.81 at k_x/k_s = 1 (< 0.5 asserted)',
    'test_sidewall_wavenumbers.test_static_root1_is_sqrt2_not_half_pi':
        'asserts the static root of the paper\'s moduli; with the relaxed ones |z_1| = 1.362',
    'test_sidewall_wavenumbers.test_root2_ring_frequency_near_400_hz':
        'asserts the phase of root 2 against the paper\'s constant loss angle below 250 Hz',
    'test_sidewall_wavenumbers.test_root3_rotational_cut_on_near_4_khz':
        'the cut-on is above the band, where the causal shear modulus has risen further: 5041 Hz',
}


@pytest.fixture(scope='module')
def table1():
    return load_tyre_yaml(TABLE1_CONFIG, overrides=CAUSAL)


@pytest.fixture(scope='module')
def base(table1):
    import test_sidewall_claims
    return sidewall_stiffness_matrices(table1.sidewall, np.concatenate([[0.0], test_sidewall_claims.F]))


@pytest.fixture(scope='module')
def causal_tyre():
    return load_tyre_yaml(DEFAULT_CONFIG, overrides=CAUSAL)


@pytest.fixture(scope='module')
def model(causal_tyre):
    found = bm.belt_foundation(causal_tyre, test_belt_claims.F)
    return found, bm.belt_line_mobilities(causal_tyre, test_belt_claims.F, found)


@pytest.fixture(scope='module')
def hub(causal_tyre):
    return hf.hub_force_transfer(causal_tyre, test_hubforce.F)


@pytest.fixture(autouse=True)
def _causal_module_tyres(monkeypatch, causal_tyre):
    """Make the claim modules' ``TYRE`` the causal default tyre while their tests run here."""
    for module in (test_belt_claims, test_hubforce):
        monkeypatch.setattr(module, 'TYRE', causal_tyre)


@pytest.mark.parametrize(('config', 'max_ratio'), [(TABLE1_CONFIG, 0.9), (DEFAULT_CONFIG, 0.5)])
def test_fig12_with_the_tyre_belt_wavenumber_causal(config, max_ratio, monkeypatch):
    # test_strip's test loads its tyre itself: with the causal law here.
    monkeypatch.setattr(test_strip, 'load_tyre_yaml', lambda path: load_tyre_yaml(path, overrides=CAUSAL))
    test_strip.test_fig12_with_the_tyre_belt_wavenumber(config, max_ratio)


def test_every_claim_test_runs_here_or_is_listed_as_moved():
    import test_cavity
    import test_sidewall_claims
    import test_sidewall_wavenumbers
    here = {name.removesuffix('_causal') for name in globals() if name.startswith('test_')}
    claims = {test_sidewall_claims: None, test_belt_claims: None,
              test_hubforce: {'test_contact_zone_is_the_largest_component_except_below_90hz',
                              'test_free_acoustic_peak_near_230hz', 'test_free_belt_n1_near_80hz_and_modes_below_150hz',
                              'test_forced_acoustic_near_80_and_200hz', 'test_circumferential_term_size',
                              'test_hub_stiffness_signs_are_positive_statically', 'test_zero_hz_is_static_limit',
                              'test_total_is_sum_of_included_components', 'test_line_contact_limit_is_continuous'},
              test_cavity: {'test_free_acoustic_peak_fixed_by_geometry'},
              test_strip: {name for name in dir(test_strip)
                           if name.startswith(('test_fig', 'test_small', 'test_width'))},
              test_sidewall_wavenumbers: {'test_static_root1_is_sqrt2_not_half_pi',
                                          'test_root1_flat_then_tension_dominated',
                                          'test_root2_ring_frequency_near_400_hz',
                                          'test_root3_rotational_cut_on_near_4_khz'}}
    for module, names in claims.items():
        names = names if names is not None else {n for n in dir(module) if n.startswith('test_')}
        for name in names:
            assert name in here or f'{module.__name__}.{name}' in MOVED, f'{module.__name__}.{name}'
    for key in MOVED:
        assert key.split('.')[1] not in here


# ---------------------------------------------------------------------------
# The numbers behind the claims, both laws (the table of docs/damping.md)
# ---------------------------------------------------------------------------

def claim_rows() -> list[tuple[str, str, str]]:
    """Return ``(quantity, loss_factor, causal)`` for every claim, as docs/damping.md lists them."""
    f = np.geomspace(1.0, 1e4, 3000)
    high = (f >= 1000) & (f <= 3000)
    sweep = np.geomspace(0.1, 1e4, 2001)
    fb = np.arange(1.0, 1201.0)
    fh = np.arange(1.0, 1001.0)
    rows: dict[str, list[str]] = {}

    def put(key: str, value: str) -> None:
        rows.setdefault(key, []).append(value)

    for law in ('loss_factor', 'causal'):
        over = {'damping.law': law}
        t1 = load_tyre_yaml(TABLE1_CONFIG, overrides=over)
        td = load_tyre_yaml(DEFAULT_CONFIG, overrides=over)
        b = sidewall_stiffness_matrices(t1.sidewall, np.concatenate([[0.0], f]))
        k0 = abs(b.vertical_input[0])
        put('Fig. 3 static vertical input stiffness, N/m^2 (claim 1.5e6)', f'{k0:.3g}')
        put('Fig. 3 largest |K_in|/K(0) - 1 up to 50 Hz (claim: a static stiffness)',
            f'{np.max(np.abs(np.abs(b.vertical_input[1:][f <= 50]) / k0 - 1)):.3f}')
        v = np.abs(b.vertical_input[1:])
        band = (f > 100) & (f < 350)
        put('Fig. 3 dip, Hz (claim 220)', f'{f[band][np.argmin(v[band])]:.0f}')
        i = argrelmax(np.abs(b.vertical_transfer[1:]))[0]
        put('Fig. 3 first transfer peak above 300 Hz, Hz (claim 400)', f'{f[i[f[i] > 300][0]]:.0f}')
        put('Fig. 4 static vertical/horizontal input (claim 20)',
            f'{abs(b.vertical_input[0]) / abs(b.horizontal_input[0]):.1f}')
        put('Fig. 4 median vertical/horizontal input 1-3 kHz (claim 2-3)',
            f'{np.median(np.abs(b.vertical_input[1:][high]) / np.abs(b.horizontal_input[1:][high])):.2f}')
        k = [abs(sidewall_stiffness_matrices(t1.replace(pressure_pa=p).sidewall, [0.0]).vertical_transfer[0])
             for p in (1e5, 2e5, 4e5)]
        put('Fig. 5 static transfer ratio 1->2 bar, 2->4 bar', f'{k[1] / k[0]:.2f}, {k[2] / k[1]:.2f}')
        med = [np.median(np.abs(sidewall_stiffness_matrices(t1.replace(pressure_pa=p).sidewall, f)
                                .vertical_transfer[high])) for p in (1e5, 2e5, 4e5)]
        put('Fig. 5 change of the 1-3 kHz median transfer at 1 and 4 bar', f'{med[0] / med[1] - 1:+.2f}, '
            f'{med[2] / med[1] - 1:+.2f}')

        def angle(tyre, p):
            return tyre.replace(sidewall__half_angle_rad=p, sidewall__contact_angle_rad=np.pi / 2 - p)
        kk = {p: sidewall_stiffness_matrices(angle(t1, p).sidewall, [0.0]) for p in (1e-3, np.pi / 6, np.pi / 2)}
        put('Fig. 6 static horizontal transfer at pi/6 and pi/2, N/m^2',
            f'{abs(kk[np.pi / 6].horizontal_transfer[0]):.3g}, {abs(kk[np.pi / 2].horizontal_transfer[0]):.3g}')
        put('Fig. 7 static vertical transfer at 1e-3 rad (claim 4.5e6); semicircle V/H (claim 3)',
            f'{abs(kk[1e-3].vertical_transfer[0]):.3g}; '
            f'{abs(kk[np.pi / 2].vertical_transfer[0]) / abs(kk[np.pi / 2].horizontal_transfer[0]):.2f}')
        first = []
        for t_mm in (2, 8, 16):
            tt = t1.replace(sidewall__thickness_m=t_mm * 1e-3, sidewall__mass_per_area_kg_per_m2=7.7 * t_mm / 7)
            kt = np.abs(sidewall_stiffness_matrices(tt.sidewall, f).vertical_transfer)
            j = argrelmax(kt)[0]
            first.append(f[j[f[j] > 100][0]])
        put('Fig. 8 first transfer peak at 2, 8, 16 mm, Hz', ', '.join(f'{x:.0f}' for x in first))
        sw = t1.sidewall
        roots = sidewall_wavenumbers(sw, sweep)
        put('Sec. 2.2.1 |k_1 a_s| at 1 Hz (claim pi/2; Eq. 2 gives sqrt 2)',
            f'{abs(sidewall_wavenumbers(sw, [1.0])[0, 0]) * sw.radius_m:.3f}')
        put('Sec. 2.2.2 root 2 phase above -pi/4 from, Hz (claim 400)',
            f'{sweep[np.argmax(np.angle(roots[:, 1]) > -np.pi / 4)]:.0f}')
        put('Sec. 2.2.3 root 3 phase above -pi/4 from, Hz (claim 4000)',
            f'{sweep[np.argmax(np.angle(roots[:, 2]) > -np.pi / 4)]:.0f}')
        ks = free_shear_wavenumber(sw, f)
        peaks = [f[argrelmax(np.abs(sidewall_circumferential_stiffness(sw, f, r * ks.real)[1]))[0][0]]
                 for r in (0.5, 0.7)]
        put('Figs. 10-11 first strip peak at k_x/k_s = 0.5, 0.7, Hz', f'{peaks[0]:.0f}, {peaks[1]:.0f}')
        found = bm.belt_foundation(td, fb)
        m = bm.belt_line_mobilities(td, fb, found)

        def pk(y, grid=fb):
            return grid[find_peaks(np.abs(y))[0]]
        put('Fig. 17 rigid-body rotation, Hz (claim 50)', f'{pk(m.tangential_input)[0]:.0f}')
        put('Figs. 15, 17 n = 1 translation, Hz (claim 80)', f'{pk(m.radial_input)[0]:.0f}, '
            f'{pk(m.tangential_input)[1]:.0f}')
        band = (fb >= 120) & (fb <= 300)
        put('Fig. 17 ring-frequency dip, Hz (claim 180-200)',
            f'{fb[band][np.argmin(np.abs(m.tangential_input[band]))]:.0f}')
        low = fb <= 20
        stiff = np.abs(1j * 2 * np.pi * fb[low] / m.radial_input[low])
        put('Fig. 15 spread of the line stiffness below 20 Hz (claim: a stiffness)',
            f'{np.ptp(stiff) / stiff.mean():.3f}')
        h = hf.hub_force_transfer(td, fh)
        h0 = hf.hub_force_transfer(td, [0.0]).total[0]
        # an imaginary part below 1e-12 of |H(0)| is rounding (it moves with the order of the sums): shown as 0
        h0_imag = h0.imag if abs(h0.imag) > 1e-12 * abs(h0) else 0.0
        put('Eq. 49 static hub force H(0), N/m (real for a causal system)', f'{h0.real:.6g} {h0_imag:+.3g}i')
        comps = np.abs([h.contact_patch, h.free_belt, h.free_acoustic, h.forced_acoustic])
        put('Fig. 21 share of 1-1000 Hz where the contact zone is largest', f'{np.mean(np.argmax(comps, 0) == 0):.2f}')
        put('Fig. 21 free acoustic peak, Hz (claim 230)', f'{fh[np.argmax(np.abs(h.free_acoustic))]:.0f}')
        pb = pk(h.free_belt, fh)
        put('Fig. 21 free belt first peak, Hz (claim 80); peaks in 90-150 Hz', f'{pb[0]:.0f}; '
            f'{np.sum((pb > 90) & (pb < 150))}')
        pf = pk(h.forced_acoustic, fh)
        p80, p200 = pf[np.argmin(np.abs(pf - 80))], pf[np.argmin(np.abs(pf - 200))]
        put('Fig. 21 forced acoustic maxima near 80 and 200 Hz, Hz', f'{p80:.0f}, {p200:.0f}')
        fa = np.linspace(150.0, 320.0, 3401)
        put('App. A free acoustic peak, Hz (claim 230)',
            f'{fa[np.argmax(np.abs(cavity.free_acoustic_hub_force(td, fa)))]:.1f}')
    return [(key, a, c) for key, (a, c) in rows.items()]


def claim_table() -> str:
    """Return the Markdown table of :func:`claim_rows`."""
    lines = ['| claim: quantity | loss_factor | causal |', '|---|---|---|']
    lines += [f'| {q} | {a} | {c} |' for q, a, c in claim_rows()]
    return '\n'.join(lines)


def test_docs_list_the_numbers_of_both_laws():
    text = DOC.read_text()
    table = re.search(r'<!-- claims:begin -->\n(.*?)\n<!-- claims:end -->', text, re.S)
    assert table is not None, 'docs/damping.md has no claims table'
    assert table.group(1) == claim_table(), ('docs/damping.md is stale: '
                                                 'PYTHONPATH=test:test/model python test/model/test_damping_claims.py')


if __name__ == '__main__':
    print(claim_table())
