"""The outputs of ``tyre-wave validate``: where they may go, the staging folder, the predictions bag.

* :func:`check_outputs` refuses an output folder that would destroy or be
  written into the input bag (the shared guard of
  :mod:`tyre_wave_ros.core.outputs`, with validate's output names);
  :func:`recording` is what a bag argument protects;
* :class:`Staging` is the hidden folder everything is written into before it
  is renamed into place together;
* :class:`PredictionEncoder` serializes predicted ``HubForceSpectrum``
  messages, :class:`Predictions` stores them in the predictions bag.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from ..core import outputs as shared_outputs
from ..ros.conversions import HUB_FORCE_FIELDS
from .cdr import SpectrumLayout
from .grid import Grid
from .messages import Spectrum, hub_force_message
from .prediction import BATCH
from .typestore import HUB_FORCE_SPECTRUM
from .writer import BagWriter

__all__ = [
    'FIGURES',
    'INPUT_BAG',
    'PREDICTED_TOPIC',
    'PREDICTIONS_BAG',
    'REPORT_FILES',
    'PredictionEncoder',
    'Predictions',
    'Staging',
    'check_outputs',
    'output_names',
    'recording',
]

#: The topic of the predictions (``HubForceSpectrum``, with the inputs' header stamps).
PREDICTED_TOPIC = '/hub/force_spectrum'
#: The name of the predictions bag in the output folder.
PREDICTIONS_BAG = 'predictions'
#: Report files ``validate`` writes (besides the predictions bag); the figures only with plots.
REPORT_FILES = ('messages.csv', 'bands.csv', 'report.json', 'report.md')
FIGURES = ('spectrum.png', 'third_octave.png', 'level_difference.png')
#: How the messages of the output guard name a bag argument.
INPUT_BAG = 'the input bag'


def recording(bag_path: str | os.PathLike[str]) -> Path:
    """Return what a bag argument protects: the bag, or the rosbag2 folder a single storage file lies in.

    A ``.db3``/``.mcap`` file given on its own is read alone, but if its
    folder holds a ``metadata.yaml`` the folder is the recording, and writing
    into it is writing into the input.
    """
    path = Path(bag_path)
    if path.is_file() and (path.parent / 'metadata.yaml').is_file():
        return path.parent
    return path


def output_names(plots: bool = True) -> tuple[str, ...]:
    """Return the names ``validate`` creates or replaces in its output folder."""
    return (PREDICTIONS_BAG,) + REPORT_FILES + (FIGURES if plots else ())


def check_outputs(bag_path: str | Path, out_dir: str | Path, plots: bool = True) -> None:
    """Refuse an output that would destroy or be written into the input bag (symlinks resolved).

    The outputs are ``out_dir`` (which must not be the input bag nor lie
    inside it), and the predictions bag and report files in it (none of which
    may be, contain, or lie inside the input bag).  ``--overwrite`` does not
    lift this.

    Raises
    ------
    tyre_wave_ros.core.outputs.OutputError
        Naming the output and the input.
    """
    shared_outputs.check_outputs(out_dir, [(INPUT_BAG, recording(bag_path))], names=output_names(plots))


class Staging(shared_outputs.Staging):
    """The hidden folder ``out_dir/.validate.partial-*`` of :class:`tyre_wave_ros.core.outputs.Staging`.

    :meth:`commit` moves the predictions bag and the report files into place
    and deletes the figures of an earlier run with plots that this run did
    not draw (they are no longer current).
    """

    def __init__(self, out_dir: Path) -> None:
        super().__init__(out_dir, 'validate')

    def commit(self, names: Iterable[str], stale: Iterable[str] = FIGURES) -> None:
        """Rename the predictions bag and ``names`` into ``out_dir`` (renames need no space: all or nothing)."""
        super().commit([PREDICTIONS_BAG, *names], stale)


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
