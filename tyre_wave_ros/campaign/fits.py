"""Multi-start fits on Dask: the independent fits of :mod:`tyre_wave_ros.model.multistart` as Dask tasks.

The K fits run on a LocalCluster of ``workers`` processes or on an existing
cluster (``scheduler``), like the bag campaigns.  The start points and so the
result depend only on the seed, not on the number of workers or the order in
which the fits finish.  ``tyre-wave fit --starts K`` (:mod:`tyre_wave_ros.cli.fit`)
is the command-line front end.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:   # imported when used, so that `tyre-wave --help` does not load scipy.stats
    from ..model.fitting import Measurement
    from ..model.multistart import FitTask, MultiStartResult, StartOutcome
    from ..model.parameters import TyreParameters

__all__ = ['dask_mapper', 'run_multistart_on_dask']


def dask_mapper(client: Any, quiet: bool) -> Callable[[Callable, list[FitTask]], Iterator[StartOutcome]]:
    """Return a ``mapper(fn, tasks)`` for :func:`run_multistart` that runs each task on ``client``.

    Outcomes are yielded as the fits finish; a start lost on the cluster becomes a failed outcome, not an error.
    Unless ``quiet``, a progress line on stderr counts the finished starts.
    """
    from dask.distributed import as_completed

    from ..model.multistart import StartOutcome

    def mapper(fn: Callable, tasks: list[FitTask]) -> Iterator[StartOutcome]:
        futures = dict(zip(client.map(fn, tasks, pure=False), tasks, strict=True))
        for done, future in enumerate(as_completed(futures), start=1):
            task = futures[future]
            try:
                outcome = future.result()
            except Exception as exc:  # noqa: BLE001 (a start lost on the cluster is reported, not fatal)
                outcome = StartOutcome(task.index, task.start, None, f'{type(exc).__name__}: {exc}')
            if not quiet:
                print(f'\rfit: {done}/{len(tasks)} starts done', end='', file=sys.stderr, flush=True)
            yield outcome
        if not quiet:
            print(file=sys.stderr)

    return mapper


def run_multistart_on_dask(tyre: TyreParameters, measurements: Sequence[Measurement], names: Sequence[str], *,
                           starts: int, seed: int, bounds: Mapping[str, tuple[float, float]] | None,
                           phase_weight: float, max_evaluations: int, workers: int | None,
                           scheduler: str | None, quiet: bool = False) -> MultiStartResult:
    """Run :func:`~tyre_wave_ros.model.multistart.run_multistart` with its fits as Dask tasks; return its result.

    Raises
    ------
    EngineError
        The cluster cannot be started or reached.
    FitError, ParameterError, QuantityError
        As :func:`~tyre_wave_ros.model.multistart.run_multistart`.
    """
    from ..model.multistart import run_multistart
    from .engine import dashboard_line, dask_client

    with dask_client(workers, scheduler, dashboard_address=':8787') as client:
        n = len(client.scheduler_info().get('workers', {}))
        if not quiet:
            print(f'fit: {starts} starts (seed {seed}) on {n} Dask worker(s); {dashboard_line(client)}',
                  file=sys.stderr)
        return run_multistart(tyre, measurements, names, starts=starts, seed=seed, bounds=bounds,
                              phase_weight=phase_weight, max_evaluations=max_evaluations,
                              mapper=dask_mapper(client, quiet))
