"""Launch arguments shared by the launch files in ``launch/``, and their checks (no ``launch`` import here).

The launch files (``four_wheels.launch.py``, ``four_wheels_lifecycle.launch.py``,
``psd_chain.launch.py``) declare the arguments of :func:`common_arguments` (one params
file per wheel, ``namespace``, ``use_sim_time``, ``log_level``, ``shutdown_on_error``)
and check every value with :func:`checked_settings` before any node starts:

* launch_ros only warns about a ``parameters`` file that does not exist and starts
  the node without it, i.e. on its defaults; :func:`params_file` refuses it.
* ``ros2 launch`` accepts any ``name:=value`` and silently ignores a name the file
  does not declare (a typo such as ``use_simtime:=true``); :func:`refuse_unknown`
  refuses it.
* A global ``--log-level debug`` also raises rcl's and the middleware's loggers
  (hundreds of lines a second); :func:`log_level_arguments` sets the level of the
  node's own logger only.
* ``ros2 launch`` exits 0 when a ``Shutdown`` action ends the launch, even because a
  wheel failed; :func:`wheel_failed` raises :class:`LaunchFailedError`, which
  launch's ``LaunchService`` reports as an error and turns into exit code 1.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from ..core.errors import TyreWaveError

__all__ = ['BOOLEANS', 'LOG_LEVELS', 'ArgumentSpec', 'LaunchArgumentError', 'LaunchFailedError', 'WheelSettings',
           'checked_settings', 'common_arguments', 'declarations', 'flag', 'log_level', 'log_level_arguments',
           'logger_name', 'namespace', 'params_file', 'refuse_unknown', 'wheel_failed']

LOG_LEVELS = ('debug', 'info', 'warn', 'error', 'fatal')
BOOLEANS = {'true': True, 'false': False}


class LaunchArgumentError(TyreWaveError, RuntimeError):
    """A launch argument (params file, namespace, flag, unknown name) that cannot be used; the message names it."""


class LaunchFailedError(TyreWaveError, RuntimeError):
    """A node of the launch exited with an error and ``shutdown_on_error`` ended the launch (exit code 1)."""


@dataclass(frozen=True)
class ArgumentSpec:
    """One declared launch argument: name, default value, ``--show-args`` description, allowed values."""

    name: str
    default_value: str
    description: str
    choices: tuple[str, ...] | None = None


def common_arguments(wheels: Sequence[str], config_dir: str) -> list[ArgumentSpec]:
    """Return the arguments both launch files declare: ``<wheel>_params`` for each wheel, then the four settings.

    A wheel's params file defaults to ``config_dir/<wheel>.yaml`` (the installed package's ``config``).
    """
    specs = [ArgumentSpec(f'{wheel}_params', os.path.join(config_dir, f'{wheel}.yaml'),
                          f'Tyre parameter file (ROS 2 params YAML) of the {wheel} wheel') for wheel in wheels]
    specs += [
        ArgumentSpec('namespace', '', 'Vehicle namespace before the wheel, e.g. /vehicle1; empty for none'),
        ArgumentSpec('use_sim_time', 'false', 'Use /clock for every node', ('true', 'false')),
        ArgumentSpec('log_level', 'info', "Level of this package's node loggers (rcl's and the middleware's stay "
                     'at info)', LOG_LEVELS),
        ArgumentSpec('shutdown_on_error', 'true', 'End the launch, with exit code 1, when a node exits with an '
                     'error', ('true', 'false')),
    ]
    return specs


@dataclass(frozen=True)
class WheelSettings:
    """The checked values of :func:`common_arguments` (and of a launch file's own params files)."""

    log_level: str
    use_sim_time: bool
    namespace: str
    #: Argument name (``<wheel>_params``, and the launch file's own ones) -> the checked path.
    params_files: dict[str, str]


def checked_settings(given: Iterable[str], value: Callable[[str], str], declared: Iterable[str],
                     wheels: Sequence[str], launch_file: str,
                     own_files: Sequence[tuple[str, str]] = ()) -> WheelSettings:
    """Check every argument of a launch file, in one order, before any node starts; return the values.

    ``given``: the launch configurations in force; ``value(name)``: the text of one; ``declared``: the argument
    names of the file; ``own_files``: ``(argument, without_it)`` of its params files other than the wheels'
    (checked before them, see :func:`params_file`).
    """
    refuse_unknown(given, declared, launch_file)
    level = log_level(value('log_level'))
    use_sim_time = flag('use_sim_time', value('use_sim_time'))
    flag('shutdown_on_error', value('shutdown_on_error'))
    prefix = namespace(value('namespace'))
    files = {name: params_file(name, value(name), without_it) for name, without_it in own_files}
    for wheel in wheels:
        name = f'{wheel}_params'
        files[name] = params_file(name, value(name), f'the {wheel} wheel would run the default tyre')
    return WheelSettings(level, use_sim_time, prefix, files)


def declarations(specs: Iterable[ArgumentSpec], declare: Callable[..., Any]) -> list[Any]:
    """Return ``declare(name, default_value=..., description=..., choices=...)`` of each spec.

    ``declare`` is launch's ``DeclareLaunchArgument`` (given by the launch file: this module imports no launch).
    """
    return [declare(spec.name, default_value=spec.default_value, description=spec.description,
                    **({'choices': list(spec.choices)} if spec.choices else {}))
            for spec in specs]


def refuse_unknown(given: Iterable[str], declared: Iterable[str], launch_file: str) -> None:
    """Raise unless every launch argument name in ``given`` is one of ``declared``.

    ``given`` are the launch configurations in force when the launch file runs: the declared arguments and every
    ``name:=value`` of the command line or of an including launch file.
    """
    known = list(declared)
    unknown = sorted(set(given) - set(known))
    if unknown:
        listed = ', '.join(f'{name}:=...' for name in unknown)
        raise LaunchArgumentError(f'{launch_file}: unknown launch argument {listed}; it takes {", ".join(known)} '
                                  '(--show-args describes them), so nothing was started')


def flag(name: str, text: str) -> bool:
    """Return the boolean of launch argument ``name:=text`` (``true`` or ``false``, any case)."""
    value = text.strip().lower()
    if value not in BOOLEANS:
        raise LaunchArgumentError(f'launch argument {name}:={value!r}: expected true or false')
    return BOOLEANS[value]


def namespace(text: str) -> str:
    """Return the vehicle namespace of ``namespace:=text`` without a trailing slash ('' for none)."""
    value = text.strip()
    if value and not value.startswith('/'):
        raise LaunchArgumentError(f'launch argument namespace:={value!r} must be absolute, e.g. namespace:=/{value}')
    return value.rstrip('/')


def log_level(text: str) -> str:
    """Return the level of ``log_level:=text``, one of :data:`LOG_LEVELS`."""
    value = text.strip().lower()
    if value not in LOG_LEVELS:
        raise LaunchArgumentError(f'launch argument log_level:={value!r}: expected one of {", ".join(LOG_LEVELS)}')
    return value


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


def logger_name(node_namespace: str, node_name: str) -> str:
    """Return rcl's logger name of node ``node_name`` in ``node_namespace``: ``/a/b`` + ``n`` gives ``a.b.n``."""
    return '.'.join([*(part for part in node_namespace.split('/') if part), node_name])


def log_level_arguments(node_namespace: str, node_name: str, level: str) -> list[str]:
    """Return the ROS arguments that set ``level`` on that node's logger (and its children) only.

    ``--log-level LOGGER:=LEVEL`` leaves the default level, and with it rcl's and the middleware's loggers, at
    ``info``; ``--log-level debug`` alone would raise them all.
    """
    return ['--log-level', f'{logger_name(node_namespace, node_name)}:={level}']


def wheel_failed(wheel: str, executable: str, returncode: int) -> None:
    """Raise :class:`LaunchFailedError` for a node that exited with ``returncode`` (called from an exit handler)."""
    raise LaunchFailedError(f'the {wheel} {executable} exited with code {returncode}; shutdown_on_error ended the '
                            'launch')
