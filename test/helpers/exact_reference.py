"""The exact model's side-wall block path as landed before the width lengths were batched: reference for A/B.

Kept in behaviour: one block solve (:func:`block_stiffness_reference`) per frequency chunk *and* per
arc length of the width-fluctuation average, and 3x3 block products row by row at every size
(:func:`mul3_reference`).  :func:`landed_exact` substitutes these for the live functions of
:mod:`tyre_wave_ros.model.sidewall` for the duration of a ``with`` block, so the whole exact model
(:func:`tyre_wave_ros.model.hubforce.hub_force_transfer` and everything above it) runs the landed
path; ``test/model/test_exact_batched.py`` compares the two and ``bench/bench_hubforce.py`` times
them alternately.  Not used by the model itself.
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Iterator

import numpy as np
from numpy.typing import ArrayLike

from tyre_wave_ros.model.array_types import BoolArray, ComplexArray, FloatArray
from tyre_wave_ros.model.parameters import SidewallParameters
from tyre_wave_ros.model.sidewall import blocks as blocks_module
from tyre_wave_ros.model.sidewall import stiffness as stiffness_module
from tyre_wave_ros.model.sidewall.blocks import (
    BLOCK_COND_LIMIT,
    BLOCK_RCOND_LIMIT,
    WaveBlocks,
    wave_blocks_t,
)
from tyre_wave_ros.model.sidewall.errors import WARN_RCOND
from tyre_wave_ros.model.sidewall.moduli import checked_frequencies, sidewall_moduli
from tyre_wave_ros.model.sidewall.roots import plain_roots
from tyre_wave_ros.model.sidewall.state_space import state_space_solution
from tyre_wave_ros.model.sidewall.wave_solution import wave_stiffness
from tyre_wave_ros.model.wave_equation import solve_wavenumbers

__all__ = ['block_stiffness_reference', 'landed_exact', 'mul3_reference', 'stiffness_lengths_reference']


def mul3_reference(a: ComplexArray, b: ComplexArray) -> ComplexArray:
    """Product of 3x3 blocks ``a`` (k, 3, ...) and ``b`` (3, m, ...) laid out entry-first, shape (k, m, ...).

    ``a0 b0 + a1 b1 + a2 b2`` summed left to right, one output row at a time into preallocated
    buffers (an (...) entry times a (m, ...) row of ``b``: cheaper for numpy than the one-call
    broadcast ``a[:, 0, None] * b[0]``).  Same numbers.
    """
    out = np.empty((a.shape[0], b.shape[1]) + a.shape[2:], dtype=np.result_type(a, b))
    tmp = np.empty(b.shape[1:], dtype=out.dtype)
    b0, b1, b2 = b[0], b[1], b[2]
    for i in range(a.shape[0]):
        o = out[i]
        np.multiply(a[i, 0], b0, out=o)
        np.multiply(a[i, 1], b1, out=tmp)
        o += tmp
        np.multiply(a[i, 2], b2, out=tmp)
        o += tmp
    return out


def _adjugate_reference(mat: ComplexArray) -> tuple[ComplexArray, ComplexArray]:
    """Adjugate and determinant of 3x3 blocks (as landed)."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = mat
    adj = np.empty_like(mat)
    np.subtract(m11 * m22, m12 * m21, out=adj[0, 0])
    np.subtract(m12 * m20, m10 * m22, out=adj[1, 0])
    np.subtract(m10 * m21, m11 * m20, out=adj[2, 0])
    np.subtract(m02 * m21, m01 * m22, out=adj[0, 1])
    np.subtract(m00 * m22, m02 * m20, out=adj[1, 1])
    np.subtract(m01 * m20, m00 * m21, out=adj[2, 1])
    np.subtract(m01 * m12, m02 * m11, out=adj[0, 2])
    np.subtract(m02 * m10, m00 * m12, out=adj[1, 2])
    np.subtract(m00 * m11, m01 * m10, out=adj[2, 2])
    det = m00 * adj[0, 0] + m01 * adj[1, 0] + m02 * adj[2, 0]
    return adj, det


def _mag(x: ComplexArray) -> FloatArray:
    return np.abs(x.real) + np.abs(x.imag)


def _rowmax3(x: FloatArray) -> FloatArray:
    out: FloatArray = np.maximum(x[0], x[1])
    np.maximum(out, x[2], out=out)
    return out


_PROBE_TOP = (1.0, -1.0, 1.0)
_PROBE_BOTTOM = (-1.0, -1.0, 1.0)


def block_stiffness_reference(blocks: WaveBlocks,
                              length_m: float) -> tuple[ComplexArray, ComplexArray, FloatArray, BoolArray]:
    """Solve Eq. (23) by blocks for the arc length ``length_m`` (m) at the ``n`` frequencies of ``blocks``.

    Returns ``k_in``, ``k_tr`` of shape (2, 2, n) (force row, input column, frequency; (1, 1, n) for
    blocks built with ``vertical_only``), the
    reciprocal condition estimate (n,) of :func:`solve_guarded` (same row scaling, same probe) and a
    mask (n,) of the results certified accurate: finite, ``cond_p <= BLOCK_COND_LIMIT`` and estimate
    ``>= BLOCK_RCOND_LIMIT``.  Uncertified entries must be recomputed by the guarded solve.
    """
    b = blocks
    with np.errstate(all='ignore'):
        alpha = b.mik * length_m
        np.exp(alpha, out=alpha)                                               # Eq. (4), (3, n)
        n = alpha.shape[1]
        rd = np.empty((3, 3, n), dtype=complex)                                # R D = [rh_a; 1; A_p] alpha
        np.multiply(b.rh_a, alpha, out=rd[0])
        rd[1] = alpha
        np.multiply(b.amp, alpha, out=rd[2])
        # Row scales of solve_guarded (largest |Re| + |Im| per row of the 6x6 matrix), for the probe:
        # Q D = [alpha; -A_p alpha; rb_b alpha] and R D share their w and u rows' moduli.
        rd_max = _rowmax3(np.moveaxis(_mag(rd), 1, 0))                         # (3, n) over the roots
        sc = np.maximum(b.p_rowmax[1], rd_max[2])                              # u rows (top and bottom)
        sw0 = np.maximum(1.0, rd_max[1])                                       # w rows (top and bottom)
        s_top2 = np.maximum(b.p_rowmax[2], _rowmax3(_mag(b.qb * alpha)))       # belt rotation row
        s_bot0 = np.maximum(b.s_rowmax[0], rd_max[0])                          # hub rotation row
        wd = b.w * alpha                                                       # P^-1 Q D
        t = mul3_reference(rd, wd)                                             # Schur complement S - R D P^-1 Q D,
        np.subtract(b.rh_b, t[0], out=t[0])                                    # S = [rh_b; 1; -A_p]
        np.subtract(1.0, t[1], out=t[1])
        np.negative(t[2], out=t[2])
        t[2] -= b.amp
        nc = b.y0.shape[1]                                                     # 2 (y, z) or 1 (y only)
        y = np.empty((3, nc + 1, n), dtype=complex)                            # P^-1 (top right-hand sides)
        y[:, 0:nc] = b.y0
        yp = y[:, nc]
        np.multiply(b.p_inv[:, 0], sw0 * _PROBE_TOP[0], out=yp)
        yp += b.p_inv[:, 1] * (sc * _PROBE_TOP[1])
        yp += b.p_inv[:, 2] * (s_top2 * _PROBE_TOP[2])
        c = mul3_reference(rd, y)                          # minus the bottom right-hand sides: -(0 - R D y) = R D y
        cp = c[:, nc]
        cp[0] -= s_bot0 * _PROBE_BOTTOM[0]
        cp[1] -= sw0 * _PROBE_BOTTOM[1]
        cp[2] -= sc * _PROBE_BOTTOM[2]
        t_adj, t_det = _adjugate_reference(t)
        x_b = mul3_reference(t_adj, c)                                                  # b-wave amplitudes
        x_b *= -1.0 / t_det                                                    # (the minus sign of c)
        x_a = mul3_reference(wd, x_b)
        np.subtract(y, x_a, out=x_a)                                           # a-wave amplitudes
        inv_norm = _mag(x_a[:, nc])
        inv_norm += _mag(x_b[:, nc])
        rcond = 1.0 / (inv_norm[0] + inv_norm[1] + inv_norm[2])
        x_a2, x_b2 = x_a[:, 0:nc], x_b[:, 0:nc]
        k_in = mul3_reference(b.h_in * alpha, x_b2)                                     # Eqs. (33)-(34)
        k_in += b.k0_in
        k_tr = mul3_reference(b.g_tr_a * alpha, x_a2)
        k_tr += mul3_reference(b.g_tr_b, x_b2)
        rcond[~np.isfinite(rcond)] = 0.0
        ok = ((rcond >= BLOCK_RCOND_LIMIT) & (b.cond_p <= BLOCK_COND_LIMIT)
              & np.isfinite(k_in).all(axis=(0, 1)) & np.isfinite(k_tr).all(axis=(0, 1)))
    return k_in, k_tr, rcond, ok


def stiffness_lengths_reference(sw: SidewallParameters, frequency_hz: ArrayLike, lengths_m: ArrayLike,
                       wavenumbers: ArrayLike | None, ratio_wavenumbers: ArrayLike | None,
                       free_wavenumbers: ArrayLike | None, block_chunk: int, lapack_chunk: int,
                       free_rows: ArrayLike | None = None,
                       vertical_only: bool = False) -> tuple[ComplexArray, ComplexArray]:
    f, omega = checked_frequencies(np.atleast_1d(np.asarray(frequency_hz, dtype=float)).reshape(-1))
    lengths = np.atleast_1d(np.asarray(lengths_m, dtype=float)).reshape(-1)
    if lengths.size == 0 or not np.all(np.isfinite(lengths) & (lengths > 0)):
        raise ValueError(f'lengths_m must be finite arc lengths > 0 m, got {lengths!r}')
    m = sidewall_moduli(sw)
    n = f.size
    if wavenumbers is None:
        plain_rows = np.ones(n, dtype=bool)
    elif free_rows is None:
        plain_rows = np.zeros(n, dtype=bool)
    else:
        plain_rows = np.asarray(free_rows, dtype=bool).reshape(-1)
        if plain_rows.shape != (n,):
            raise ValueError(f'free_rows must have shape (n_freq,) = ({n},), got {plain_rows.shape}')
    dyn = ~plain_rows | (f > 0.0)                 # plain problems at 0 Hz: state space only
    all_dyn = bool(dyn.all())
    idx = np.flatnonzero(dyn)
    om_dyn = omega if all_dyn else omega[idx]
    # Roots laid out (3, n) (one contiguous row per root, as the blocks use them).  The plain problem
    # without roots from the caller computes them chunk by chunk with the blocks (kt = None).
    plain_only = wavenumbers is None and free_wavenumbers is None
    kt_full = np.zeros((3, 0 if plain_only else n), dtype=complex)
    krt_full = None
    sub = ~plain_rows
    if sub.any():
        kw = np.asarray(wavenumbers, dtype=complex)
        if kw.shape != (n, 3):
            raise ValueError(f'wavenumbers must have shape (n_freq, 3) = ({n}, 3), got {kw.shape}')
        kt_full[:, sub] = kw[sub].T
        if ratio_wavenumbers is not None:
            krw = np.asarray(ratio_wavenumbers, dtype=complex)
            if krw.shape != kw.shape:
                raise ValueError(f'ratio_wavenumbers must have shape {kw.shape}, got {krw.shape}')
            krt_full = kt_full.copy()
            krt_full[:, sub] = krw[sub].T
    free = plain_rows & dyn
    if not plain_only and free.any():
        if free_wavenumbers is None:
            all_free = bool(free.all())
            om_free = omega if all_free else omega[free]
            kt_free = np.empty((3, om_free.size), dtype=complex)
            for start in range(0, om_free.size, block_chunk):              # in chunks: cache-sized temporaries
                sl = slice(start, start + block_chunk)
                kt_free[:, sl] = plain_roots(m, om_free[sl])
            if all_free:
                kt_full = kt_free
            else:
                kt_full[:, free] = kt_free
        else:
            kf = np.asarray(free_wavenumbers, dtype=complex)
            if kf.shape != (n, 3):
                raise ValueError(f'free_wavenumbers must have shape (n_freq, 3) = ({n}, 3), got {kf.shape}')
            kt_full[:, free] = kf[free].T
        if krt_full is not None:
            krt_full[:, free] = kt_full[:, free]
    kt = None if plain_only else (kt_full if all_dyn else np.ascontiguousarray(kt_full[:, dyn]))
    krt = None if krt_full is None else (krt_full if all_dyn else np.ascontiguousarray(krt_full[:, dyn]))
    n_len, nd = lengths.size, idx.size
    # Block solves on the dynamic frequencies (compact arrays), then scattered into the full grid.
    new = functools.partial(np.full, fill_value=np.nan + 0j) if vertical_only else np.empty
    kd_in = new((n_len, nd, 2, 2), dtype=complex)
    kd_tr = new((n_len, nd, 2, 2), dtype=complex)
    nr = 1 if vertical_only else 2
    ok = np.zeros((n_len, nd), dtype=bool)
    for start in range(0, nd, block_chunk):                       # chunks: the temporaries stay in cache
        sl = slice(start, start + block_chunk)
        kt_c = plain_roots(m, om_dyn[sl]) if kt is None else kt[:, sl]      # kt is None: plain_only
        blocks = wave_blocks_t(m, om_dyn[sl], kt_c, None if krt is None else krt[:, sl], vertical_only)
        for li, length in enumerate(lengths):
            ki, kt_, _, ok[li, sl] = block_stiffness_reference(blocks, float(length))
            kd_in[li, sl, :nr, :nr] = ki.transpose(2, 0, 1)
            kd_tr[li, sl, :nr, :nr] = kt_.transpose(2, 0, 1)
    if nd == n:
        k_in, k_tr = kd_in, kd_tr
    else:
        k_in = new((n_len, n, 2, 2), dtype=complex)
        k_tr = new((n_len, n, 2, 2), dtype=complex)
        k_in[:, idx], k_tr[:, idx] = kd_in, kd_tr
    if nd == n and ok.all():
        return k_in, k_tr
    # Not certified: the guarded LAPACK solve (wave_solution), all lengths in one batch (rows carry
    # their own arc length); it raises, warns (substituted roots) or flags the state-space fallback.
    li_bad, pos_bad = np.nonzero(~ok)
    fallback = np.broadcast_to(~dyn, (n_len, n)).copy()
    for plain_group in (True, False):
        sel = plain_rows[idx[pos_bad]] == plain_group
        li_g, pos_g = li_bad[sel], pos_bad[sel]
        for start in range(0, li_g.size, lapack_chunk):
            rows = slice(start, start + lapack_chunk)
            li, pos = li_g[rows], pos_g[rows]
            c = idx[pos]
            if plain_group:
                # Plain roots of solve_wavenumbers: these rows are ill-conditioned and amplify the
                # rounding of the roots, so they get exactly the roots of the reference solver.
                mc = m.at(omega[c])                                          # the damping law at these rows
                k_bad = solve_wavenumbers(mc.radius_m, mc.shear, mc.tension, mc.pressure_radius, mc.axial,
                                          mc.bending, mc.mass_per_area, mc.rotational_inertia, omega[c])
                kr_bad = None if krt is None else k_bad                     # plain rows: ratios at the roots
            else:
                assert kt is not None                                       # rows with substituted roots
                k_bad = kt[:, pos].T
                kr_bad = None if krt is None else krt[:, pos].T
            # plain roots: numerically singular frequencies go to the state space instead of raising
            ki, kt_, rcond = wave_stiffness(m, f[c], omega[c], k_bad, warn=not plain_group, k_ratio=kr_bad,
                                             fallback=plain_group, lengths_m=lengths[li])
            k_in[li, c], k_tr[li, c] = ki, kt_
            if plain_group:
                fallback[li[rcond < WARN_RCOND], c[rcond < WARN_RCOND]] = True
    # 0 Hz (degenerate wave basis) and ill-conditioned or numerically singular frequencies (far
    # below 0.1 Hz, where k_2 l_s -> 0; the reciprocal condition number falls as f): the
    # state-space solution of the same ODEs, exact and well conditioned.
    for row in np.flatnonzero(fallback.any(axis=1)):
        m_l = sidewall_moduli(sw, lengths[row])
        cols = fallback[row]
        st = state_space_solution(m_l, f[cols], omega[cols])
        k_in[row, cols] = st.input_n_per_m2
        k_tr[row, cols] = st.transfer_n_per_m2
    return k_in, k_tr


@contextlib.contextmanager
def landed_exact() -> Iterator[None]:
    """Run the block with the landed side-wall block path (module docstring); restores the live one after."""
    live_mul3, live_lengths = blocks_module._mul3, stiffness_module._stiffness_lengths
    blocks_module._mul3 = mul3_reference
    stiffness_module._stiffness_lengths = stiffness_lengths_reference
    try:
        yield
    finally:
        blocks_module._mul3, stiffness_module._stiffness_lengths = live_mul3, live_lengths
