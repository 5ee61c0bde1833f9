"""Calling ``get_dynamic_stiffness`` from a client: the request sent again when its answer is lost.

With Fast DDS a server drops its answer when, 100 ms after the request
arrived, it has not yet discovered the client's reader of answers (rclpy then
warns ``failed to send response (timeout)`` in the server's log and the client
waits for ever). A client that calls as soon as ``service_is_ready()`` is true
meets that when discovery is slow, on a loaded machine: the client's view of
the match is its own, not the server's. The node's requests are idempotent
(a repeated grid is answered from its cache), so :func:`call_until_answered`
sends the request again after 1 s without an answer, then after 2, 4, ... s,
and keeps the first answer. ``tyre-wave call-stiffness`` and the reading
subcommands of ``tyre-wave param`` use it; so can an analysis node of your own
(see docs/node.md, Calling the service).

Only for requests that may be served twice: never for a lifecycle transition;
``tyre-wave param set`` sends once too (a change is applied, logged and its
caches dropped each time it arrives).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

__all__ = ['FIRST_RESEND_S', 'call_until_answered', 'resend_until_answered']

#: Seconds without an answer before the request is sent again; the wait doubles after each resend.
FIRST_RESEND_S = 1.0


def resend_until_answered(executor: Any, send: Callable[[], Any], deadline: float,
                          first_resend_s: float = FIRST_RESEND_S,
                          forget: Callable[[Any], None] | None = None) -> Any | None:
    """Return the first answer of the futures ``send()`` returns, sent again while unanswered; ``None`` at ``deadline``.

    ``executor`` spins the client's node (rclpy ``spin_once``); ``deadline`` is
    monotonic. ``forget``, if given, is called with every future still pending
    at the end (``Client.remove_pending_request``), so that rclpy drops a late
    answer rather than keeping it.
    """
    if not first_resend_s > 0:
        raise ValueError(f'first_resend_s must be > 0 s, got {first_resend_s!r}')
    pending: list[Any] = []
    wait_s = first_resend_s
    try:
        while True:
            pending.append(send())
            resend_at = min(deadline, time.monotonic() + wait_s)
            while not any(f.done() for f in pending):
                remaining = resend_at - time.monotonic()
                if remaining <= 0:
                    break
                executor.spin_once(timeout_sec=min(0.05, remaining))
            answered = next((f for f in pending if f.done()), None)
            if answered is not None:
                return answered.result()
            if time.monotonic() >= deadline:
                return None
            wait_s *= 2
    finally:
        if forget is not None:
            for future in pending:
                if not future.done():
                    forget(future)


def call_until_answered(executor: Any, client: Any, request: Any, deadline: float,
                        first_resend_s: float = FIRST_RESEND_S) -> Any | None:
    """Return the first answer of ``client`` to ``request`` (sent again while unanswered), or ``None`` at ``deadline``.

    :func:`resend_until_answered` with ``client.call_async(request)``; the
    requests still pending at the end are removed from the client.
    """
    return resend_until_answered(executor, lambda: client.call_async(request), deadline, first_resend_s,
                                 client.remove_pending_request)
