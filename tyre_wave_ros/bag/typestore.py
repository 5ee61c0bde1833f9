"""The rosbags typestore of this project (ROS 2 Jazzy plus the ``tyre_wave_interfaces`` messages) and type registration.

The message definitions are read from the ``.msg`` files, found in this order:

1. the installed share folder of this interpreter,
   ``<sys.prefix>/share/tyre_wave_interfaces/msg``;
2. ``share/tyre_wave_interfaces/msg`` under every ``AMENT_PREFIX_PATH`` entry
   (a sourced colcon workspace or ``/opt/ros/jazzy``);
3. the checkout's own ``tyre_wave_interfaces/msg`` next to this package.

The first folder holding every file wins.  The typestore is pinned to
``Stores.ROS2_JAZZY`` (``Stores.LATEST`` is a later distribution); the type
hash rosbags computes then equals the one rosidl generates.

Registration of the definitions stored in a bag goes through
:func:`types_from_msg` and :func:`register_types`, which parse and generate
each set of definitions once per process (a campaign worker reads the same
definitions from every bag), and a writer takes each type's definition and
hash from :func:`shared_definition`.
"""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from .errors import BagError

__all__ = [
    'COMPLEX_SPECTRUM',
    'DISPLACEMENT_PSD',
    'DISPLACEMENT_SAMPLES',
    'DISPLACEMENT_SPECTRUM',
    'FLOAT64_MULTI_ARRAY',
    'HUB_FORCE_PSD',
    'HUB_FORCE_SAMPLES',
    'HUB_FORCE_SPECTRUM',
    'MESSAGE_FILES',
    'find_msg_dir',
    'msg_dir_candidates',
    'register_types',
    'shared_definition',
    'types_from_msg',
    'typestore',
]

PACKAGE = 'tyre_wave_interfaces'
COMPLEX_SPECTRUM = f'{PACKAGE}/msg/ComplexSpectrum'
DISPLACEMENT_SPECTRUM = f'{PACKAGE}/msg/DisplacementSpectrum'
HUB_FORCE_SPECTRUM = f'{PACKAGE}/msg/HubForceSpectrum'
DISPLACEMENT_SAMPLES = f'{PACKAGE}/msg/DisplacementSamples'
DISPLACEMENT_PSD = f'{PACKAGE}/msg/DisplacementPsd'
HUB_FORCE_PSD = f'{PACKAGE}/msg/HubForcePsd'
HUB_FORCE_SAMPLES = f'{PACKAGE}/msg/HubForceSamples'
FLOAT64_MULTI_ARRAY = 'std_msgs/msg/Float64MultiArray'

#: The message files registered, in dependency order.
MESSAGE_FILES = ('ComplexSpectrum.msg', 'DisplacementSpectrum.msg', 'HubForceSpectrum.msg',
                 'DisplacementSamples.msg', 'DisplacementPsd.msg', 'HubForcePsd.msg',
                 'HubForceSamples.msg')

_CHECKOUT_MSG_DIR = Path(__file__).resolve().parents[2] / PACKAGE / 'msg'


def msg_dir_candidates(prefix: str | None = None, ament_prefix_path: str | None = None,
                       checkout: Path = _CHECKOUT_MSG_DIR) -> list[Path]:
    """Return the folders searched for the ``.msg`` files, in order (see the module docstring)."""
    prefix = sys.prefix if prefix is None else prefix
    if ament_prefix_path is None:
        ament_prefix_path = os.environ.get('AMENT_PREFIX_PATH', '')
    found = [Path(prefix) / 'share' / PACKAGE / 'msg']
    found += [Path(p) / 'share' / PACKAGE / 'msg' for p in ament_prefix_path.split(os.pathsep) if p]
    found.append(checkout)
    unique: list[Path] = []
    for path in found:
        if path not in unique:
            unique.append(path)
    return unique


def find_msg_dir(candidates: Iterable[Path] | None = None) -> Path:
    """Return the first candidate folder holding every file of :data:`MESSAGE_FILES`.

    Raises
    ------
    BagError
        None of the folders has them; the message lists the folders searched.
    """
    searched = list(msg_dir_candidates() if candidates is None else candidates)
    for path in searched:
        if all((path / name).is_file() for name in MESSAGE_FILES):
            return path
    raise BagError(f'cannot find the {PACKAGE} message definitions ({", ".join(MESSAGE_FILES)}); searched '
                   + ', '.join(str(p) for p in searched))


def register_messages(store: Typestore, msg_dir: Path) -> None:
    """Register the project's messages, read from ``msg_dir``, in ``store``."""
    types = {}
    for name in MESSAGE_FILES:
        text = (msg_dir / name).read_text(encoding='utf-8')
        types.update(get_types_from_msg(text, f'{PACKAGE}/msg/{name.removesuffix(".msg")}'))
    store.register(types)


@functools.cache
def typestore() -> Typestore:
    """Return the shared typestore: ``Stores.ROS2_JAZZY`` with the project's messages registered."""
    store = get_typestore(Stores.ROS2_JAZZY)
    register_messages(store, find_msg_dir())
    return store


@functools.lru_cache(maxsize=64)
def shared_definition(msgtype: str) -> tuple[str, str]:
    """Return ``(message definition, RIHS01 hash)`` of ``msgtype`` in the shared typestore, as rosbags' writer.

    Computed once per type and process (rosbags' writer would compute both again for every connection).
    """
    store = typestore()
    return store.generate_msgdef(msgtype, ros_version=2)[0], store.hash_rihs01(msgtype)


@functools.lru_cache(maxsize=64)
def types_from_msg(text: str, msgtype: str) -> dict[str, Any]:
    """Return rosbags' ``get_types_from_msg(text, msgtype)``, remembered (the result is only read).

    rosbags' parser is slow beside reading a few messages, and a campaign worker parses the same
    definitions again for every bag.
    """
    return get_types_from_msg(text, msgtype)


#: rosbags' generated classes of a set of definitions (by its repr): ``(fielddefs, classes)``.
_GENERATED: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {}


def register_types(store: Typestore, types: dict[str, Any]) -> None:
    """``store.register(types)``, generating each set of definitions' classes once per process.

    ``Typestore.register`` writes and runs the Python source of every type it is given, each time, and a
    campaign worker registers the same definitions for every bag it validates.  Here a scratch store does
    that once per set of definitions, and its fields and classes go into ``store`` under ``register``'s own
    rule: a type already there must have the same fields (names compared in lower case), else
    :class:`rosbags.typesys.TypesysError`.
    """
    key = repr(sorted(types.items()))
    hit = _GENERATED.get(key)
    if hit is None:
        scratch = get_typestore(Stores.EMPTY)
        scratch.register(types)
        hit = (dict(scratch.fielddefs), dict(scratch.types))
        if len(_GENERATED) < 64:
            _GENERATED[key] = hit
    fielddefs, classes = hit
    for name, (_, fields) in fielddefs.items():
        have = store.fielddefs.get(name)
        if have and [(f[0].lower(), f[1]) for f in have[1]] != [(f[0].lower(), f[1]) for f in fields]:
            raise TypesysError(f'Type {name!r} is already present with different definition.')
    for name in fielddefs.keys() - store.fielddefs.keys():
        store.fielddefs[name] = fielddefs[name]
        store.types[name] = classes[name]
