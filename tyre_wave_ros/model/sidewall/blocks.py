"""The side-wall boundary problem by 3x3 block (Schur complement) solves, shared by several arc lengths.

With the unknowns ordered (1a, 2a, 3a | 1b, 2b, 3b) and D = diag(alpha_p), the boundary matrix of
Eq. (23) is  [[P, Q D], [R D, S]]: the rows at s = 0 (w, u, rotation) see the a waves with
weight 1 and the b waves with alpha; the rows at s = l_s (rotation, w, u) the reverse.  P, Q, R, S
depend on the roots and the moduli only, not on the arc length, so the width-fluctuation average
(Section 3.3) shares them across its nine lengths; only D changes.  Block elimination with the
closed-form 3x3 inverse of P gives the Schur complement T = S - R D P^-1 Q D, solved by its
closed-form inverse.  Arrays are laid out (row, column, ..., n_freq), so each entry is one
contiguous vector and every operation is a plain vectorised product.  The rows of P, Q, R, S are
1, +-A_p and a rotation row (Eqs. 16-22), so only A_p and the rotation rows are stored and the
products by the ones are skipped.  The plain roots of Eq. (2) come from :func:`.roots.plain_roots` in the
same layout, chunk by chunk with the blocks; plain-root frequencies the guard does not certify are
solved by the guarded LAPACK path with the roots of :func:`.wave_equation.solve_wavenumbers` (exactly
those roots, as these ill-conditioned rows amplify any rounding of the roots).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ..array_types import BoolArray, ComplexArray, FloatArray
from .moduli import SidewallModuli, as_complex, end_transforms, rotation_row

__all__ = [
    'BLOCK_CHUNK_FREQUENCIES',
    'BLOCK_COND_LIMIT',
    'BLOCK_RCOND_LIMIT',
    'WaveBlocks',
    'block_stiffness',
    'tile_blocks',
    'wave_blocks',
    'wave_blocks_t',
]

#: 1-norm condition number of the belt-end block P (Eq. 23, rows 16-18) above which block elimination
#: is not trusted and the frequency goes through the guarded LAPACK solve (:func:`.wave_solution.solve_guarded`).
BLOCK_COND_LIMIT = 1e4
#: Estimated reciprocal condition number of the whole 6x6 problem (the estimate of
#: :func:`.wave_solution.solve_guarded`, to a factor sqrt(2)) below which the guarded LAPACK solve is used
#: instead, so that every warning, error and state-space fallback is decided by that solve alone.
BLOCK_RCOND_LIMIT = 1e-6
#: Largest number of frequencies evaluated in one vectorised pass of the block solver.
BLOCK_CHUNK_FREQUENCIES = 1024


#: Up to this many columns (frequencies times arc lengths) :func:`_mul3` multiplies whole blocks in one
#: broadcast call per term; above it, row by row into buffers (fewer temporaries).  Same numbers.
_SMALL_COLUMNS = 256


def _mul3(a: ComplexArray, b: ComplexArray) -> ComplexArray:
    """Product of 3x3 blocks ``a`` (k, 3, ...) and ``b`` (3, m, ...) laid out entry-first, shape (k, m, ...).

    ``a0 b0 + a1 b1 + a2 b2`` summed left to right: for many columns one output row at a time into
    preallocated buffers (an (...) entry times a (m, ...) row of ``b``: cheaper for numpy than the
    one-call broadcast ``a[:, 0, None] * b[0]``), for few columns (:data:`_SMALL_COLUMNS`) that
    broadcast (fewer Python-level calls).  Same numbers.
    """
    if a.shape[-1] <= _SMALL_COLUMNS:         # few frequencies: whole-block products, fewer calls, same sums
        small: ComplexArray = a[:, 0, None] * b[0]
        small += a[:, 1, None] * b[1]
        small += a[:, 2, None] * b[2]
        return small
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


def _adjugate(mat: ComplexArray) -> tuple[ComplexArray, ComplexArray]:
    """Adjugate ``adj`` (3, 3, ...) and determinant of 3x3 blocks ``mat`` (3, 3, ...): ``mat^-1 = adj / det``."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = mat
    adj = np.empty_like(mat)
    np.subtract(m11 * m22, m12 * m21, out=adj[0, 0])                          # cofactor (i, j) goes to (j, i)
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
    """``|Re x| + |Im x|``, entry by entry (the modulus the guards scale by)."""
    return np.abs(x.real) + np.abs(x.imag)


def _rowmax3(x: FloatArray) -> FloatArray:
    """Largest of the three entries along axis 0 of ``x`` (3, ...)."""
    out: FloatArray = np.maximum(x[0], x[1])
    np.maximum(out, x[2], out=out)
    return out


@dataclass(frozen=True)
class WaveBlocks:
    """Length-independent parts of the wave solution at ``n`` frequencies (see the section comment).

    ``mik`` (3, n) ``-i k_p``; ``amp`` (3, n) ``A_p``; ``rh_a``, ``rh_b`` (3, n) the hub rotation rows of
    R and S and ``qb`` (3, n) the belt rotation row of Q (the other rows of P, Q, R, S are 1 and
    ``+-A_p``); ``p_inv = P^-1``, ``w = P^-1 Q`` (3, 3, n) and ``y0 = P^-1 b`` for the right-hand sides
    of Eq. (13); ``g_tr_a``, ``g_tr_b`` (k, 3, n) the hub-force rows of Eqs. (33)-(34) for the a and b
    waves; at the belt, with ``x_a = y0 - W D x_b`` substituted, ``K_in = k0_in + h_in D x_b``
    (``k0_in = G_a y0``, ``h_in = G_b - G_a W``); ``p_rowmax``, ``s_rowmax`` (3, n) the largest
    ``|Re| + |Im|`` per row of P and S; ``cond_p`` (n,) the 1-norm condition number of the
    row-equilibrated P.
    """

    mik: ComplexArray
    amp: ComplexArray
    rh_a: ComplexArray
    rh_b: ComplexArray
    qb: ComplexArray
    p_inv: ComplexArray
    w: ComplexArray
    y0: ComplexArray
    k0_in: ComplexArray
    h_in: ComplexArray
    g_tr_a: ComplexArray
    g_tr_b: ComplexArray
    p_rowmax: FloatArray
    s_rowmax: FloatArray
    cond_p: FloatArray


def wave_blocks(m: SidewallModuli, omega: FloatArray, k: ComplexArray,
                k_ratio: ComplexArray | None = None, vertical_only: bool = False) -> WaveBlocks:
    """Build the blocks of Eq. (23) and the end-force rows once per frequency (entries as :func:`wave_matrices`).

    ``k`` (and ``k_ratio``) ``(n, 3)``.  ``vertical_only``: only the vertical input (right-hand side y)
    and the vertical end forces (``F_y1``, ``F_y2``) are prepared, so :func:`block_stiffness` returns
    1x1 matrices.
    """
    return wave_blocks_t(m, omega, np.ascontiguousarray(k.T),
                         None if k_ratio is None else np.ascontiguousarray(k_ratio.T), vertical_only)


def wave_blocks_t(m: SidewallModuli, omega: FloatArray, kt: ComplexArray, krt: ComplexArray | None,
                  vertical_only: bool) -> WaveBlocks:
    """:func:`wave_blocks` with the roots laid out ``(3, n)`` (contiguous rows)."""
    m = m.at(omega)                          # the damping law at omega: (n,) moduli broadcast on the (3, n) layout
    a = m.radius_m
    # Constants of Eq. (2) as in normalised_constants, and the ratios of amplitude_ratio_u_w and
    # bending_slope_ratio, in the (3, n) layout of the blocks.
    aw2 = a * omega
    aw2 *= aw2
    bend = as_complex(m.bending)
    zl2 = aw2 * (m.mass_per_area / as_complex(m.axial))
    r_bar = a ** 2 * m.shear / bend
    rzs = r_bar - aw2 * (m.rotational_inertia / bend)                          # R - z_s^2
    z = kt * a if krt is None else krt * a
    zz = z * z
    n = kt.shape[1]
    with np.errstate(all='ignore'):        # den = 0 (z = z_L): amp is not finite, the block guard rejects it
        amp = z * -1j
        amp /= zz - zl2                                                        # Eq. (9), (3, n)
        zz += rzs
        e = np.divide(1.0 + r_bar, zz, out=zz)                                 # Eq. (11)
    mik = kt * -1j                                                             # -i k (a waves)
    beta_a = e * mik                                                           # beta = E dw/ds, Eq. (11)
    dbeta = beta_a * mik
    beta_b = -beta_a
    rb_a = rotation_row(m.belt_end_condition, m.belt_end_rotational_stiffness, m.bending, beta_a, dbeta, 'belt')
    rb_b = rotation_row(m.belt_end_condition, m.belt_end_rotational_stiffness, m.bending, beta_b, dbeta, 'belt')
    rh_a = rotation_row(m.hub_end_condition, m.hub_end_rotational_stiffness, m.bending, beta_a, dbeta, 'hub')
    rh_b = rotation_row(m.hub_end_condition, m.hub_end_rotational_stiffness, m.bending, beta_b, dbeta, 'hub')
    # P = [1; A_p; rb_a] (Eqs. 16-18, a waves at s = 0), Q = [1; -A_p; rb_b] (b waves at s = 0, times alpha),
    # R = [rh_a; 1; A_p] (Eqs. 19-22, a waves at l_s, times alpha), S = [rh_b; 1; -A_p] (b waves at l_s).
    mag_amp = _mag(amp)
    mag_rb = _mag(rb_a)
    amp_max = _rowmax3(mag_amp)
    rb_max = _rowmax3(mag_rb)
    p_rowmax = np.empty((3, n))
    p_rowmax[0] = 1.0
    p_rowmax[1] = amp_max
    p_rowmax[2] = rb_max
    s_rowmax = np.empty((3, n))
    s_rowmax[0] = _rowmax3(_mag(rh_b))
    s_rowmax[1] = 1.0
    s_rowmax[2] = amp_max
    phi1, phi2 = end_transforms(m)
    nc = 1 if vertical_only else 2
    with np.errstate(all='ignore'):        # a singular P is not certified (cond_p = inf): the guarded solve
        # P^-1 = adj(P) / det(P); P's first row is all ones (cofactors as in _adjugate, without those products)
        (a0, a1, a2), (r0, r1, r2) = amp, rb_a
        p_inv = np.empty((3, 3, n), dtype=complex)
        for i, (x1, y2, x2, y1) in enumerate(((a1, r2, a2, r1), (a2, r0, a0, r2), (a0, r1, a1, r0))):
            np.subtract(x1 * y2, x2 * y1, out=p_inv[i, 0])
        for i, (j1, j2) in enumerate(((1, 2), (2, 0), (0, 1))):
            np.subtract(rb_a[j1], rb_a[j2], out=p_inv[i, 1])
            np.subtract(amp[j2], amp[j1], out=p_inv[i, 2])
        det = p_inv[0, 0] + p_inv[1, 0]
        det += p_inv[2, 0]
        p_inv *= 1.0 / det
        # W = P^-1 Q, Q = [1; -A_p; rb_b] (as _mul3, without the products by the ones of row 0)
        w = p_inv[:, 1, None] * amp
        np.subtract(p_inv[:, 0, None], w, out=w)
        w += p_inv[:, 2, None] * rb_b
        # y0 = P^-1 b, b = (Phi_1 rows (w, u) at s = 0; 0), Eq. (13): real factors, so on float views
        y0 = np.empty((3, nc, n), dtype=complex)
        pv0, pv1 = p_inv[:, 0].view(float), p_inv[:, 1].view(float)
        tv = np.empty_like(pv0)
        for j in range(nc):
            yv = y0[:, j].view(float)
            np.multiply(pv0, phi1[0, j], out=yv)
            np.multiply(pv1, phi1[1, j], out=tv)
            yv += tv
        # Condition of the row-equilibrated block diag(1/p_rowmax) P (rows scaled as in solve_guarded):
        # column i of its inverse is p_rowmax_i P^-1[:, i].
        col = mag_amp / amp_max
        col += 1.0
        col += mag_rb / rb_max
        norm_p = _rowmax3(col)
        mag_inv = _mag(p_inv)
        inv_cols = mag_inv[0] + mag_inv[1]
        inv_cols += mag_inv[2]
        inv_cols *= p_rowmax
        cond_p = _rowmax3(inv_cols)
        cond_p *= norm_p
        cond_p[~np.isfinite(cond_p)] = np.inf
        # Forces per width, Eqs. (28)-(29) (corrected signs, module docstring):
        #   a waves F = (S (1 - E_p) + N_s) (-i k) - (N_s / a_s) A_p,  N = A_s (-i k A_p + 1 / a_s);
        #   b waves (-F, N) (K_pb: D and A_p both change sign).
        f_a = e * -m.shear
        f_a += m.shear + m.tension
        f_a *= mik
        f_a -= amp * (m.tension / a)
        n_a = mik * amp
        n_a += 1.0 / a
        n_a *= m.axial
        # End-force rows, Eqs. (14)-(15), (33)-(34): (F_y1, F_z1) = -Phi_1 (F, N), (F_y2, F_z2) = Phi_2 (F, N).
        # Real factors: products on float views.
        ends = np.concatenate([-phi1[:nc], phi2[:nc]])                          # rows in, then transfer
        g = np.empty((2, 2 * nc, 3, n), dtype=complex)                         # (a/b, row, root, n)
        gv, nv, fv = g.view(float), n_a.view(float), f_a.view(float)
        fa_i = np.empty_like(fv)
        for i in range(2 * nc):
            np.multiply(nv, ends[i, 1], out=gv[0, i])
            np.multiply(fv, ends[i, 0], out=fa_i)
            np.subtract(gv[0, i], fa_i, out=gv[1, i])
            gv[0, i] += fa_i
        g_in_a = g[0, :nc]
        k0_in = _mul3(g_in_a, y0)
        h_in = _mul3(g_in_a, w)                                                # h_in = G_b - G_a W
        np.subtract(g[1, :nc], h_in, out=h_in)
    return WaveBlocks(mik, amp, rh_a, rh_b, rb_b, p_inv, w, y0, k0_in, h_in,
                      g[0, nc:], g[1, nc:], p_rowmax, s_rowmax, cond_p)


#: The +-1 probe of :func:`solve_guarded` in the block order: rows (w, u, rotation) at s = 0, then at l_s.
_PROBE_TOP = (1.0, -1.0, 1.0)
_PROBE_BOTTOM = (-1.0, -1.0, 1.0)


def tile_blocks(blocks: WaveBlocks, copies: int) -> WaveBlocks:
    """Return ``blocks`` with every array repeated ``copies`` times along its frequency (last) axis.

    Column ``j n + i`` is frequency ``i`` of ``blocks``: with the arc lengths repeated the same way
    (``np.repeat(lengths, n)``), one :func:`block_stiffness` call solves several lengths at once.
    """
    if copies == 1:
        return blocks
    return WaveBlocks(*(np.concatenate([getattr(blocks, fl.name)] * copies, axis=-1) for fl in fields(WaveBlocks)))


def block_stiffness(blocks: WaveBlocks,
                    length_m: float | FloatArray) -> tuple[ComplexArray, ComplexArray, FloatArray, BoolArray]:
    """Solve Eq. (23) by blocks for the arc length ``length_m`` (m) at the ``n`` frequencies of ``blocks``.

    ``length_m`` is one length or one per column ``(n,)`` (see :func:`tile_blocks`).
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
        rd_max = _rowmax3(_mag(rd).transpose(1, 0, 2))                         # (3, n) over the roots
        sc = np.maximum(b.p_rowmax[1], rd_max[2])                              # u rows (top and bottom)
        sw0 = np.maximum(1.0, rd_max[1])                                       # w rows (top and bottom)
        s_top2 = np.maximum(b.p_rowmax[2], _rowmax3(_mag(b.qb * alpha)))       # belt rotation row
        s_bot0 = np.maximum(b.s_rowmax[0], rd_max[0])                          # hub rotation row
        wd = b.w * alpha                                                       # P^-1 Q D
        t = _mul3(rd, wd)                                                      # Schur complement S - R D P^-1 Q D,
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
        c = _mul3(rd, y)                          # minus the bottom right-hand sides: -(0 - R D y) = R D y
        cp = c[:, nc]
        cp[0] -= s_bot0 * _PROBE_BOTTOM[0]
        cp[1] -= sw0 * _PROBE_BOTTOM[1]
        cp[2] -= sc * _PROBE_BOTTOM[2]
        t_adj, t_det = _adjugate(t)
        x_b = _mul3(t_adj, c)                                                  # b-wave amplitudes
        x_b *= -1.0 / t_det                                                    # (the minus sign of c)
        x_a = _mul3(wd, x_b)
        np.subtract(y, x_a, out=x_a)                                           # a-wave amplitudes
        inv_norm = _mag(x_a[:, nc])
        inv_norm += _mag(x_b[:, nc])
        rcond = 1.0 / (inv_norm[0] + inv_norm[1] + inv_norm[2])
        x_a2, x_b2 = x_a[:, 0:nc], x_b[:, 0:nc]
        k_in = _mul3(b.h_in * alpha, x_b2)                                     # Eqs. (33)-(34)
        k_in += b.k0_in
        k_tr = _mul3(b.g_tr_a * alpha, x_a2)
        k_tr += _mul3(b.g_tr_b, x_b2)
        rcond[~np.isfinite(rcond)] = 0.0
        ok = ((rcond >= BLOCK_RCOND_LIMIT) & (b.cond_p <= BLOCK_COND_LIMIT)
              & np.isfinite(k_in).all(axis=(0, 1)) & np.isfinite(k_tr).all(axis=(0, 1)))
    return k_in, k_tr, rcond, ok
