"""The belt: a curved, tensioned, pressurised Timoshenko ring on two side-wall foundations.

The belt model is Part 1 of Pinnington's paper (its Ref. [3]), which is not
available; this module reconstructs it (derivation in ``docs/belt.md``) so that
its unloaded dispersion relation is *exactly* Eq. (2) of Part 2 written with
the belt's parameters and radius (verified numerically in
``test/model/test_belt.py``).  Per unit width of belt, with ``c = a theta``
the arc coordinate, ``w`` radial (positive outwards), ``u`` circumferential
(positive towards +c), ``beta`` the bending rotation, and ``' = d/dc``:

* strains: ``eps = u' + w/a`` (Eq. 29 with the belt radius), ``gamma = w' - beta``,
  ``Phi = w' - u/a`` (Eq. 26, sign reversed), ``kappa = beta' + w/a**2``;
* resultants: ``N_d = A eps``, ``Q = S gamma``, ``M = B kappa`` and the net
  transverse force ``F = Q + N Phi`` (Eq. 28);
* radial:       ``F' - N_d/a + P w/a - k_r w + mu omega**2 w + q_r = 0``;
* tangential:   ``N_d' - k_c u + mu omega**2 u + q_t = 0``;
* rotation:     ``M' + Q + I omega**2 beta = 0``.

``k_r = 2 K_r / b`` and ``k_c = 2 K_c / b`` (N/m^3) are the two side-walls'
radial and circumferential dynamic stiffnesses per length (N/m^2) spread over
the belt width ``b``.  With ``k_r = k_c = 0`` the determinant of this system is
Eq. (2) with ``S_s, N_s, P a_s, A_s, B_s, mu_s, I_s, a_s`` replaced by the belt's
``S_c, N_c, P a, A_c, B_c, mu, I_c, a``.  The tangential equation has no shear
or tension term: that is what Eq. (9) (the u/w ratio ``-i z/(z**2 - z_L**2)``)
requires; the curvature ``kappa`` contains ``w/a**2``: that is what the
numerator ``1 + R`` of ``E_p`` (Eq. 11) requires.  The reconstructed system is
*not* self-adjoint (the cross terms u-w and beta-w are not symmetric), so the
cross transfer functions are not reciprocal; the radial-radial and
tangential-tangential transfers are (mirror symmetry of the ring), and the tests
check exactly those.

Conventions: ``exp(+i omega t)``; a wave towards +c is ``exp(-i k c)`` with
``Im k < 0``; complex moduli ``X (1 + i eta)``.  A *line* force is a force per
metre of belt width (N/m) applied along a generator of the belt at ``theta = 0``;
line mobility ``Y = v / f`` has the unit ``m^2/(N s)`` (velocity per force per
metre of width).  For a total force ``F = f b`` spread over the width, ``v / F = Y / b``.

Modules
-------
* :mod:`.ring`: the ring's properties, operator, dispersion relation and waves;
* :mod:`.response`: the closed ring driven by a line force (six waves and a
  Fourier series) and the free belt between the contact edges;
* :mod:`.foundation`: the side-wall foundation and the dominant belt wavenumber;
* :mod:`.mobilities`: line and point mobilities of the unloaded tyre.
"""

from __future__ import annotations

from .foundation import (
    KX_P_TANGENTIAL,
    KX_S_NONE,
    KX_S_TRAVELLING,
    KX_SIGMA,
    BeltFoundation,
    belt_foundation,
    dominant_belt_wavenumber,
    sidewall_pair,
)
from .mobilities import BeltLineMobilities, BeltPointMobilities, belt_line_mobilities, belt_point_mobilities
from .response import (
    FreeBeltWaves,
    RingResponse,
    free_belt_waves,
    hurwitz_zeta,
    ring_displacement_response,
    ring_forced_response,
    ring_forced_response_fourier,
)
from .ring import (
    STATIC_FREQUENCY_HZ,
    RingProperties,
    belt_tension_n_per_m,
    cubic_roots,
    dispersion_coefficients,
    ring_matrix,
    ring_properties,
    state_columns,
    wave_ratios,
    wavenumbers,
)

__all__ = [
    'KX_P_TANGENTIAL',
    'KX_SIGMA',
    'KX_S_NONE',
    'KX_S_TRAVELLING',
    'STATIC_FREQUENCY_HZ',
    'BeltFoundation',
    'BeltLineMobilities',
    'BeltPointMobilities',
    'FreeBeltWaves',
    'RingProperties',
    'RingResponse',
    'belt_foundation',
    'belt_line_mobilities',
    'belt_point_mobilities',
    'belt_tension_n_per_m',
    'cubic_roots',
    'dispersion_coefficients',
    'dominant_belt_wavenumber',
    'free_belt_waves',
    'hurwitz_zeta',
    'ring_displacement_response',
    'ring_forced_response',
    'ring_forced_response_fourier',
    'ring_matrix',
    'ring_properties',
    'sidewall_pair',
    'state_columns',
    'wave_ratios',
    'wavenumbers',
]
