"""Dynamic stiffness of a curved side-wall driven at the belt (paper Section 2, Eqs. 13-34).

The side-wall is an arc of length ``l_s`` and radius ``a_s`` (Eq. 1) between
the belt (``s = 0``) and the hub (``s = l_s``).  A vertical ``w_y1`` or
horizontal ``u_z1`` displacement at the belt drives three pairs of waves
(Eq. 2, :mod:`.wave_equation`); six boundary conditions give their amplitudes
and the forces at both ends give the input and transfer dynamic stiffness
per unit length of belt, N/m^2.

Conventions
-----------
``exp(+i omega t)``; a wave towards ``+s`` is ``exp(-i k s)`` with
``Im k < 0``.  Losses are complex moduli ``X (1 + i eta)``: shear
``S_s (1 + i eta_shear)``, bending ``B_s (1 + i eta_bending)``, axial
``A_s (1 + i eta_axial)``, tension ``N_s (1 + i eta_tension)``; the pressure
term ``P a_s`` is real.  A passive input stiffness has ``Im K >= 0``.
Matrix index 0 is vertical (``y``), 1 horizontal (``z``);
``K[..., i, j]`` is the force in direction ``i`` per unit displacement in
direction ``j``.

Corrections to the transcribed equations (derivations in ``docs/sidewall.md``)
-------------------------------------------------------------------------------
* Eq. (30) prints ``N = -A_s I^T (D_p A_p + I_0/a_s) L w``; Eq. (29) gives
  ``+A_s``.  Eq. (32) prints ``+i k_p`` in the force of the ``a`` wave; with
  ``D_p = diag(-i k_1, +i k_1, ...)`` Eq. (28) gives ``-i k_p``.  With the
  printed signs the static stiffness is complex at zero damping; with the
  corrected ones it is real (tested).
* Sections 2.5.2/2.5.3: ``w_1 = 1, u_1 = 0`` is read in the Cartesian input
  frame: ``(w_y1, u_z1) = (1, 0)`` (vertical) or ``(0, 1)`` (horizontal),
  transformed to ``(w_1, u_1)`` by ``Phi_1`` of Eq. (13).
* Section 2.4.5 "w_1 is zero" means ``w(l_s) = 0``.
* Each wave is referenced to the end it starts from (Eq. 4 already does so
  for the ``b`` waves), so no exponential exceeds 1 in modulus.
* At 0 Hz the roots 2a/2b coincide at ``k = 0`` and the wave basis is
  degenerate; the exact static limit is computed from the same ODE system by
  matrix exponentials (:func:`state_space_stiffness_matrices`).

Modules
-------
* :mod:`.moduli`: complex moduli, end frames, rotational boundary rows and the
  :class:`SidewallStiffness` result shared by every solution path;
* :mod:`.roots`: the roots of Eq. (2) in the layout of the block solver;
* :mod:`.wave_solution`: the 6x6 boundary problem of Eq. (23), solved by a
  guarded, row-equilibrated LAPACK solve;
* :mod:`.blocks`: the same problem by 3x3 block (Schur complement) solves, shared
  by several arc lengths (the fast path);
* :mod:`.state_space`: the same ODEs by matrix exponentials (exact static limit);
* :mod:`.stiffness`: the public entry points, which choose between them;
* :mod:`.errors`: the singular and ill-conditioned cases.
"""

from __future__ import annotations

from .errors import SINGULAR_RCOND, WARN_RCOND, SidewallConditioningWarning, SidewallSingularError
from .moduli import SidewallModuli, SidewallStiffness, sidewall_moduli
from .roots import sidewall_wavenumbers
from .state_space import state_space_matrix, state_space_stiffness_matrices
from .stiffness import CHUNK_FREQUENCIES, sidewall_stiffness_lengths, sidewall_stiffness_matrices

__all__ = [
    'CHUNK_FREQUENCIES',
    'SINGULAR_RCOND',
    'WARN_RCOND',
    'SidewallConditioningWarning',
    'SidewallModuli',
    'SidewallSingularError',
    'SidewallStiffness',
    'sidewall_moduli',
    'sidewall_stiffness_lengths',
    'sidewall_stiffness_matrices',
    'sidewall_wavenumbers',
    'state_space_matrix',
    'state_space_stiffness_matrices',
]
