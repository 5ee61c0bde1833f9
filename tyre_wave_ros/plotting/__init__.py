"""Plots of the model (matplotlib, Agg back end); computing stays in :mod:`tyre_wave_ros.model`.

:func:`figure_makers` returns the figure groups that ``tyre-wave figures``
draws: each is a function ``maker(tyre, out_dir, progress=None) -> list[Path]``.
It may import model/, core/ and matplotlib (inside the figure modules only,
so importing this package loads no matplotlib); never ROS, bags or Dask.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence

#: Figure groups: name -> (module, function).
FIGURE_GROUPS = {
    'sidewall': ('tyre_wave_ros.plotting.sidewall_figures', 'make_sidewall_figures'),
    'tyre': ('tyre_wave_ros.plotting.tyre_figures', 'make_tyre_figures'),
}


def figure_makers(only: Sequence[str] | None = None) -> list[Callable]:
    """Return the figure makers of the groups in ``only`` (default: all installed groups)."""
    makers = []
    for group, (module_name, function) in FIGURE_GROUPS.items():
        if only and group not in only:
            continue
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name == module_name:
                continue
            raise
        makers.append(getattr(module, function))
    return makers
