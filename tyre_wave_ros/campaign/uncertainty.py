"""Monte Carlo prediction bands on Dask: the chunks of drawn tyres of :mod:`tyre_wave_ros.model.prediction_bands`.

The draws are made once, here in the client, from the seed
(:func:`~tyre_wave_ros.model.prediction_bands.draw_parameters`), and split into
chunks of a fixed size whatever the cluster; each chunk is a Dask task that
evaluates its tyres.  The outcomes are put back in draw order, so the bands are
the same as in one process for the same seed (tested), on a LocalCluster of
``workers`` processes or on an existing cluster (``scheduler``), like the bag
campaigns and the multi-start fits.  ``tyre-wave stiffness``, ``force-psd``
and ``validate`` use it with ``--uncertainty-method montecarlo --workers N``
or ``--scheduler ADDRESS``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ..model.parameters import TyreParameters
    from ..model.prediction_bands import MonteCarloSamples, SampleOutcome, SampleTask
    from ..model.uncertainty import ParameterUncertainty

__all__ = ['dask_sample_mapper', 'run_monte_carlo_on_dask']


def dask_sample_mapper(client: Any, quiet: bool) -> Callable[[Callable, list[SampleTask]], Iterator[SampleOutcome]]:
    """Return a ``mapper(fn, tasks)`` for :func:`run_monte_carlo` that runs each chunk of tyres on ``client``.

    A chunk lost on the cluster (its workers died) makes its tyres NaN rows, reported as left out, not an
    error.  Unless ``quiet``, a progress line on stderr counts the finished chunks.
    """
    import numpy as np
    from dask.distributed import as_completed

    from ..model.prediction_bands import SampleOutcome

    def mapper(fn: Callable, tasks: list[SampleTask]) -> Iterator[SampleOutcome]:
        futures = dict(zip(client.map(fn, tasks, pure=False), tasks, strict=True))
        for done, future in enumerate(as_completed(futures), start=1):
            task = futures[future]
            try:
                outcome = future.result()
            except Exception as exc:  # noqa: BLE001 (a chunk lost on the cluster is reported, not fatal)
                k = task.draws.shape[0]
                outcome = SampleOutcome(task.first, np.full((k, 0), np.nan + 0j),
                                        tuple(f'draw {task.first + i}: {type(exc).__name__}: {exc}' for i in range(k)))
            if not quiet:
                print(f'\rMonte Carlo: {done}/{len(tasks)} chunks done', end='', file=sys.stderr, flush=True)
            yield outcome
        if not quiet:
            print(file=sys.stderr)

    return mapper


def run_monte_carlo_on_dask(response: Callable[[TyreParameters], Any], tyre: TyreParameters,
                            uncertainty: ParameterUncertainty, samples: int, seed: int, *, workers: int | None,
                            scheduler: str | None, quiet: bool = False) -> MonteCarloSamples:
    """Run :func:`~tyre_wave_ros.model.prediction_bands.run_monte_carlo` with its chunks as Dask tasks.

    ``response`` must be picklable (e.g. a :class:`~tyre_wave_ros.model.prediction_bands.QuantityResponse`).

    Raises
    ------
    EngineError
        The cluster cannot be started or reached.
    UncertaintyError
        As :func:`~tyre_wave_ros.model.prediction_bands.run_monte_carlo`.
    """
    from ..model.prediction_bands import run_monte_carlo
    from .engine import dashboard_line, dask_client

    with dask_client(workers, scheduler, dashboard_address=':8787') as client:
        n = len(client.scheduler_info().get('workers', {}))
        if not quiet:
            print(f'Monte Carlo: {samples} tyres (seed {seed}) on {n} Dask worker(s); {dashboard_line(client)}',
                  file=sys.stderr)
        return run_monte_carlo(response, tyre, uncertainty, samples, seed, mapper=dask_sample_mapper(client, quiet))
