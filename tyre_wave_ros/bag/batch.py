"""The hot path of ``tyre-wave validate``: a batch of displacement spectra decoded, predicted and serialized at once.

:meth:`BatchPredictor.predict` takes up to :data:`BATCH_MESSAGES`
serialized ``DisplacementSpectrum`` messages and, for every one that is
well formed and on the batch's frequency grid, returns its decoded spectrum,
its predicted ``total_n`` and its serialized predicted ``HubForceSpectrum``;
about thirty numpy calls per batch instead of as many per message.  It
computes exactly what the per-message path computes (the library's
:func:`~tyre_wave_ros.model.hubforce.hub_force_spectrum`, element by element
with the same operations in the same order, so the same bits; the tests
compare them), and it leaves every message it is not sure of to that path:

* a message the fast CDR layout (:mod:`.cdr`) does not read, whose arrays
  differ in length, or whose length or frame id length differs from the
  batch's first message;
* a frequency outside the model's range (a 0 Hz bin too: the per-message
  path handles it), or a value that is not finite;
* a fifth frequency grid in one batch (four are grouped, the last grid used first);
* a displacement within 1e-9 (relative) of the bound of :meth:`.Validator.predict`
  or beyond it (there the per-message path decides, with its exact test).

The serialized predictions are views of one buffer per frame-id length and
bin count (the template of :class:`~tyre_wave_ros.bag.cdr.SpectrumLayout`,
filled once): they stay valid until the next call of :meth:`predict`, so the
caller stores them before it asks for the next batch.
"""

from __future__ import annotations

import struct
from typing import Any, NamedTuple, cast

import numpy as np

from ..model.quantities import MAX_FREQUENCY_HZ, MIN_FREQUENCY_HZ
from ..ros.conversions import HUB_FORCE_FIELDS
from .cdr import SpectrumLayout
from .messages import Spectrum

__all__ = ['BATCH_MESSAGES', 'BatchPredictor', 'Measured', 'Predicted']

#: Displacement messages predicted together (3.4 MB of serialized 1024-bin predictions; larger batches were
#: slower end to end, their buffer no longer staying in the CPU caches between batches).
BATCH_MESSAGES = 32
#: Components of ``total_n`` in the order :func:`~tyre_wave_ros.model.hubforce.hub_force_spectrum` adds them.
_PARTS = ('contact_patch', 'free_belt', 'free_acoustic', 'forced_acoustic', 'circumferential')
#: Distinct frequency grids handled in one batch (the messages on further ones go the per-message way).
_GRIDS_PER_BATCH = 4
#: Messages multiplied and serialized together inside a batch (their 256 kB arrays of 1024 bins stay in the L2 cache).
_SUB = 16


class Predicted(NamedTuple):
    """One message of a batch: its spectrum, grid, predicted ``total_n`` (N), ``|total_n|**2`` and serialized data."""

    spectrum: Spectrum
    grid: Any
    total: np.ndarray
    energy: np.ndarray
    data: memoryview


class Measured(NamedTuple):
    """One measured ``HubForceSpectrum`` of a batch: ``energy`` is ``|total_n|**2`` per bin (N^2).

    ``spectrum.values`` is None: the comparison needs only the energy, so the
    complex ``total_n`` is not built (one copy of 16 kB a 1024-bin message less).
    """

    spectrum: Spectrum
    energy: np.ndarray


def _gather(blocks: list[np.ndarray], row: int) -> np.ndarray:
    """Return row ``row`` of each ``(k, n)`` block as one ``(m, n)`` array (one copy; faster than ``np.stack``)."""
    return np.concatenate([b[row] for b in blocks]).reshape(len(blocks), -1)


def _gather_complex(blocks: list[np.ndarray], re_row: int, im_row: int) -> np.ndarray:
    """Return ``block[re_row] + 1j * block[im_row]`` of each block as one ``(m, n)`` complex array."""
    out = np.empty((len(blocks), blocks[0].shape[1]), complex)
    flat = out.view(np.float64).reshape(-1)             # a view: out is contiguous
    np.concatenate([b[re_row] for b in blocks], out=flat[0::2])
    np.concatenate([b[im_row] for b in blocks], out=flat[1::2])
    return out


class _Arena:
    """``capacity`` serialized predictions of one frame-id length and bin count, back to back (8-aligned values)."""

    def __init__(self, layout: SpectrumLayout, frame_bytes: int, n: int, capacity: int) -> None:
        template, offsets = layout.template(frame_bytes, n)
        self.size = len(template)
        self.stride = -(-self.size // 8) * 8
        # CDR aligns the values to 8 bytes counted from byte 4 of a message: start each message at 4 mod 8.
        self.capacity = capacity
        #: The grid whose frequencies each slot holds, and whether its circumferential rows are zeros (the
        #: template's): a batch on the same grid, without the circumferential term, leaves those rows alone.
        self.slot_grid: list[Any] = [None] * capacity
        self.slot_circ_zero = [True] * capacity
        self.buffer = bytearray(4 + capacity * self.stride)
        for j in range(capacity):
            base = 4 + j * self.stride
            self.buffer[base:base + self.size] = template
        step = offsets[1] - offsets[0] if len(offsets) > 1 else 8 * n
        self.values = np.ndarray((capacity, len(offsets), n), '<f8', self.buffer, 4 + offsets[0],
                                 (self.stride, step, 8))
        self.view = memoryview(self.buffer)
        self.frame_bytes = frame_bytes

    def message(self, j: int) -> memoryview:
        base = 4 + j * self.stride
        return self.view[base:base + self.size]

    def header(self, j: int, sec: int, nanosec: int, name: bytes) -> None:
        base = 4 + j * self.stride
        struct.pack_into(f'<iII{len(name)}s', self.buffer, base + 4, sec, nanosec, len(name) + 1, name)


class BatchPredictor:
    """Decode, check, predict and serialize batches of ``DisplacementSpectrum`` (see the module docstring).

    Parameters
    ----------
    validator : Validator
        Gives the grid (and its cached transfer function) of a frequency grid.
    encoder : PredictionEncoder
        Its ``HubForceSpectrum`` layout serializes the predictions.
    layout : SpectrumLayout or None
        The bag's ``DisplacementSpectrum`` layout; None (another definition)
        leaves every message to the per-message path.
    """

    def __init__(self, validator: Any, encoder: Any, layout: SpectrumLayout | None) -> None:
        self.validator = validator
        self.encoder = encoder
        self.layout = layout
        at = layout.position if layout is not None and layout.supported else {}
        wanted = ('frequencies_hz', 'displacement_m.real', 'displacement_m.imag')
        self.enabled = (encoder.fast and len(at) == 3 and all(k in at for k in wanted))
        #: The rows of the three arrays in a decoded block (meaningful only when ``enabled``).
        self.rows: tuple[int, int, int] = cast('tuple[int, int, int]', tuple(at.get(k, -1) for k in wanted))
        out = encoder.layout.position if encoder.fast else {}
        self.out_rows = (out.get('frequencies_hz'), [out.get(f'{f}.real') for f, _ in HUB_FORCE_FIELDS],
                         [out.get(f'{f}.imag') for f, _ in HUB_FORCE_FIELDS])
        self._arenas: dict[tuple[int, int], _Arena] = {}
        #: The last grid compared by bytes and its frequencies' bytes (None: not all finite).
        self._known: tuple[Any, bytes | None] = (None, None)

    def _arena(self, frame_bytes: int, n: int, count: int) -> _Arena:
        """Return the buffer of ``count`` (or :data:`BATCH_MESSAGES`, if more) predictions of this shape."""
        key = (frame_bytes, n)
        arena = self._arenas.get(key)
        if arena is None or arena.capacity < count:
            if len(self._arenas) >= 4:
                self._arenas.clear()
            arena = _Arena(self.encoder.layout, frame_bytes, n, max(count, BATCH_MESSAGES))
            self._arenas[key] = arena
        return arena

    def predict(self, items: list[tuple[int, int, int, Any]]) -> dict[int, Predicted]:
        """Return ``{position: Predicted}`` for the messages of ``items`` done here (the others: per message).

        ``items`` holds ``(position, index on the topic, record time ns, serialized message)``,
        usually :data:`BATCH_MESSAGES` of them (more make the buffer grow); the
        returned ``data`` is valid until the next call.
        """
        if not self.enabled or not items:
            return {}
        assert self.layout is not None                  # enabled: a supported layout
        heads, blocks = [], []
        n = frame_bytes = None
        decode = self.layout.decode_block
        for position, index, timestamp, raw in items:
            hit = decode(raw)
            if hit is None:
                continue
            sec, nanosec, name, frame_id, block = hit
            if n is None:
                n, frame_bytes = block.shape[1], len(name)
            if block.shape[1] != n or len(name) != frame_bytes or len(block) != 3:
                continue
            heads.append((position, index, timestamp, sec, nanosec, frame_id, name))
            blocks.append(block)
        if not blocks:
            return {}
        assert n is not None and frame_bytes is not None
        f_row, re_row, im_row = self.rows
        x = _gather_complex(blocks, re_row, im_row)                        # (m, n) copies
        re, im = x.real, x.imag
        # sum |x|^2, not finite when any value is not (or when it overflows: then the per-message path decides).
        energy_m2 = np.einsum('ij,ij->i', re, re)
        energy_m2 += np.einsum('ij,ij->i', im, im)
        valid = np.isfinite(energy_m2)
        arena = self._arena(frame_bytes, n, len(blocks))
        out: dict[int, Predicted] = {}
        used = 0
        # One group per grid: the last grid first (usually the bag's only one), then in order of appearance.
        last = self.validator.last_grid
        in_range = None
        freq = None                       # all the frequencies, (m, n): gathered only if not all are the last grid's
        same = self._same_bytes(last, blocks, f_row, n)
        for _ in range(_GRIDS_PER_BATCH):
            if not valid.any():
                break
            on_last = None
            if last is not None and last.frequency_hz.shape == (n,):
                if same is not None and same.all():
                    equal = same                   # equal bytes of a finite grid: equal values
                else:
                    if freq is None:
                        freq = _gather(blocks, f_row)
                    equal = (freq == last.frequency_hz).all(axis=1)
                on_last = valid & equal
                grid = last
                if not on_last.any():
                    on_last = None
            if on_last is None:
                if freq is None:
                    freq = _gather(blocks, f_row)
                if in_range is None:      # the grids seen before were checked; a new one is checked here
                    in_range = (freq.min(axis=1) >= MIN_FREQUENCY_HZ) & (freq.max(axis=1) <= MAX_FREQUENCY_HZ)
                    valid &= in_range
                    if not valid.any():
                        break
                grid = self.validator.grid(freq[int(np.argmax(valid))])
                on_last = valid & (freq == grid.frequency_hz).all(axis=1)
            last = None
            valid &= ~on_last
            with np.errstate(invalid='ignore'):
                keep = np.flatnonzero(on_last & (energy_m2 < grid.max_energy_m2 * (1.0 - 1e-9)))
            if keep.size:
                self._group(grid, keep, x, heads, arena, used, out)
                used += keep.size
        return out

    def _same_bytes(self, grid: Any, blocks: list[np.ndarray], row: int, n: int) -> np.ndarray | None:
        """Return, per block, whether row ``row`` has the bytes of ``grid``'s frequencies; None if not asked.

        None when there is no such grid of ``n`` bins or it is not all finite (NaN != NaN: there only the
        values decide).  Comparing bytes reads each message's frequencies once and copies nothing.
        """
        if grid is None or grid.frequency_hz.shape != (n,):
            return None
        if self._known[0] is not grid:
            f = grid.frequency_hz
            self._known = (grid, f.tobytes() if np.isfinite(f).all() else None)
        known = self._known[1]
        if known is None:
            return None
        return np.array([b[row].tobytes() == known for b in blocks])

    def _group(self, grid: Any, keep: np.ndarray, x: np.ndarray, heads: list, arena: _Arena, first: int,
               out: dict[int, Predicted]) -> None:
        """Predict and serialize the messages ``keep`` of a batch, all on ``grid``, into arena slots from ``first``."""
        m, n = keep.size, x.shape[1]
        if m != len(x):
            x = x[keep]
        transfer = grid.transfer
        values = arena.values[first:first + m]
        out_f, out_re, out_im = self.out_rows
        slots = range(first, first + m)
        if not all(arena.slot_grid[j] is grid for j in slots):
            values[:, out_f] = grid.frequency_hz
            arena.slot_grid[first:first + m] = [grid] * m
        circ = transfer.includes_circumferential
        circ_rows = circ or not all(arena.slot_circ_zero[j] for j in slots)
        arena.slot_circ_zero[first:first + m] = [not circ] * m
        total_all = np.empty((m, n), complex)
        energy_all = np.empty((m, n))
        part_all = np.empty((min(m, _SUB), n), complex)
        for lo in range(0, m, _SUB):
            hi = min(lo + _SUB, m)
            xs, total, part, vs = x[lo:hi], total_all[lo:hi], part_all[:hi - lo], values[lo:hi]
            for i, name in enumerate(_PARTS):
                if name == 'circumferential' and not circ:
                    total += 0.0               # the library adds its zeros (-0.0 + 0.0 is +0.0: same bits)
                    if circ_rows:
                        vs[:, out_re[i + 1]] = 0.0
                        vs[:, out_im[i + 1]] = 0.0
                    continue
                np.multiply(getattr(transfer, name), xs, out=total if i == 0 else part)
                if i:
                    total += part
                source = total if i == 0 else part
                vs[:, out_re[i + 1]] = source.real
                vs[:, out_im[i + 1]] = source.imag
            vs[:, out_re[0]] = total.real
            vs[:, out_im[0]] = total.imag
            energy = energy_all[lo:hi]
            np.multiply(total.real, total.real, out=energy)      # as prediction._energy: re**2 + im**2
            energy += total.imag * total.imag
        total = total_all
        header = arena.header
        for j, k in enumerate(keep.tolist()):
            position, index, timestamp, sec, nanosec, frame_id, name = heads[k]
            header(first + j, sec, nanosec, name)
            spectrum = Spectrum(index, timestamp, sec * 1_000_000_000 + nanosec, frame_id, grid.frequency_hz, x[j])
            out[position] = Predicted(spectrum, grid, total[j], energy_all[j], arena.message(first + j))

    def measured(self, items: list[tuple[int, int, int, Any]], layout: SpectrumLayout | None) -> dict[int, Measured]:
        """Return ``{position: Measured}`` of the measured ``HubForceSpectrum`` messages of ``items`` done here.

        As :func:`~tyre_wave_ros.bag.messages.decode_measured_total`, but with only
        ``|total_n|**2`` (computed as ``prediction._energy`` does from the same
        real and imaginary parts: the same bits) and ``spectrum.values`` None,
        for every message whose arrays all have the batch's first length and
        whose total is finite and below 1e150 N; the others are left to it.
        The frequencies are the grid's own array when their bytes equal the
        last grid's.
        """
        at = layout.position if layout is not None and layout.supported else {}
        rows = (at.get('frequencies_hz'), at.get('total_n.real'), at.get('total_n.imag'))
        if not items or None in rows or len(at) != 1 + 2 * len(HUB_FORCE_FIELDS):
            return {}
        assert layout is not None                       # a supported layout: ``at`` is not empty
        heads, blocks = [], []
        n = None
        decode = layout.decode_block
        for position, index, timestamp, raw in items:
            hit = decode(raw)
            if hit is None:
                continue
            sec, nanosec, _, frame_id, block = hit
            if n is None:
                n = block.shape[1]
            if block.shape[1] != n:
                continue
            heads.append((position, index, timestamp, sec * 1_000_000_000 + nanosec, frame_id))
            blocks.append(block)
        if not blocks:
            return {}
        assert n is not None
        f_row, re_row, im_row = cast('tuple[int, int, int]', rows)
        re = _gather(blocks, re_row)
        energy = re * re
        im = _gather(blocks, im_row)
        energy += im * im
        with np.errstate(invalid='ignore'):
            # re^2 + im^2 < 0.99e300 keeps both below 1e150 N, as decode_measured_total asks; NaN fails too.
            ok = energy.max(axis=1) < 0.99e300
        grid = self.validator.last_grid
        # Equal bytes, not equal values: -0.0 (== 0.0) keeps its own array (pairing compares the values).
        same = self._same_bytes(grid, blocks, f_row, n)
        if same is None:
            same = np.zeros(len(blocks), bool)
        out: dict[int, Measured] = {}
        for j in np.flatnonzero(ok).tolist():
            position, index, timestamp, stamp, frame_id = heads[j]
            f = grid.frequency_hz if same[j] else np.array(blocks[j][f_row])
            out[position] = Measured(Spectrum(index, timestamp, stamp, frame_id, f, None), energy[j])
        return out

