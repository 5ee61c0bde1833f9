"""The side-wall boundary problem's failures: singular (an error) and ill-conditioned (a warning).

The thresholds are on the estimated reciprocal condition number of the
row-equilibrated 6x6 boundary matrix of Eq. (23) (:func:`.wave_solution.solve_guarded`).
"""

from __future__ import annotations

import numpy as np

from ...core.errors import TyreWaveError

__all__ = ['SINGULAR_RCOND', 'WARN_RCOND', 'SidewallConditioningWarning', 'SidewallSingularError']

#: Reciprocal 1-norm condition number of the row-equilibrated 6x6 boundary matrix below which
#: the system is treated as singular (an error): fewer than ~3 significant digits would remain.
SINGULAR_RCOND = 1e-13
#: Reciprocal condition number below which a :class:`SidewallConditioningWarning` is issued
#: (fewer than ~8 significant digits). Table 1 and 2 side-walls stay above it over 0.1 Hz-10 kHz.
WARN_RCOND = 1e-8


class SidewallSingularError(TyreWaveError, np.linalg.LinAlgError):
    """The side-wall boundary problem is singular at some frequency (e.g. coincident wavenumbers)."""


class SidewallConditioningWarning(RuntimeWarning):
    """The side-wall boundary problem is ill-conditioned: results have few significant digits."""

