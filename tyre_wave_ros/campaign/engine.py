"""The Dask engine of ``tyre-wave campaign`` and ``tyre-wave fit --starts``: a client on a local or existing cluster.

This module, :mod:`.engine_plugins`, :mod:`tyre_wave_ros.campaign.bags` and
:mod:`tyre_wave_ros.campaign.fits` are the only ones that import Dask; the model,
the node and ``validate`` never do.

* Without an address, :func:`dask_client` starts a ``dask.distributed.LocalCluster``
  of ``workers`` processes (default: the number of CPUs) with one thread each, so
  that every task (one bag, one fit start) has a core and numpy's own threads do
  not compete.
  Its workers drop one log record, the heartbeat failure that a closing
  cluster can print as an ERROR traceback (:mod:`.engine_plugins`).
* With ``scheduler='tcp://host:port'`` it connects to a cluster started with the
  standard ``dask scheduler`` and ``dask worker`` commands.  Those workers must run
  the same ``tyre_wave_ros`` (the same venv) and see the same files under the same
  absolute paths; :func:`check_workers` asks every worker and names what it lacks.
"""

from __future__ import annotations

import importlib.util
import logging
import os
import re
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from ..core.errors import TyreWaveError

__all__ = ['EngineError', 'check_workers', 'cpu_count', 'dashboard_line', 'dask_client']

#: Seconds to wait for the scheduler to answer and for the first worker to join.
CONNECT_TIMEOUT_S = 30.0
_ADDRESS = re.compile(r'^(tcp|tls|inproc|ucx|ws|wss)://\S+$')


class EngineError(TyreWaveError):
    """The cluster cannot be used: unreachable scheduler, no worker, a worker that cannot see the inputs."""


def cpu_count() -> int:
    """Return the CPUs this process may use (the default number of local workers)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # not on Linux
        return max(os.cpu_count() or 1, 1)


def check_scheduler_address(address: str) -> str:
    """Return ``address`` if it looks like ``tcp://host:port`` (or another Dask protocol), else raise EngineError."""
    if not _ADDRESS.match(address):
        raise EngineError(f'--scheduler {address!r}: expected a Dask scheduler address such as tcp://host:8786')
    return address


@contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None, *,
                dashboard_address: str | None = ':8787') -> Iterator[Any]:
    """Yield a ``dask.distributed.Client``: on a new LocalCluster of ``workers`` processes, or on ``scheduler``.

    Raises
    ------
    EngineError
        The scheduler does not answer within :data:`CONNECT_TIMEOUT_S`, or no worker joins it in that time.
    """
    from dask.distributed import Client, LocalCluster

    if scheduler is not None:
        check_scheduler_address(scheduler)
        try:
            client = Client(scheduler, timeout=f'{CONNECT_TIMEOUT_S}s')
        except (OSError, TimeoutError) as exc:
            raise EngineError(f'cannot connect to the Dask scheduler at {scheduler}: {exc}') from None
        try:
            try:
                client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
            except (OSError, TimeoutError):
                raise EngineError(f'no Dask worker joined the scheduler at {scheduler} within '
                                  f'{CONNECT_TIMEOUT_S:.0f} s (start some with "dask worker {scheduler}")') from None
            yield client
        finally:
            client.close()
        return
    n = workers or cpu_count()
    with warnings.catch_warnings():
        # Port 8787 taken (another cluster on this machine): Dask picks a free one, and dashboard_line shows it.
        warnings.filterwarnings('ignore', message='Port .* is already in use', category=UserWarning)
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=dashboard_address, silence_logs=logging.ERROR)
    try:
        client = Client(cluster)
        try:
            from .engine_plugins import QuietHeartbeatAtShutdown

            client.register_plugin(QuietHeartbeatAtShutdown())     # no heartbeat traceback when the cluster closes
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def _has_bokeh() -> bool:
    return importlib.util.find_spec('bokeh') is not None


def _serves(url: str) -> bool:
    import urllib.error
    import urllib.request

    try:
        with urllib.request.urlopen(url, timeout=3.0) as answer:   # noqa: S310 (the scheduler's own http URL)
            return answer.status == 200
    except (urllib.error.URLError, OSError, ValueError):
        return False


def dashboard_line(client: Any) -> str:
    """Return ``dashboard: URL`` if the scheduler serves its dashboard there, else why there is none.

    The scheduler's HTTP server runs even without a dashboard (``dask scheduler
    --no-dashboard``, or no bokeh), so the page itself is asked for.
    """
    link = client.dashboard_link
    if 'dashboard' in client.scheduler_info().get('services', {}) and _serves(link):
        return f'dashboard: {link}'
    try:
        bokeh = client.run_on_scheduler(_has_bokeh)
    except Exception:  # noqa: BLE001 (a scheduler refusing run_on_scheduler: say so, never fail on it)
        bokeh = None
    if bokeh is False:
        return 'dashboard: not available (the scheduler has no bokeh; pip install bokeh==3.9.0 where it runs)'
    return 'dashboard: not available (the scheduler serves none, e.g. started with --no-dashboard)'


def _stat_paths(paths: Sequence[str], writable: Sequence[str]) -> list[str]:
    """On a worker: return the paths it cannot see, and the folders it cannot write to."""
    missing = [p for p in paths if not os.path.exists(p)]
    missing += [f'{p} (missing or not writable)' for p in writable if not os.access(p, os.W_OK | os.X_OK)]
    return missing


def check_workers(client: Any, paths: Sequence[str], writable: Sequence[str] = ()) -> None:
    """Ask every worker whether it sees ``paths`` and can write into ``writable``; raise EngineError if not.

    The check runs as a small function on each worker (``Client.run``), so a
    worker on another machine without the shared file system, or without
    ``tyre_wave_ros`` installed, is named before any task is submitted.
    """
    try:
        answers = client.run(_stat_paths, list(paths), list(writable))
    except Exception as exc:  # noqa: BLE001 (typically the worker cannot import tyre_wave_ros)
        raise EngineError(f'the Dask workers cannot run tyre_wave_ros ({type(exc).__name__}: {exc}); start them '
                          'from the same environment, e.g. ".venv/bin/dask worker ADDRESS"') from None
    bad = {worker: missing for worker, missing in answers.items() if missing}
    if bad:
        worker, missing = sorted(bad.items())[0]
        more = f' and {len(missing) - 1} more' if len(missing) > 1 else ''
        others = f' ({len(bad) - 1} other worker(s) too)' if len(bad) > 1 else ''
        raise EngineError(f'Dask worker {worker} cannot see {missing[0]}{more}{others}: the workers must see the '
                          'bags and the --out folder under the same absolute paths (a shared file system)')
