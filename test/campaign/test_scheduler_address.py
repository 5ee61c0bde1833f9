"""``--scheduler`` names what is wrong with the address, at once: range, host, nothing listening, not Dask.

Before, a port that was not a Dask scheduler's gave "out of memory (ask for
fewer frequencies or messages)" (Dask took the peer's first bytes for the length
of a message), a silent one and ``tcp://127.0.0.1:99999`` a 30 s wait.  The
listeners here are real TCP servers on 127.0.0.1, and the check against a real
``dask scheduler`` shows that a scheduler still passes.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from helpers.bag import make_bag, run_cli
from helpers.outputs import error_line
from tyre_wave_ros.campaign import engine

#: Over 10 s in all: make test leaves it to .ci/run (and make test-all).
pytestmark = pytest.mark.long

#: Seconds within which a wrong address must be named: the probe's wait for a silent peer plus start-up.
PROMPT_S = engine.PROBE_TIMEOUT_S + 15.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


@pytest.fixture
def listener(request) -> Iterator[str]:
    """Serve TCP on 127.0.0.1 as no Dask scheduler does; yield the ``tcp://`` address.

    ``silent`` accepts and says nothing (as an HTTP server waits for a request); ``banner`` greets first, as
    an SSH server does.
    """
    server = socket.socket()
    server.bind(('127.0.0.1', 0))
    server.listen()
    server.settimeout(0.2)
    stop = threading.Event()
    peers = []

    def serve() -> None:
        while not stop.is_set():
            try:
                peer, _ = server.accept()
            except TimeoutError:
                continue
            peers.append(peer)
            if request.param == 'banner':
                peer.sendall(b'SSH-2.0-OpenSSH_9.6p1 Ubuntu-3ubuntu13\r\n')

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield f'tcp://127.0.0.1:{server.getsockname()[1]}'
    finally:
        stop.set()
        thread.join()
        for peer in peers:
            peer.close()
        server.close()


@pytest.fixture(scope='module')
def bag(tmp_path_factory) -> Path:
    return make_bag(tmp_path_factory.mktemp('scheduler') / 'bag', 'sqlite3', messages=3, bins=16)


@pytest.fixture(scope='module')
def measured(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp('scheduler') / 'measured.csv'
    path.write_text('frequency_hz,real,imag\n' + ''.join(f'{f},5e5,1e4\n' for f in (10, 50, 100, 500, 1000)))
    return path


def _timed(*args: str) -> tuple[str, float]:
    start = time.monotonic()
    result = run_cli(*args, timeout=120)
    return error_line(result), time.monotonic() - start


@pytest.mark.long
@pytest.mark.parametrize('listener', ['silent', 'banner'], indirect=True)
def test_a_tcp_server_that_is_not_dask_is_named_so(listener, bag, measured, tmp_path):
    for command in (['campaign', str(bag), '--out', str(tmp_path / 'out')],
                    ['fit', '--measured', 'hub_force_per_displacement', str(measured), '--parameter', 'pressure_pa',
                     '--starts', '2', '--quiet']):
        line, seconds = _timed(*command, '--scheduler', listener)
        assert f'{listener} is not a Dask scheduler' in line, line
        assert 'out of memory' not in line
        assert seconds < PROMPT_S, seconds
    assert not (tmp_path / 'out').exists() or not any((tmp_path / 'out').iterdir())


@pytest.mark.parametrize(('address', 'says'), [
    ('tcp://127.0.0.1:99999', "port '99999' is not a port number (1 to 65535)"),
    ('tcp://127.0.0.1:0', "port '0' is not a port number (1 to 65535)"),
    ('tcp://127.0.0.1:http', "port 'http' is not a port number"),
    ('tcp://no-such-host.invalid:8786', "the host 'no-such-host.invalid' is unknown"),
    (None, 'nothing listens on 127.0.0.1 port'),
])
def test_a_wrong_address_is_named_at_once(address, says, bag, tmp_path):
    address = address or f'tcp://127.0.0.1:{_free_port()}'
    line, seconds = _timed('campaign', str(bag), '--out', str(tmp_path / 'out'), '--scheduler', address)
    assert says in line and address in line, line
    assert seconds < 20.0, seconds           # start-up only: no connection wait


def test_a_real_scheduler_passes_the_probe_quietly(tmp_path):
    port = _free_port()
    proc = subprocess.Popen([str(Path(sys.executable).parent / 'dask'), 'scheduler', '--host', '127.0.0.1', '--port',
                             str(port), '--no-dashboard'], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                engine.probe_scheduler(f'tcp://127.0.0.1:{port}')
                break
            except engine.EngineError as exc:
                assert 'nothing listens' in str(exc) and time.monotonic() < deadline, exc   # still starting
                time.sleep(0.2)
        for _ in range(3):
            engine.probe_scheduler(f'tcp://localhost:{port}')
        from dask.distributed import Client

        with Client(f'tcp://127.0.0.1:{port}', timeout='30s') as client:    # the probes left it serving
            assert client.scheduler_info()['address'] == f'tcp://127.0.0.1:{port}'
    finally:
        proc.terminate()
        log, _ = proc.communicate(timeout=30)
    assert 'closed before handshake' not in log and 'Traceback' not in log, log
