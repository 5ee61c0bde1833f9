"""The floor of ``tyre-wave validate``: a rosbags script that reads, deserialises and writes, with no model.

Run as a fresh process (``bench_validate.py --ratio`` and ``bench_scaling.py``
do): ``python bench/validate_floor.py BAG OUT``.  It reads every message of
the displacement and measured topics of ``BAG`` (rosbags ``AnyReader``, the
definitions stored in the bag), deserialises each (``deserialize_cdr``), and
writes one HubForceSpectrum of the input's size per displacement message (the
measured message of the same index, serialised again) into a new MCAP bag
``OUT`` with the same stamps: the reading, decoding and writing a validate
cannot avoid, without the model, the comparison or the report.  Imports only
rosbags (and numpy through it).
"""

from __future__ import annotations

import sys
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer

DISPLACEMENT = '/contact_patch/displacement_spectrum'
MEASURED = '/hub/force_spectrum_measured_synthetic'
OUTPUT = '/hub/force_spectrum'


def main(bag: Path, out: Path) -> int:
    """Copy ``bag``'s spectra through deserialise and serialise into ``out``; return the messages written."""
    written = 0
    with AnyReader([bag]) as reader:
        store = reader.typestore
        connections = {c.topic: c for c in reader.connections if c.topic in (DISPLACEMENT, MEASURED)}
        measured_type = connections[MEASURED].msgtype
        with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
            target = writer.add_connection(OUTPUT, measured_type, typestore=store)
            pending: list[tuple[int, object]] = []       # displacement stamps waiting for their measured message
            measured: list[object] = []
            for connection, timestamp, raw in reader.messages(connections=list(connections.values())):
                message = store.deserialize_cdr(raw, connection.msgtype)
                if connection.topic == DISPLACEMENT:
                    pending.append((timestamp, message))
                else:
                    measured.append(message)
                while pending and measured:
                    stamp, _ = pending.pop(0)
                    writer.write(target, stamp, store.serialize_cdr(measured.pop(0), measured_type))
                    written += 1
    return written


if __name__ == '__main__':
    print(main(Path(sys.argv[1]), Path(sys.argv[2])))
