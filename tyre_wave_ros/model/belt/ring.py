"""The belt ring: its per-width properties, its operator, dispersion relation and waves.

The ring equations are those of the package docstring (:mod:`tyre_wave_ros.model.belt`);
the side-wall foundation enters as the stiffnesses per area ``k_r``, ``k_c``.

Damping: with the paper's law the lossy properties are complex numbers; with the causal law
(``damping.law: causal``, :mod:`..damping`) they depend on frequency, and
:meth:`RingProperties.at` binds them to the frequency grid of a solution (arrays ``(n,)``,
like the foundation ``k_r``, ``k_c``).  Every function here that takes ``frequency_hz``
binds an unbound ring to it; the grid is the *requested* one, so that at 0 Hz the moduli
take their static, real values even where the structure is evaluated at
:data:`STATIC_FREQUENCY_HZ`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..array_types import ComplexArray, FloatArray
from ..damping import damped_modulus
from ..parameters import PAPER_DAMPING, BeltParameters, DampingParameters, SidewallParameters
from ..wave_equation import angular_frequency

__all__ = [
    'STATIC_FREQUENCY_HZ',
    'RingProperties',
    'belt_tension_n_per_m',
    'cubic_roots',
    'dispersion_coefficients',
    'ring_matrix',
    'ring_properties',
    'state_columns',
    'wave_ratios',
    'wavenumbers',
]

#: Frequencies below this (Hz) are evaluated at this value: the static limit is
#: reached to ~ (1e-3/50)**2 relative and no 0/0 appears at 0 Hz.
STATIC_FREQUENCY_HZ = 1.0e-3


@dataclass(frozen=True)
class RingProperties:
    """Per-width properties of the belt ring (complex where lossy).

    Attributes
    ----------
    radius_m : float
        Belt radius a, m.
    shear_n_per_m, tension_n_per_m, axial_n_per_m : complex
        S_c (1 + i eta), N_c (1 + i eta_t), A_c (1 + i eta_a), N/m.
    bending_n_m : complex
        B_c (1 + i eta), N m.
    pressure_pa : float
        Inflation pressure P acting on the belt (term ``P w / a``), Pa.
    mass_per_area_kg_per_m2 : float
        mu, kg/m^2.
    rotational_inertia_kg : float
        I_c per area, kg (kg m^2 / m^2).
    cross_twist_n_per_m : complex
        Extra ``w''`` coefficient of a cross-belt mode (``2 H k_m**2``,
        :func:`belt_point_mobilities`); 0 for the one-dimensional (m = 0) belt,
        which is the whole of the paper's Eq. (2) model.  Set by the caller under the
        damping law (an array on the ring's grid for a bound causal ring).
    damping : DampingParameters
        The damping law of the lossy properties.
    paper_moduli : tuple or None
        The paper's (shear, tension, axial, bending) once :meth:`at` has bound the
        fields to a frequency grid (causal law); None otherwise.
    """

    radius_m: float
    shear_n_per_m: complex | ComplexArray
    tension_n_per_m: complex | ComplexArray
    axial_n_per_m: complex | ComplexArray
    bending_n_m: complex | ComplexArray
    pressure_pa: float
    mass_per_area_kg_per_m2: float
    rotational_inertia_kg: float
    cross_twist_n_per_m: complex | ComplexArray = 0.0
    damping: DampingParameters = PAPER_DAMPING
    paper_moduli: tuple[complex, complex, complex, complex] | None = None

    def at(self, frequency_hz: ArrayLike) -> RingProperties:
        """Return the ring with its lossy properties at ``frequency_hz`` (Hz, shape ``(n,)``) of the damping law.

        The paper's law, or a ring already bound to ``n`` frequencies: ``self``.  The causal law:
        a copy whose shear, tension, axial and bending are ``(n,)`` arrays (real at 0 Hz).
        """
        if not self.damping.causal:
            return self
        f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
        if self.paper_moduli is not None and np.shape(self.shear_n_per_m) == f.shape:
            return self
        paper = self.paper_moduli or (complex(self.shear_n_per_m), complex(self.tension_n_per_m),
                                      complex(self.axial_n_per_m), complex(self.bending_n_m))
        shear, tension, axial, bending = (np.asarray(damped_modulus(x, f, self.damping, tension=i == 1),
                                                     dtype=complex) for i, x in enumerate(paper))
        return dataclasses.replace(self, shear_n_per_m=shear, tension_n_per_m=tension, axial_n_per_m=axial,
                                   bending_n_m=bending, paper_moduli=paper)

    def moduli(self, ndim: int) -> tuple[complex | ComplexArray, ...]:
        """Return (shear, tension, axial, bending, cross twist) ready to broadcast on ``ndim`` axes, frequency first."""
        return tuple(x if np.ndim(x) == 0 else np.reshape(x, np.shape(x) + (1,) * (ndim - 1))
                     for x in (self.shear_n_per_m, self.tension_n_per_m, self.axial_n_per_m, self.bending_n_m,
                               self.cross_twist_n_per_m))


def belt_tension_n_per_m(belt: BeltParameters, sidewall: SidewallParameters) -> float:
    """Return the static circumferential belt tension per width N_c, N/m (Table 3: "Eq. A.4 [3]").

    * ``pressure_radius``: ``N_c = P a`` (a free pressurised ring);
    * ``radial_balance``: radial equilibrium of a belt element of unit length,
      ``P b = N_c b / a + 2 N_s sin(phi_1)``: the pressure on the belt width is
      carried by the belt hoop tension and by the radial components of the two
      side-wall tensions ``N_s = P a_s`` (Table 1), which leave the belt at the
      angle ``phi_1`` from the axial direction (their normal is ``phi_1`` from the
      vertical, Eq. 13).  Hence ``N_c = a (P - 2 P a_s sin(phi_1) / b)``;
    * ``explicit``: ``belt.tension_n_per_m``.

    Raises
    ------
    ValueError
        If the radial balance gives a compressive (negative) belt tension.
    """
    p = sidewall.pressure_pa
    if belt.tension_model == 'pressure_radius':
        return p * belt.radius_m
    if belt.tension_model == 'explicit':
        return belt.tension_n_per_m
    n_c = belt.radius_m * (p - 2.0 * sidewall.tension_n_per_m * math.sin(sidewall.contact_angle_rad) / belt.width_m)
    if n_c <= 0.0:
        raise ValueError(f'belt.tension_model radial_balance: the side-wall tension carries more than the '
                         f'pressure on the belt (N_c = {n_c:.4g} N/m <= 0); use pressure_radius or explicit')
    return n_c


def ring_properties(belt: BeltParameters, sidewall: SidewallParameters) -> RingProperties:
    """Return the complex per-width ring properties of ``belt`` (Table 3 reading of docs/parameters.md).

    The paper's values, with the damping law ``belt.damping`` (bound by :meth:`RingProperties.at`).
    """
    eta_bs = belt.loss_factor_bending_shear
    return RingProperties(
        radius_m=belt.radius_m,
        shear_n_per_m=belt.shear_stiffness_circumferential_n_per_m * (1 + 1j * eta_bs),
        tension_n_per_m=belt_tension_n_per_m(belt, sidewall) * (1 + 1j * belt.loss_factor_tension),
        axial_n_per_m=belt.axial_stiffness_circumferential_n_per_m * (1 + 1j * belt.loss_factor_axial),
        bending_n_m=belt.bending_stiffness_circumferential_n_m * (1 + 1j * eta_bs),
        pressure_pa=sidewall.pressure_pa,
        mass_per_area_kg_per_m2=belt.mass_per_area_kg_per_m2,
        rotational_inertia_kg=belt.rotational_inertia_kg,
        damping=belt.damping,
    )



def _diagonals(ring: RingProperties, omega: FloatArray, k_r: ComplexArray,
               k_c: ComplexArray) -> tuple[complex | NDArray[np.complexfloating[Any, Any]], ...]:
    """Constant and D**2 coefficients of the diagonal of the ring operator (see :func:`ring_matrix`)."""
    a = ring.radius_m
    s, n, ax, b, twist = ring.moduli(np.ndim(omega))
    mw2 = ring.mass_per_area_kg_per_m2 * omega ** 2
    p1 = s + n + twist                                             # radial, D**2 w (F')
    p0 = -ax / a ** 2 + ring.pressure_pa / a - k_r + mw2           # -N_d/a, P w/a, foundation, inertia
    q1 = ax                                                        # tangential, D**2 u (N_d')
    q0 = mw2 - k_c
    r1 = b                                                         # rotation, D**2 beta (M')
    r0 = -s + ring.rotational_inertia_kg * omega ** 2
    c_uw = (n + ax) * ax / a ** 2                                  # -L12 L21 / D**2
    c_bw = s * (s + b / a ** 2)                                    # -L13 L31 / D**2
    return p1, p0, q1, q0, r1, r0, c_uw, c_bw


def ring_matrix(ring: RingProperties, omega: ArrayLike, d: ArrayLike,
                k_r: ArrayLike = 0.0, k_c: ArrayLike = 0.0) -> ComplexArray:
    """Return the ring operator L(d/dc -> d) acting on (w, u, beta), shape ``broadcast + (3, 3)``.

    Rows: radial, tangential, rotation equation (module docstring); the system
    is ``L y + q = 0`` for a load per area ``q = (q_r, q_t, 0)``.

    Parameters
    ----------
    ring : RingProperties
    omega : ndarray
        Angular frequency, rad/s.
    d : ndarray
        The derivative d/dc, 1/m: ``-i k`` for a wave ``exp(-i k c)``, ``i n / a``
        for the circumferential order n.
    k_r, k_c : complex or ndarray
        Radial and circumferential foundation stiffness per area, N/m^3.
    """
    omega, d, k_r, k_c = np.broadcast_arrays(np.asarray(omega), np.asarray(d), np.asarray(k_r), np.asarray(k_c))
    a = ring.radius_m
    s, n, ax, b, _ = ring.moduli(omega.ndim)
    p1, p0, q1, q0, r1, r0, _, _ = _diagonals(ring, omega, k_r, k_c)
    out = np.zeros(omega.shape + (3, 3), dtype=complex)
    out[..., 0, 0] = p1 * d ** 2 + p0
    out[..., 0, 1] = -(n + ax) * d / a           # N Phi' (-u'/a) and -N_d/a (-u'/a)
    out[..., 0, 2] = -s * d                      # Q' (-beta')
    out[..., 1, 0] = ax * d / a                  # N_d' (w'/a)
    out[..., 1, 1] = q1 * d ** 2 + q0
    out[..., 2, 0] = (s + b / a ** 2) * d        # Q (w') and M' (w'/a**2)
    out[..., 2, 2] = r1 * d ** 2 + r0
    return out


def dispersion_coefficients(ring: RingProperties, omega: ArrayLike,
                            k_r: ArrayLike = 0.0, k_c: ArrayLike = 0.0) -> ComplexArray:
    """Coefficients of ``det L(-i k) = c3 k**6 + c2 k**4 + c1 k**2 + c0``, shape ``(n, 4)``, highest first.

    Since ``L23 = L32 = 0``, ``det L = L11 L22 L33 - L12 L21 L33 - L13 L31 L22``,
    a cubic in ``x = d**2 = -k**2``.  With ``k_r = k_c = 0`` and the normalisation
    ``z = k a`` this is Eq. (2) times ``-A**2 B / a**6``.
    """
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    omega, k_r, k_c = np.broadcast_arrays(omega, np.asarray(k_r), np.asarray(k_c))
    p1, p0, q1, q0, r1, r0, c_uw, c_bw = _diagonals(ring, omega, k_r, k_c)
    one = np.ones_like(omega, dtype=complex)
    x3 = p1 * q1 * r1 * one
    x2 = p1 * q1 * r0 + p1 * q0 * r1 + p0 * q1 * r1 + c_uw * r1 + c_bw * q1
    x1 = p1 * q0 * r0 + p0 * q1 * r0 + p0 * q0 * r1 + c_uw * r0 + c_bw * q0
    x0 = p0 * q0 * r0 * one
    # substitute x = -k**2
    return np.stack([-x3, x2, -x1, x0], axis=-1)


def cubic_roots(coeffs: ComplexArray) -> ComplexArray:
    """Roots of batched cubics ``c3 y**3 + c2 y**2 + c1 y + c0``, shape ``coeffs.shape[:-1] + (3,)``.

    Cardano's formula on the depressed cubic (the larger-modulus branch of the
    square root, so no cancellation), then three Newton steps on the original
    cubic.  Rows whose polished residual is not small (near-coincident roots)
    are recomputed from the companion matrix eigenvalues.  Cardano is much
    faster than batched ``eigvals`` for 3x3 (docs/belt.md).
    """
    c = coeffs / coeffs[..., :1]
    a2, a1, a0 = c[..., 1:2], c[..., 2:3], c[..., 3:4]
    p = a1 - a2 ** 2 / 3.0
    q = 2.0 * a2 ** 3 / 27.0 - a2 * a1 / 3.0 + a0
    disc = np.sqrt(q * q / 4.0 + p ** 3 / 27.0 + 0j)
    s1, s2 = -q / 2.0 + disc, -q / 2.0 - disc
    u = np.power(np.where(np.abs(s1) >= np.abs(s2), s1, s2), 1.0 / 3.0) * np.exp(2j * np.pi / 3.0 * np.arange(3))
    nonzero = u != 0
    y = np.where(nonzero, u - p / (3.0 * np.where(nonzero, u, 1.0)), 0.0) - a2 / 3.0

    def newton(y: ComplexArray) -> ComplexArray:
        for _ in range(3):
            f = ((y + a2) * y + a1) * y + a0
            df = (3 * y + 2 * a2) * y + a1
            nonzero_df = df != 0
            y = y - np.where(nonzero_df, f / np.where(nonzero_df, df, 1.0), 0.0)
        return y
    y = newton(y)
    scale = np.abs(y) ** 3 + np.abs(a2) * np.abs(y) ** 2 + np.abs(a1) * np.abs(y) + np.abs(a0)
    resid = np.abs(((y + a2) * y + a1) * y + a0) / np.where(scale > 0, scale, 1.0)
    bad = ~np.all(np.isfinite(y), axis=-1) | np.any(resid > 1e-10, axis=-1)
    if np.any(bad):
        comp = np.zeros(c[bad].shape[:-1] + (3, 3), dtype=complex)
        comp[..., 0, :] = -c[bad][..., 1:]
        comp[..., 1, 0] = 1.0
        comp[..., 2, 1] = 1.0
        y[bad] = np.linalg.eigvals(comp)
    return y


def wavenumbers(ring: RingProperties, frequency_hz: ArrayLike,
                k_r: ArrayLike = 0.0, k_c: ArrayLike = 0.0) -> ComplexArray:
    """Wavenumbers of the three waves travelling towards +c, shape ``(n, 3)``, 1/m, ``Im k <= 0``.

    Sorted by increasing ``|k|``.  For a purely real ``k**2 > 0`` (no damping) the
    root with ``Re k > 0`` is returned.
    """
    ring = ring.at(frequency_hz)
    omega = angular_frequency(np.atleast_1d(frequency_hz), STATIC_FREQUENCY_HZ)
    k2 = cubic_roots(dispersion_coefficients(ring, omega, k_r, k_c))
    k = np.sqrt(k2.astype(complex))
    flip = (k.imag > 0) | ((k.imag == 0) & (k.real < 0))
    k = np.where(flip, -k, k)
    order = np.argsort(np.abs(k), axis=-1)
    if k.ndim == 2:                                  # (n, 3): plain indexing, the same as take_along_axis
        ordered: ComplexArray = k[np.arange(k.shape[0])[:, None], order]
        return ordered
    return np.take_along_axis(k, order, axis=-1)


def wave_ratios(ring: RingProperties, frequency_hz: ArrayLike, k: ComplexArray,
                k_r: ArrayLike = 0.0, k_c: ArrayLike = 0.0) -> tuple[ComplexArray, ComplexArray]:
    """Return ``(u/w, beta/w)`` of the forward waves ``exp(-i k c)``, each of shape ``k.shape``.

    From the tangential and rotation rows of :func:`ring_matrix` with ``d = -i k``;
    the backward wave ``exp(+i k c)`` has both ratios with the opposite sign
    (cf. Eq. 9 and the diagonal matrix A_p of Eq. 10).
    """
    ring = ring.at(frequency_hz)
    omega = angular_frequency(np.atleast_1d(frequency_hz), STATIC_FREQUENCY_HZ)[..., None]
    k_r = np.asarray(k_r)[..., None] if np.ndim(k_r) else k_r
    k_c = np.asarray(k_c)[..., None] if np.ndim(k_c) else k_c
    mat = ring_matrix(ring, omega, -1j * k, k_r, k_c)
    return -mat[..., 1, 0] / mat[..., 1, 1], -mat[..., 2, 0] / mat[..., 2, 2]


def state_columns(ring: RingProperties, k: ComplexArray, ratio_u: ComplexArray, ratio_b: ComplexArray,
                  sign: int) -> ComplexArray:
    """State vectors (w, u, beta, F, N_d, M) of unit-w waves ``exp(-i sign k c)``, shape ``k.shape[:-1] + (6, 3)``."""
    a = ring.radius_m
    d = -1j * sign * k
    u = sign * ratio_u
    b = sign * ratio_b
    w = np.ones_like(k)
    shear, tension, axial, bending, twist = ring.moduli(k.ndim)       # bound causal ring: (n, 1) on (n, 3)
    f = ((shear + tension + twist) * d * w
         - shear * b - tension * u / a)
    nd = axial * (d * u + w / a)
    m = bending * (d * b + w / a ** 2)
    return np.stack([w, u, b, f, nd, m], axis=-2)
