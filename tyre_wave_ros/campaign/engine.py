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

__all__ = ['EngineError', 'check_scheduler_address', 'check_workers', 'cpu_count', 'dashboard_line', 'dask_client',
           'max_local_workers', 'probe_scheduler']

#: Seconds to wait for the scheduler to answer and for the first worker to join.
CONNECT_TIMEOUT_S = 30.0
#: Seconds :func:`probe_scheduler` waits for a TCP connection and then for the scheduler's handshake.
PROBE_TIMEOUT_S = 5.0
#: Local worker processes allowed per CPU: one task per CPU is the fastest; more only queue for the CPUs
#: (and each is a Python process of its own to start and hold in memory).
MAX_WORKERS_PER_CPU = 2
#: Largest first message of the probe, bytes (a Dask handshake is about a hundred).
_MAX_HANDSHAKE_BYTES = 1 << 20
_ADDRESS = re.compile(r'^(tcp|tls|inproc|ucx|ws|wss)://\S+$')
_HOST_PORT = re.compile(r'^(?P<host>\[[^\]]*\]|[^:/\[\]]+)(?::(?P<port>[^/]*))?/?$')


class EngineError(TyreWaveError):
    """The cluster cannot be used: unreachable scheduler, no worker, a worker that cannot see the inputs."""


def cpu_count() -> int:
    """Return the CPUs this process may use (the default number of local workers)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # not on Linux
        return max(os.cpu_count() or 1, 1)


def max_local_workers() -> int:
    """Return the most local worker processes allowed: :data:`MAX_WORKERS_PER_CPU` per CPU of this process."""
    return MAX_WORKERS_PER_CPU * cpu_count()


def _host_port(address: str) -> tuple[str, int] | None:
    """Return ``(host, port)`` of a ``tcp://`` or ``tls://`` address (port 8786 if none), None for other protocols.

    Raises
    ------
    EngineError
        No host, or a port that is not a whole number from 1 to 65535.
    """
    protocol, _, rest = address.partition('://')
    if protocol not in ('tcp', 'tls'):
        return None
    match = _HOST_PORT.match(rest)
    if match is None:
        raise EngineError(f'--scheduler {address!r}: expected a Dask scheduler address such as tcp://host:8786')
    host, port = match['host'].strip('[]'), match['port']
    if port is None or port == '':
        return host, 8786
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        raise EngineError(f'--scheduler {address!r}: port {port!r} is not a port number (1 to 65535); expected an '
                          'address such as tcp://host:8786')
    return host, int(port)


def check_scheduler_address(address: str) -> str:
    """Return ``address`` if it is a Dask scheduler address (``tcp://host:port`` ...), else raise EngineError.

    Only the form is checked (no network): the protocol, and for ``tcp://``
    and ``tls://`` a host and a port from 1 to 65535.
    """
    if not _ADDRESS.match(address):
        raise EngineError(f'--scheduler {address!r}: expected a Dask scheduler address such as tcp://host:8786')
    _host_port(address)
    return address


def probe_scheduler(address: str, timeout_s: float | None = None) -> None:
    """Check that a Dask scheduler answers at a ``tcp://`` ``address``, within ``timeout_s`` (:data:`PROBE_TIMEOUT_S`).

    A plain socket connects and reads the first message, which a Dask
    scheduler sends at once (its handshake: an 8-byte length, then a small
    msgpack frame naming ``pickle-protocol``); the probe answers with the same
    handshake, as a Dask client would, and closes.  So a wrong address is named
    within seconds, with what is wrong: no such host, nothing listening, or
    something that is not a Dask scheduler (a dashboard's HTTP port, another
    service) - where Dask's client would wait :data:`CONNECT_TIMEOUT_S`, or
    take a stranger's first bytes for the length of a message and run out of
    memory.  Other protocols (``tls://`` among them) are left to Dask.

    Raises
    ------
    EngineError
        One line: the address and what is wrong with it.
    """
    import socket
    import struct
    import time

    target = _host_port(check_scheduler_address(address))
    if target is None or not address.startswith('tcp://'):
        return
    host, port = target
    timeout_s = PROBE_TIMEOUT_S if timeout_s is None else timeout_s
    where = f'cannot connect to the Dask scheduler at {address}'
    try:
        sock = socket.create_connection((host, port), timeout=timeout_s)
    except socket.gaierror as exc:
        raise EngineError(f'{where}: the host {host!r} is unknown ({exc.strerror or exc})') from None
    except TimeoutError:
        raise EngineError(f'{where}: no answer to the connection within {timeout_s:g} s (a wrong host, or a '
                          'firewall)') from None
    except OSError as exc:
        raise EngineError(f'{where}: nothing listens on {host} port {port} ({exc.strerror or exc})') from None
    not_dask = f'{address} is not a Dask scheduler'
    with sock:
        deadline = time.monotonic() + timeout_s
        data = b''
        try:
            while len(data) < 8 or len(data) < 8 + struct.unpack('<Q', data[:8])[0]:
                if len(data) >= 8 and struct.unpack('<Q', data[:8])[0] > _MAX_HANDSHAKE_BYTES:
                    raise EngineError(f'{not_dask}: it answered {data[:16]!r}..., not a Dask handshake (is it '
                                      'another service?)')
                sock.settimeout(max(deadline - time.monotonic(), 1e-3))
                chunk = sock.recv(65536)
                if not chunk:
                    raise EngineError(f'{not_dask}: it closed the connection without a Dask handshake')
                data += chunk
        except TimeoutError:
            raise EngineError(f'{not_dask}: something listens there but sent no Dask handshake within '
                              f'{timeout_s:g} s (the dashboard port, 8787, or another service?)') from None
        except OSError as exc:
            raise EngineError(f'{where}: the connection failed ({exc.strerror or exc})') from None
        handshake = data[:8 + struct.unpack('<Q', data[:8])[0]]
        if b'pickle-protocol' not in handshake:
            raise EngineError(f'{not_dask}: it answered {data[:16]!r}..., not a Dask handshake')
        try:
            sock.sendall(handshake)        # what the scheduler sent: a valid handshake, so it closes quietly
        except OSError:
            pass


#: Modules every local worker process starts with (imported once, in the fork server the workers are forked from).
WORKER_PRELOAD = ('distributed', 'tyre_wave_ros.campaign.bags')


def _fork_server(preload: Sequence[str]) -> None:
    """Start the server process that local workers are forked from, importing ``preload`` once (if not running).

    Spawned workers each import Dask, numpy and the package anew (the largest
    part of a short campaign); forked from a server that imported them, they
    start warm.  It is started before this process imports Dask itself, so that
    the two imports overlap; it serves this process's later clusters too, and
    a worker restarted after a crash.  A module that cannot be imported there
    is left to the worker (``multiprocessing`` ignores it).
    """
    import multiprocessing
    from multiprocessing import forkserver

    # The context LocalCluster takes with multiprocessing-method 'forkserver' (distributed.utils.get_mp_context):
    # multiprocessing's one fork server, whose preload counts only when it starts.
    multiprocessing.get_context('forkserver').set_forkserver_preload(list(dict.fromkeys([*WORKER_PRELOAD, *preload])))
    forkserver.ensure_running()


@contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None, *,
                dashboard_address: str | None = None, preload: Sequence[str] = ()) -> Iterator[Any]:
    """Yield a ``dask.distributed.Client``: on a new LocalCluster of ``workers`` processes, or on ``scheduler``.

    A LocalCluster's workers are forked from a server process that imported
    :data:`WORKER_PRELOAD` and ``preload`` once (:func:`_fork_server`); it
    serves its dashboard only with a ``dashboard_address`` (``':8787'``: that
    port, or a free one if it is taken), since starting the dashboard costs
    more than a short campaign's tasks; the workers' profiler, which only the
    dashboard shows, runs only then too.

    Raises
    ------
    EngineError
        More local workers than :func:`max_local_workers`; an address that is no Dask scheduler
        (:func:`probe_scheduler`); the scheduler does not answer within :data:`CONNECT_TIMEOUT_S`, or no
        worker joins it in that time.
    """
    local = scheduler is None
    n = workers or cpu_count()
    if local and not 1 <= n <= max_local_workers():
        raise EngineError(f'{n} local workers asked for; allowed: 1 to {max_local_workers()} '
                          f'({MAX_WORKERS_PER_CPU} per CPU, {cpu_count()} CPUs here)')
    if local and importlib.util.find_spec('distributed') is not None:
        _fork_server(preload)
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as exc:      # optional: rosdep has no key for Dask (package.xml)
        raise EngineError(f'this needs dask and distributed, which are not importable here ({exc}); install them '
                          'with pip (README, "On a normal ROS 2 Jazzy install")') from None

    if scheduler is not None:
        probe_scheduler(scheduler)
        try:
            client = Client(scheduler, timeout=f'{CONNECT_TIMEOUT_S}s')
        except (OSError, TimeoutError) as exc:
            raise EngineError(f'cannot connect to the Dask scheduler at {scheduler}: {exc}') from None
        except MemoryError:     # a peer that is not Dask: its first bytes taken for a message length
            raise EngineError(f'{scheduler} is not a Dask scheduler (its first message was no Dask '
                              'handshake)') from None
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
    import dask

    # Kept while the cluster runs, so that a worker restarted after a crash is forked warm too. The workers'
    # statistical profiler (a stack sample of the running task every 10 ms, taken while the task waits for the
    # GIL) only feeds the dashboard: off without one.
    with dask.config.set({'distributed.worker.multiprocessing-method': 'forkserver',
                          'distributed.worker.profile.enabled': dashboard_address is not None}):
        with warnings.catch_warnings():
            # Port 8787 taken (another cluster on this machine): Dask picks a free one, and dashboard_line shows it.
            warnings.filterwarnings('ignore', message='Port .* is already in use', category=UserWarning)
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=dashboard_address, silence_logs=logging.ERROR)
        try:
            client = Client(cluster)
            try:
                from .engine_plugins import QuietHeartbeatAtShutdown

                client.register_plugin(QuietHeartbeatAtShutdown())     # no heartbeat traceback when it closes
                yield client
            finally:
                client.close()
        finally:
            cluster.close()


def _has_bokeh() -> bool:
    return importlib.util.find_spec('bokeh') is not None


def _serves(url: str) -> bool:
    """Whether the dashboard page answers at ``url``.

    A scheduler without a dashboard answers at once (404) or refuses the connection; bokeh renders its first
    page slowly on a loaded machine, so an answer that does not come within the timeout counts as served.
    """
    import urllib.error
    import urllib.request

    try:
        with urllib.request.urlopen(url, timeout=3.0) as answer:   # noqa: S310 (the scheduler's own http URL)
            return answer.status == 200
    except TimeoutError:
        return True
    except urllib.error.URLError as exc:
        return isinstance(exc.reason, TimeoutError)
    except (OSError, ValueError):
        return False


def dashboard_line(client: Any, asked: bool = True) -> str:
    """Return ``dashboard: URL`` if the scheduler serves its dashboard there, else why there is none.

    The scheduler's HTTP server runs even without a dashboard (``dask scheduler
    --no-dashboard``, or no bokeh), so the page itself is asked for.  ``asked=False``:
    a LocalCluster of :func:`dask_client` started without ``dashboard_address``, which
    serves none; nothing is asked then.
    """
    if not asked:
        return 'dashboard: off (--dashboard serves one)'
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
