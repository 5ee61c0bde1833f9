"""The outputs of ``tyre-wave validate``: where they may go, the staging folder, the predictions bag.

* :func:`check_outputs` refuses an output folder that would destroy or be
  written into the input bag;
* :class:`Staging` is the hidden folder everything is written into before it
  is renamed into place together;
* :class:`PredictionEncoder` serializes predicted ``HubForceSpectrum``
  messages, :class:`Predictions` stores them in the predictions bag.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
from collections.abc import Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from ..ros.conversions import HUB_FORCE_FIELDS
from .cdr import SpectrumLayout
from .errors import BagError
from .grid import Grid
from .messages import Spectrum, hub_force_message
from .prediction import BATCH
from .typestore import HUB_FORCE_SPECTRUM
from .writer import BagWriter

__all__ = [
    'FIGURES',
    'PREDICTED_TOPIC',
    'PREDICTIONS_BAG',
    'REPORT_FILES',
    'PredictionEncoder',
    'Predictions',
    'Staging',
    'check_outputs',
]

#: The topic of the predictions (``HubForceSpectrum``, with the inputs' header stamps).
PREDICTED_TOPIC = '/hub/force_spectrum'
#: The name of the predictions bag in the output folder.
PREDICTIONS_BAG = 'predictions'
#: Report files ``validate`` writes (besides the predictions bag); the figures only with plots.
REPORT_FILES = ('messages.csv', 'bands.csv', 'report.json', 'report.md')
FIGURES = ('spectrum.png', 'third_octave.png', 'level_difference.png')


def _within(inner: Path, outer: Path) -> bool:
    """Whether ``inner`` is ``outer`` or lies inside it."""
    return inner == outer or outer in inner.parents


def check_outputs(bag_path: str | Path, out_dir: str | Path, plots: bool = True) -> None:
    """Refuse an output that would destroy or be written into the input bag (symlinks resolved).

    The outputs are ``out_dir`` (which must not be the input bag nor lie
    inside it), and the predictions bag and report files in it (none of which
    may be, contain, or lie inside the input bag).  ``--overwrite`` does not
    lift this.

    Raises
    ------
    BagError
        Naming the output and the input.
    """
    bag = Path(bag_path).resolve()
    out = Path(out_dir).resolve()
    if _within(out, bag):
        raise BagError(f'bag {bag_path}: --out {out_dir} is {"the input bag" if out == bag else "inside the input bag"}'
                       '; choose an --out folder outside it')
    names = (PREDICTIONS_BAG,) + REPORT_FILES + (FIGURES if plots else ())
    for name in names:
        target = (out / name).resolve()
        if _within(target, bag) or _within(bag, target):
            what = 'is' if target == bag else ('contains' if _within(bag, target) else 'lies inside')
            raise BagError(f'bag {bag_path}: the output {Path(out_dir) / name} {what} the input bag; '
                           'choose another --out folder (--overwrite would destroy the recording)')


class Staging:
    """A hidden folder in ``out_dir`` where everything is written before it is renamed into place together.

    The name is chosen before the folder is made, so that an exception at any
    point (SIGTERM turned into one arrives between any two bytecodes) leaves
    :meth:`cleanup` knowing what to delete.
    """

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = out_dir
        self.created: list[Path] = []
        self.path = out_dir / f'.validate.partial-{secrets.token_hex(6)}'
        self.made = False

    def create(self) -> None:
        """Create ``out_dir`` (and missing parents) and the hidden folder."""
        p = self.out_dir
        missing = []
        while not p.exists() and p.parent != p:
            missing.append(p)
            p = p.parent
        for folder in reversed(missing):
            self.created.insert(0, folder)
            folder.mkdir(exist_ok=True)
        self.made = True
        self.path.mkdir()

    def commit(self, names: list[str]) -> None:
        """Rename the predictions bag and ``names`` into ``out_dir`` (renames need no space: all or nothing)."""
        old = self.path / '.old'
        target = self.out_dir / PREDICTIONS_BAG
        if target.exists() or target.is_symlink():
            target.rename(old)
        (self.path / PREDICTIONS_BAG).rename(target)
        for name in names:
            os.replace(self.path / name, self.out_dir / name)
        for name in FIGURES:                     # figures of an earlier run with plots are no longer current
            if name not in names:
                with contextlib.suppress(FileNotFoundError):
                    (self.out_dir / name).unlink()
        self.created = []

    def cleanup(self) -> None:
        """Delete the hidden folder, and the folders created for ``out_dir`` if the run did not commit."""
        if self.made:
            shutil.rmtree(self.path, ignore_errors=True)
        for p in self.created:
            with contextlib.suppress(OSError):
                p.rmdir()


class PredictionEncoder:
    """Serializes predicted HubForceSpectrum messages with a precomputed CDR layout (:mod:`.cdr`).

    Each message is a copy of a template of the right size with the header
    and the arrays written in place (the frequencies, then the real and
    imaginary parts of the six components).  A
    HubForceSpectrum definition that is not a header plus ``float64[]``
    sequences falls back to rosbags' serializer.
    """

    def __init__(self, store: Any) -> None:
        self.store = store
        self.layout = SpectrumLayout(store, HUB_FORCE_SPECTRUM)
        at = self.layout.position if self.layout.supported else {}
        self.rows = (at.get('frequencies_hz'), [at.get(f'{f}.real') for f, _ in HUB_FORCE_FIELDS],
                     [at.get(f'{f}.imag') for f, _ in HUB_FORCE_FIELDS])
        self.fast = self.layout.supported and len(at) == 1 + 2 * len(HUB_FORCE_FIELDS)

    def serialize(self, spectrum: Spectrum, frequency_hz: np.ndarray,
                  forces: Sequence[np.ndarray]) -> bytes | bytearray:
        """Return the CDR of the prediction ``forces`` (N, one complex array per field, ``HUB_FORCE_FIELDS`` order)."""
        if self.fast:
            sec, nanosec = divmod(spectrum.stamp_ns, 1_000_000_000)
            out, view = self.layout.allocate(sec, nanosec, spectrum.frame_id, frequency_hz.size)
            f_row, re_rows, im_rows = self.rows
            view[f_row] = frequency_hz
            for values, re_row, im_row in zip(forces, re_rows, im_rows, strict=True):
                view[re_row] = values.real
                view[im_row] = values.imag
            return out
        model = SimpleNamespace(frequency_hz=frequency_hz,
                                **{attr: forces[i] for i, (_, attr) in enumerate(HUB_FORCE_FIELDS)})
        return self.store.serialize_cdr(hub_force_message(spectrum.stamp_ns, spectrum.frame_id, model, self.store),
                                        HUB_FORCE_SPECTRUM)


class Predictions:
    """Writes the predictions bag: messages from :class:`PredictionEncoder` or :class:`.batch.BatchPredictor`.

    The messages are held and stored together by :meth:`flush` (one
    ``executemany`` for sqlite3, a ``writev`` per MCAP chunk), on the calling
    thread.  A writer thread, to write one batch while the next is computed,
    was tried and dropped: the main thread never waited for it, yet ran slower
    beside it (both move memory, see docs/bags.md); and on ext4 with the
    outputs kept the rate became erratic, some of the thread's ``writev``
    calls being preempted by the kernel's write-back or waiting for the
    inode's block-allocation lock.
    """

    def __init__(self, writer: BagWriter, store: Any) -> None:
        self.writer = writer
        self.encoder = PredictionEncoder(store)
        self.conn = writer.add_connection(PREDICTED_TOPIC, HUB_FORCE_SPECTRUM, typestore=store)
        self.times: list[int] = []
        self.data: list[bytes | bytearray | memoryview] = []

    def add(self, timestamp: int, spectrum: Spectrum, grid: Grid, forces: Sequence[np.ndarray]) -> None:
        """Serialize and queue the prediction ``forces`` of ``spectrum`` recorded at ``timestamp`` (ns)."""
        self.times.append(timestamp)
        self.data.append(self.encoder.serialize(spectrum, grid.frequency_hz, forces))
        if len(self.times) >= BATCH:
            self.flush()

    def add_serialized(self, timestamp: int, data: bytes | bytearray | memoryview) -> None:
        """Queue a prediction serialized already (by :class:`.batch.BatchPredictor`); :meth:`flush` stores it."""
        self.times.append(timestamp)
        self.data.append(data)

    def flush(self) -> None:
        """Store the messages held."""
        self.writer.write_many(self.conn, self.times, self.data)
        self.times, self.data = [], []
