"""The dashboard probe of ``campaign`` (campaign/engine.py ``_serves``): a slow page is a served page.

Bokeh renders its first dashboard page slowly on a loaded machine; a scheduler started with ``--no-dashboard``
answers 404 at once, and a closed port refuses. The campaign line said "not available" for a slow dashboard.
"""

from __future__ import annotations

import http.server
import socket
import threading
import time
from collections.abc import Iterator

import pytest

from tyre_wave_ros.campaign.engine import _serves


def _handler(status: int, delay_s: float) -> type[http.server.BaseHTTPRequestHandler]:
    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:  # noqa: N802 - the http.server API
            time.sleep(delay_s)
            self.send_response(status)
            self.end_headers()

        def log_message(self, *args: object) -> None:
            pass

    return Handler


@pytest.fixture()
def server(request) -> Iterator[str]:
    status, delay_s = request.param
    httpd = http.server.ThreadingHTTPServer(('127.0.0.1', 0), _handler(status, delay_s))
    httpd.daemon_threads = True
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield f'http://127.0.0.1:{httpd.server_address[1]}/status'
    finally:
        httpd.shutdown()
        httpd.server_close()


@pytest.mark.parametrize(('server', 'served'), [((200, 0.0), True), ((404, 0.0), False), ((200, 4.0), True)],
                         indirect=['server'], ids=['page', 'no_dashboard', 'slow_page'])
def test_the_probe_tells_a_dashboard_from_none(server, served):
    assert _serves(server) is served


def test_a_closed_port_serves_nothing():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]
    assert _serves(f'http://127.0.0.1:{port}/status') is False
