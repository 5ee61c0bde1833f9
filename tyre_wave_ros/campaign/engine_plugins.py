"""The Dask worker plugin of the LocalCluster that ``tyre-wave campaign`` and ``fit --starts`` start themselves.

Imported only by :func:`tyre_wave_ros.campaign.engine.dask_client` (it imports
``distributed``).  When such a cluster is closed (the end of a campaign,
Ctrl-C, SIGTERM), a worker's periodic heartbeat can be in flight while the
scheduler goes away, and the worker logs ``Failed to communicate with
scheduler during heartbeat.`` at ERROR level with a three-part traceback on
the user's terminal (a race inside distributed: dask/distributed#7891;
distributed 2026.8.0 here; seen once in our test of a SIGTERM during a
campaign, on 15 December 2026).  The scheduler of these clusters lives in
the CLI's own process, so a worker that cannot reach it means that process
is shutting down: :class:`QuietHeartbeatAtShutdown` drops that one log
record on the cluster's workers and nothing else.  Clusters started with
``dask scheduler``/``dask worker`` (``--scheduler``) are not ours and are
left as they are.
"""

from __future__ import annotations

import logging
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

__all__ = ['HEARTBEAT_FAILURE', 'QuietHeartbeatAtShutdown', 'installed', 'keep_record']

#: The message distributed's worker logs when a heartbeat cannot reach the scheduler.
HEARTBEAT_FAILURE = 'Failed to communicate with scheduler during heartbeat.'
#: The logger it logs to.
WORKER_LOGGER = 'distributed.worker'


def keep_record(record: logging.LogRecord) -> bool:
    """Return False (drop) for the heartbeat failure :data:`HEARTBEAT_FAILURE`, True for every other record."""
    return not (record.name == WORKER_LOGGER and record.getMessage() == HEARTBEAT_FAILURE)


class QuietHeartbeatAtShutdown(WorkerPlugin):
    """Install :func:`keep_record` on the worker's logger (once; also on workers that join or are restarted later)."""

    name = 'tyre-wave-quiet-heartbeat-at-shutdown'

    def setup(self, worker: Any) -> None:  # noqa: D102 (WorkerPlugin API)
        logger = logging.getLogger(WORKER_LOGGER)
        if keep_record not in logger.filters:
            logger.addFilter(keep_record)


def installed() -> bool:
    """Return True if this process's worker logger has the filter (``Client.run(installed)`` asks each worker)."""
    return keep_record in logging.getLogger(WORKER_LOGGER).filters
