"""The side-wall stiffness paths before the block-solve fast path: the reference of an A/B test and two benches.

Kept in behaviour: roots of Eq. (2) recomputed by every call, one guarded
LAPACK 6x6 solve (:func:`tyre_wave_ros.model.sidewall.wave_solution.wave_stiffness`)
per frequency and arc length, one call per width-fluctuation node.  The fast
path of :mod:`tyre_wave_ros.model.sidewall`, :mod:`~tyre_wave_ros.model.strip`
and :mod:`~tyre_wave_ros.model.averaging` must agree with these functions to
rounding (``test/model/test_sidewall_fast.py``); the benchmarks
``bench/bench_sidewall.py`` and ``bench/bench_hubforce.py`` time both in one
process.  Not used by the model itself.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from tyre_wave_ros.model.array_types import ComplexArray, FloatArray
from tyre_wave_ros.model.averaging import gauss_hermite_lengths
from tyre_wave_ros.model.parameters import SidewallParameters
from tyre_wave_ros.model.sidewall import CHUNK_FREQUENCIES, WARN_RCOND, SidewallStiffness, sidewall_moduli
from tyre_wave_ros.model.sidewall.moduli import checked_frequencies
from tyre_wave_ros.model.sidewall.state_space import state_space_solution
from tyre_wave_ros.model.sidewall.wave_solution import wave_stiffness
from tyre_wave_ros.model.strip import modified_wavenumber, sidewall_circumferential_stiffness
from tyre_wave_ros.model.wave_equation import solve_wavenumbers

__all__ = [
    'belt_wavenumber_modified_stiffness_reference',
    'sidewall_pair_reference',
    'sidewall_stiffness_matrices_reference',
    'sidewall_stiffness_reference',
    'width_averaged_stiffness_reference',
]


def sidewall_stiffness_matrices_reference(sw: SidewallParameters, frequency_hz: ArrayLike,
                                          wavenumbers: ArrayLike | None = None, length_m: float | None = None,
                                          ratio_wavenumbers: ArrayLike | None = None) -> SidewallStiffness:
    """:func:`.sidewall.sidewall_stiffness_matrices` as landed (chunks of 1024, LAPACK per chunk)."""
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float)).reshape(-1)
    if f.size <= CHUNK_FREQUENCIES:
        return _stiffness_matrices(sw, f, wavenumbers, length_m, ratio_wavenumbers)
    parts = []
    for start in range(0, f.size, CHUNK_FREQUENCIES):
        sl = slice(start, start + CHUNK_FREQUENCIES)
        parts.append(_stiffness_matrices(
            sw, f[sl], None if wavenumbers is None else np.asarray(wavenumbers)[sl], length_m,
            None if ratio_wavenumbers is None else np.asarray(ratio_wavenumbers)[sl]))
    return SidewallStiffness(f, np.concatenate([p.input_n_per_m2 for p in parts]),
                             np.concatenate([p.transfer_n_per_m2 for p in parts]))


def _stiffness_matrices(sw: SidewallParameters, frequency_hz: ArrayLike, wavenumbers: ArrayLike | None,
                        length_m: float | None, ratio_wavenumbers: ArrayLike | None) -> SidewallStiffness:
    f, omega = checked_frequencies(frequency_hz)
    m = sidewall_moduli(sw, length_m)
    k_in = np.empty((f.size, 2, 2), dtype=complex)
    k_tr = np.empty((f.size, 2, 2), dtype=complex)
    if wavenumbers is None:
        dyn = f > 0.0
        poor = np.zeros(f.size, dtype=bool)
        if dyn.all():
            k = solve_wavenumbers(m.radius_m, m.shear, m.tension, m.pressure_radius, m.axial, m.bending,
                                  m.mass_per_area, m.rotational_inertia, omega)
            k_in, k_tr, rcond = wave_stiffness(m, f, omega, k, warn=False, fallback=True)
            poor = rcond < WARN_RCOND
        elif dyn.any():
            k = solve_wavenumbers(m.radius_m, m.shear, m.tension, m.pressure_radius, m.axial, m.bending,
                                  m.mass_per_area, m.rotational_inertia, omega[dyn])
            k_in[dyn], k_tr[dyn], rcond = wave_stiffness(m, f[dyn], omega[dyn], k, warn=False,
                                                          fallback=True)
            poor[np.flatnonzero(dyn)[rcond < WARN_RCOND]] = True
        fallback = ~dyn | poor
        if fallback.any():
            k_in, k_tr = k_in.copy(), k_tr.copy()
            st = state_space_solution(m, f[fallback], omega[fallback])
            k_in[fallback] = st.input_n_per_m2
            k_tr[fallback] = st.transfer_n_per_m2
    else:
        k = np.asarray(wavenumbers, dtype=complex)
        if k.shape != (f.size, 3):
            raise ValueError(f'wavenumbers must have shape (n_freq, 3) = ({f.size}, 3), got {k.shape}')
        kr = None if ratio_wavenumbers is None else np.asarray(ratio_wavenumbers, dtype=complex)
        if kr is not None and kr.shape != k.shape:
            raise ValueError(f'ratio_wavenumbers must have shape {k.shape}, got {kr.shape}')
        k_in, k_tr, _ = wave_stiffness(m, f, omega, k, k_ratio=kr)
    return SidewallStiffness(f, k_in, k_tr)


def _wavenumbers(sw: SidewallParameters, f: FloatArray) -> ComplexArray:
    _, omega = checked_frequencies(f)
    m = sidewall_moduli(sw)
    return solve_wavenumbers(m.radius_m, m.shear, m.tension, m.pressure_radius, m.axial, m.bending,
                             m.mass_per_area, m.rotational_inertia, omega)


def belt_wavenumber_modified_stiffness_reference(sw: SidewallParameters, frequency_hz: ArrayLike,
                                                 belt_wavenumber_per_m: ArrayLike,
                                                 length_m: float | None = None) -> SidewallStiffness:
    """:func:`.strip.belt_wavenumber_modified_stiffness` as landed."""
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    k = _wavenumbers(sw, f)
    kx = np.broadcast_to(np.asarray(belt_wavenumber_per_m, dtype=float), f.shape)
    k_mod = modified_wavenumber(k, kx[:, None])
    plain = kx == 0.0
    if plain.all():
        return sidewall_stiffness_matrices_reference(sw, f, length_m=length_m)
    out = sidewall_stiffness_matrices_reference(sw, f[~plain], wavenumbers=k_mod[~plain], length_m=length_m)
    if not plain.any():
        return out
    k_in = np.empty((f.size, 2, 2), dtype=complex)
    k_tr = np.empty((f.size, 2, 2), dtype=complex)
    k_in[~plain], k_tr[~plain] = out.input_n_per_m2, out.transfer_n_per_m2
    ref = sidewall_stiffness_matrices_reference(sw, f[plain], length_m=length_m)
    k_in[plain], k_tr[plain] = ref.input_n_per_m2, ref.transfer_n_per_m2
    return SidewallStiffness(f, k_in, k_tr)


def width_averaged_stiffness_reference(sw: SidewallParameters, frequency_hz: ArrayLike,
                                       belt_wavenumber_per_m: ArrayLike | None = None, samples: int | None = None,
                                       relative_std: float | None = None) -> SidewallStiffness:
    """:func:`.averaging.width_averaged_stiffness` as landed (one full evaluation per node)."""
    n = sw.width_fluctuation_samples if samples is None else int(samples)
    sigma = sw.width_fluctuation_relative_std if relative_std is None else float(relative_std)
    lengths, weights = gauss_hermite_lengths(sw.length_m, sigma, n)
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    k_in = np.zeros((f.size, 2, 2), dtype=complex)
    k_tr = np.zeros((f.size, 2, 2), dtype=complex)
    for length, weight in zip(lengths, weights, strict=True):
        if belt_wavenumber_per_m is None:
            s = sidewall_stiffness_matrices_reference(sw, f, length_m=length)
        else:
            s = belt_wavenumber_modified_stiffness_reference(sw, f, belt_wavenumber_per_m, length_m=length)
        k_in += weight * s.input_n_per_m2
        k_tr += weight * s.transfer_n_per_m2
    return SidewallStiffness(f, k_in, k_tr)


def sidewall_stiffness_reference(sw: SidewallParameters, frequency_hz: ArrayLike, model: str = 'plain',
                                 belt_wavenumber_per_m: ArrayLike | None = None) -> SidewallStiffness:
    """:func:`.averaging.sidewall_stiffness` as landed (models as there, no argument checks)."""
    if model == 'plain':
        return sidewall_stiffness_matrices_reference(sw, frequency_hz)
    if model == 'belt_wavenumber':
        return belt_wavenumber_modified_stiffness_reference(sw, frequency_hz, belt_wavenumber_per_m)
    return width_averaged_stiffness_reference(sw, frequency_hz, belt_wavenumber_per_m)


def sidewall_pair_reference(sw: SidewallParameters, f: FloatArray, model: str, k_x: FloatArray,
                            free_wavenumbers: ComplexArray | None = None
                            ) -> tuple[ComplexArray, ComplexArray, ComplexArray, ComplexArray]:
    """:func:`tyre_wave_ros.model.belt.foundation.sidewall_pair` as landed.

    Returns (radial input, radial hub, circumferential input, circumferential hub), each (n,).

    ``free_wavenumbers`` is accepted (and ignored) so this can stand in for the new function in tests.
    """
    kx = None if model == 'plain' else k_x
    stiff = sidewall_stiffness_reference(sw, f, model=model, belt_wavenumber_per_m=kx)
    k_c_in, k_c_tr = sidewall_circumferential_stiffness(sw, f, belt_wavenumber_per_m=0.0 if kx is None else kx)
    return (np.asarray(stiff.input_n_per_m2)[:, 0, 0], -np.asarray(stiff.transfer_n_per_m2)[:, 0, 0],
            np.asarray(k_c_in), np.asarray(k_c_tr))
