"""The rosbags typestore of this project: ROS 2 Jazzy plus the ``tyre_wave_interfaces`` messages.

The message definitions are read from the ``.msg`` files, found in this order:

1. the installed share folder of this interpreter,
   ``<sys.prefix>/share/tyre_wave_interfaces/msg``;
2. ``share/tyre_wave_interfaces/msg`` under every ``AMENT_PREFIX_PATH`` entry
   (a sourced colcon workspace or ``/opt/ros/jazzy``);
3. the checkout's own ``tyre_wave_interfaces/msg`` next to this package.

The first folder holding every file wins.  The typestore is pinned to
``Stores.ROS2_JAZZY`` (``Stores.LATEST`` is a later distribution); the type
hash rosbags computes then equals the one rosidl generates.
"""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Iterable
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from .errors import BagError

__all__ = [
    'COMPLEX_SPECTRUM',
    'DISPLACEMENT_PSD',
    'DISPLACEMENT_SAMPLES',
    'DISPLACEMENT_SPECTRUM',
    'FLOAT64_MULTI_ARRAY',
    'HUB_FORCE_PSD',
    'HUB_FORCE_SPECTRUM',
    'MESSAGE_FILES',
    'find_msg_dir',
    'msg_dir_candidates',
    'typestore',
]

PACKAGE = 'tyre_wave_interfaces'
COMPLEX_SPECTRUM = f'{PACKAGE}/msg/ComplexSpectrum'
DISPLACEMENT_SPECTRUM = f'{PACKAGE}/msg/DisplacementSpectrum'
HUB_FORCE_SPECTRUM = f'{PACKAGE}/msg/HubForceSpectrum'
DISPLACEMENT_SAMPLES = f'{PACKAGE}/msg/DisplacementSamples'
DISPLACEMENT_PSD = f'{PACKAGE}/msg/DisplacementPsd'
HUB_FORCE_PSD = f'{PACKAGE}/msg/HubForcePsd'
FLOAT64_MULTI_ARRAY = 'std_msgs/msg/Float64MultiArray'

#: The message files registered, in dependency order.
MESSAGE_FILES = ('ComplexSpectrum.msg', 'DisplacementSpectrum.msg', 'HubForceSpectrum.msg',
                 'DisplacementSamples.msg', 'DisplacementPsd.msg', 'HubForcePsd.msg')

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
