"""The side-wall stiffness entry points: which solution path answers each frequency.

:func:`sidewall_stiffness_matrices` (one arc length) and
:func:`sidewall_stiffness_lengths` (several, for the width-fluctuation average)
solve the boundary problem of Eq. (23) by blocks (:mod:`.blocks`) where that is
certified, by the guarded LAPACK solve (:mod:`.wave_solution`) elsewhere, and
take 0 Hz and ill-conditioned plain problems from the state-space solution
(:mod:`.state_space`).
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import ArrayLike

from ..array_types import ComplexArray
from ..parameters import SidewallParameters
from ..wave_equation import solve_wavenumbers
from .blocks import BLOCK_CHUNK_FREQUENCIES, block_stiffness, tile_blocks, wave_blocks_t
from .errors import WARN_RCOND
from .moduli import SidewallStiffness, checked_frequencies, sidewall_moduli
from .roots import plain_roots
from .state_space import state_space_solution
from .wave_solution import wave_stiffness

__all__ = [
    'CHUNK_FREQUENCIES',
    'sidewall_stiffness_lengths',
    'sidewall_stiffness_matrices',
    'sidewall_stiffness_matrices_unchunked',
]


def sidewall_stiffness_matrices(sw: SidewallParameters, frequency_hz: ArrayLike,
                                wavenumbers: ArrayLike | None = None, length_m: float | None = None,
                                ratio_wavenumbers: ArrayLike | None = None,
                                free_wavenumbers: ArrayLike | None = None) -> SidewallStiffness:
    """Return the side-wall input and transfer dynamic stiffness matrices (Section 2.5).

    Parameters
    ----------
    sw:
        The side-wall.
    frequency_hz:
        Frequencies, Hz, shape ``(n_freq,)``, each finite and >= 0.
    wavenumbers:
        Optional ``(n_freq, 3)`` roots towards ``+s`` (1/m) replacing those of
        Eq. (2), e.g. the belt-wavenumber modified roots of Section 3.3.  The
        ratios ``A_p``, ``E_p`` are evaluated at ``ratio_wavenumbers`` if given,
        else at ``wavenumbers``.
    length_m:
        Optional arc length used in the boundary problem instead of ``sw.length_m``.
    ratio_wavenumbers:
        Optional ``(n_freq, 3)`` roots at which the displacement ratios ``A_p`` (Eq. 9) and
        ``E_p`` (Eq. 11) are evaluated (only with ``wavenumbers``), e.g. the free roots.
    free_wavenumbers:
        Optional ``(n_freq, 3)`` roots of Eq. (2) of ``sw`` at ``frequency_hz``, as returned by
        :func:`sidewall_wavenumbers`, when the caller has them already (they are not recomputed);
        ignored with ``wavenumbers``.

    Returns
    -------
    SidewallStiffness
        ``input_n_per_m2`` and ``transfer_n_per_m2`` of shape ``(n_freq, 2, 2)``, N/m^2.

    Raises
    ------
    SidewallSingularError
        The 6x6 boundary problem (Eq. 23) is singular at some frequency.

    Notes
    -----
    Without substituted wavenumbers, 0 Hz (where the wave basis is degenerate)
    and any frequency whose boundary matrix has a reciprocal condition number
    below :data:`WARN_RCOND` (in practice only far below 0.1 Hz) are taken
    from :func:`state_space_stiffness_matrices`, exact there.  With substituted
    wavenumbers the guard warns or raises instead.  The solution method is that
    of :func:`sidewall_stiffness_lengths`.
    """
    lengths = np.array([sw.length_m if length_m is None else float(length_m)])
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float)).reshape(-1)
    k_in, k_tr = sidewall_stiffness_lengths(sw, f, lengths, wavenumbers, ratio_wavenumbers, free_wavenumbers)
    return SidewallStiffness(f, k_in[0], k_tr[0])


#: Largest number of frequencies evaluated in one vectorised pass of the guarded LAPACK solve.
CHUNK_FREQUENCIES = 1024


def sidewall_stiffness_lengths(sw: SidewallParameters, frequency_hz: ArrayLike, lengths_m: ArrayLike,
                               wavenumbers: ArrayLike | None = None, ratio_wavenumbers: ArrayLike | None = None,
                               free_wavenumbers: ArrayLike | None = None, free_rows: ArrayLike | None = None,
                               vertical_only: bool = False) -> tuple[ComplexArray, ComplexArray]:
    """Return the side-wall stiffness matrices for several arc lengths at once, each ``(n_len, n_freq, 2, 2)``.

    The same boundary problem as :func:`sidewall_stiffness_matrices` (which calls this with one
    length) for each arc length in ``lengths_m`` (m, shape ``(n_len,)``), with radius, moduli and
    roots those of ``sw``: the roots of Eq. (2) do not depend on the arc length of the boundary
    problem (only the phases ``alpha_p = exp(-i k_p l)`` of Eq. 4 do), so they are computed once
    (or taken from ``free_wavenumbers`` / ``wavenumbers``), and so are the length-independent
    blocks of Eq. (23); a short grid solves as many lengths in one block pass as fit in a chunk
    (:func:`.blocks.tile_blocks`), which gives the same numbers as one pass per length.

    Method: block elimination of Eq. (23) with closed-form 3x3 inverses (:mod:`.blocks`).  A result
    is used where it is certified: the belt-end block is well conditioned (1-norm condition
    <= :data:`.blocks.BLOCK_COND_LIMIT`), the estimated reciprocal condition number of the 6x6
    problem is >= :data:`.blocks.BLOCK_RCOND_LIMIT` and everything is finite.
    Every other frequency is solved by the guarded, row-equilibrated LAPACK solve, which then
    decides warnings, errors and (plain roots only) the state-space fallback on its own.

    Parameters
    ----------
    wavenumbers, ratio_wavenumbers, free_wavenumbers:
        As for :func:`sidewall_stiffness_matrices`.
    free_rows:
        Optional boolean mask ``(n_freq,)``, only with ``wavenumbers``: at these frequencies the
        plain problem is solved instead (the free roots, from ``free_wavenumbers`` or Eq. (2);
        0 Hz and ill-conditioned frequencies by the state-space solution), as with
        ``wavenumbers=None``; their rows of ``wavenumbers`` are not used.  One pass serves both,
        e.g. the belt-wavenumber model where ``k_x = 0``.
    vertical_only:
        Compute only the vertical entries ``[..., 0, 0]`` (what the belt foundation needs); the
        other entries are NaN.  The vertical entries are the same numbers as without it.

    Returns
    -------
    (input_n_per_m2, transfer_n_per_m2):
        Complex arrays ``(n_len, n_freq, 2, 2)``, N/m^2, layout as :class:`SidewallStiffness`.
    """
    return _stiffness_lengths(sw, frequency_hz, lengths_m, wavenumbers, ratio_wavenumbers, free_wavenumbers,
                              BLOCK_CHUNK_FREQUENCIES, CHUNK_FREQUENCIES, free_rows, vertical_only)


def sidewall_stiffness_matrices_unchunked(sw: SidewallParameters, frequency_hz: ArrayLike,
                                          wavenumbers: ArrayLike | None = None, length_m: float | None = None,
                                          ratio_wavenumbers: ArrayLike | None = None) -> SidewallStiffness:
    """:func:`sidewall_stiffness_matrices` in one vectorised pass, without chunks (the tests compare the two)."""
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float)).reshape(-1)
    lengths = np.array([sw.length_m if length_m is None else float(length_m)])
    chunk = max(1, f.size)
    k_in, k_tr = _stiffness_lengths(sw, f, lengths, wavenumbers, ratio_wavenumbers, None, chunk, chunk)
    return SidewallStiffness(f, k_in[0], k_tr[0])


def _stiffness_lengths(sw: SidewallParameters, frequency_hz: ArrayLike, lengths_m: ArrayLike,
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
        nc = kt_c.shape[1]
        # Several lengths per block solve (columns length-major) while they fit in one chunk: a
        # short grid pays the Python-level cost of one solve, not of one per length.  Same numbers.
        group = max(1, min(n_len, block_chunk // max(nc, 1)))
        for l0 in range(0, n_len, group):
            g = min(group, n_len - l0)
            tiled = tile_blocks(blocks, g)
            ki, kt_, _, ok_g = block_stiffness(tiled, np.repeat(lengths[l0:l0 + g], nc) if g > 1
                                               else float(lengths[l0]))
            ok[l0:l0 + g, sl] = ok_g.reshape(g, nc)
            kd_in[l0:l0 + g, sl, :nr, :nr] = ki.reshape(nr, nr, g, nc).transpose(2, 3, 0, 1)
            kd_tr[l0:l0 + g, sl, :nr, :nr] = kt_.reshape(nr, nr, g, nc).transpose(2, 3, 0, 1)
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
