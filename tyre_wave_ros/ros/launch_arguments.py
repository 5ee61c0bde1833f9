"""Checks of launch arguments shared by the launch files in ``launch/`` (no ``launch`` import here).

launch_ros only warns about a ``parameters`` file that does not exist and starts
the node without it, i.e. on its defaults; a launch file of this package checks
its params-file arguments with :func:`params_file` first, so that nothing starts.
"""

from __future__ import annotations

import os

from ..core.errors import TyreWaveError

__all__ = ['LaunchArgumentError', 'params_file']


class LaunchArgumentError(TyreWaveError, RuntimeError):
    """A launch argument (params file, namespace, flag) that cannot be used; the message names it."""


def params_file(argument: str, path: str, without_it: str) -> str:
    """Return ``path`` if it is a readable file, else raise naming ``argument:=path``.

    ``without_it`` says what would happen without the file (e.g. "the front_left wheel would run the
    default tyre"); it is part of the message.
    """
    if not os.path.isfile(path):
        raise LaunchArgumentError(f'{argument}:={path}: no such file; {without_it}, so nothing was started')
    if not os.access(path, os.R_OK):
        raise LaunchArgumentError(f'{argument}:={path}: not readable; nothing was started')
    return path
