"""What an operator's tools talk to: ``/healthz``, ``/metrics``, and the graceful drain.

``HubOps.http`` runs first in ``Hub.process_request``: it answers the two endpoints and, while
the hub drains, refuses websocket handshakes with HTTP 503. The drain (SIGTERM, or ``drain()``)
keeps the port open so a load balancer sees ``/healthz`` turn 503, and closes every client with
1012 (service restart), spread evenly over the window, so they come back elsewhere a few at a time
rather than all at once.
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import logging
import signal
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from http import HTTPStatus
from typing import Protocol
from urllib.parse import SplitResult, urlsplit

from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.datastructures import Headers
from websockets.http11 import Request, Response

from ..web.hook import is_upgrade
from .config import HubConfig
from .httphead import TEXT, response_fields

log = logging.getLogger("emolink.hub")

HEALTH_PATH = "/healthz"
METRICS_PATH = "/metrics"
# Clients are closed over the first this much of the drain window; the rest leaves time for
# their reconnections (the clients' jitter, RESTART_JITTER_S in reconnect.py) to land elsewhere.
DRAIN_CLOSE_SHARE = 0.8
RESTART_REASON = "service restart"
DRAIN_POLL_S = 0.05              # after the last close, how often to look for connections left


def http_response(status: int, body: bytes | str, content_type: str = TEXT,
                  extra: list[tuple[str, str]] | None = None) -> Response:
    """A complete HTTP response that closes the connection and is never cached (the fields of
    ``httphead.response_fields``, as websockets' ``Response``)."""
    data = (body + "\n").encode() if isinstance(body, str) else body
    headers = Headers(response_fields(data, content_type, extra or ()))
    return Response(status, HTTPStatus(status).phrase, headers, data)


def split_target(target: str) -> SplitResult | None:
    """A request target split into its parts; None if it does not parse (``http://[``):
    the hub's routes all go through it (the web app's own lookup in ``web/static.py`` catches
    its ValueError too), so a malformed target is a 400, never a traceback."""
    try:
        return urlsplit(target)
    except ValueError:
        return None


@dataclass
class DrainReport:
    """What a drain did: how many clients it closed, and when (seconds after it began)."""

    window: float
    closed: int = 0
    times: list[float] = field(default_factory=list)


class Restartable(Protocol):
    def restart(self) -> bool: ...


class OpsHost(Protocol):
    """What the operator's side needs of a hub."""

    config: HubConfig
    health_problem: str | None

    @property
    def connections(self) -> Mapping[int, Restartable]: ...


class HubOps:
    """The health, metrics and drain state of one hub."""

    def __init__(self, hub: OpsHost, render_metrics: Callable[[], bytes]) -> None:
        self.hub = hub
        self.render_metrics = render_metrics
        self.draining = False
        self.drained: DrainReport | None = None
        self._listener: Server | None = None

    # -- health and metrics ----------------------------------------------------------------------

    def health(self) -> tuple[int, str]:
        """(200, "ok") while serving; (503, why) while draining or while ``hub.health_problem``
        (set by a cluster hub that lost its backplane, say) says what is wrong."""
        if self.draining:
            return 503, "draining: this hub is shutting down, connect to another"
        problem = self.hub.health_problem
        if problem:
            return 503, f"unhealthy: {problem}"
        return 200, "ok"

    def http(self, request: Request) -> Response | None:
        """The answer to ``request`` if it is ours (an endpoint, or a handshake while draining);
        None to let the hub go on (the web app, or the websocket upgrade)."""
        target = split_target(request.path)
        if target is None:
            return http_response(400, "bad request target")
        path = target.path
        cfg = self.hub.config
        if is_upgrade(request):
            if self.draining:
                return http_response(503, "hub draining, connect to another")
            return None
        if path == HEALTH_PATH and cfg.health:
            return self._health()
        if path == METRICS_PATH and cfg.metrics and not cfg.metrics_listen:
            return self._metrics(request)
        return None

    def _health(self) -> Response:
        status, text = self.health()
        return http_response(status, text)

    def _metrics(self, request: Request) -> Response:
        token = self.hub.config.metrics_token
        if token:
            given = request.headers.get("Authorization", "")
            if not hmac.compare_digest(given.encode(), f"Bearer {token}".encode()):
                return http_response(401, "metrics need a bearer token",
                                     extra=[("WWW-Authenticate", 'Bearer realm="metrics"')])
        from prometheus_client import CONTENT_TYPE_LATEST

        return http_response(200, self.render_metrics(), CONTENT_TYPE_LATEST)

    def _listener_request(self, ws: ServerConnection, request: Request) -> Response:
        target = split_target(request.path)
        if target is None:
            return http_response(400, "bad request target")
        path = target.path
        if path == METRICS_PATH and not is_upgrade(request):
            return self._metrics(request)
        if path == HEALTH_PATH and self.hub.config.health and not is_upgrade(request):
            return self._health()
        return http_response(404, "not found")

    async def start(self) -> None:
        """Open the separate metrics address (``metrics_listen``), if one is configured."""
        cfg = self.hub.config
        if not (cfg.metrics and cfg.metrics_listen):
            return
        host, _, port = cfg.metrics_listen.rpartition(":")

        async def never(ws: ServerConnection) -> None:   # every request is answered over HTTP
            return None

        self._listener = await serve(never, host or "127.0.0.1", int(port),
                                     process_request=self._listener_request)

    async def stop(self) -> None:
        if self._listener is not None:
            self._listener.close()
            await self._listener.wait_closed()
            self._listener = None

    @property
    def metrics_port(self) -> int | None:
        """The port of the metrics address (useful when it was given as port 0)."""
        if self._listener is None:
            return None
        return int(self._listener.sockets[0].getsockname()[1])

    # -- the drain -------------------------------------------------------------------------------

    async def drain(self, seconds: float) -> DrainReport:
        """Stop accepting, turn ``/healthz`` 503, and close every connection with 1012, evenly
        over the first ``DRAIN_CLOSE_SHARE`` of ``seconds``; return when the window is over or
        every connection is gone, whichever comes first."""
        self.draining = True
        report = self.drained = DrainReport(seconds)
        conns = list(self.hub.connections.values())
        log.info("draining %d connections over %.1f s", len(conns), seconds,
                 extra={"event": "drain", "reason": RESTART_REASON})
        t0 = time.monotonic()
        span = seconds * DRAIN_CLOSE_SHARE
        for k, conn in enumerate(conns):
            due = t0 + span * k / max(len(conns), 1)
            await asyncio.sleep(max(0.0, due - time.monotonic()))
            if conn.restart():
                report.closed += 1
                report.times.append(time.monotonic() - t0)
        end = t0 + seconds
        while self.hub.connections and time.monotonic() < end:
            await asyncio.sleep(min(DRAIN_POLL_S, max(0.0, end - time.monotonic())))
        log.info("drained %d connections", report.closed,
                 extra={"event": "drained", "reason": RESTART_REASON})
        return report

    async def run_until_signalled(self) -> None:
        """Serve until SIGINT (stop now) or SIGTERM (drain for ``drain_seconds``, then stop;
        a SIGINT during the drain cuts it short)."""
        loop = asyncio.get_running_loop()
        stop, term = asyncio.Event(), asyncio.Event()
        loop.add_signal_handler(signal.SIGINT, stop.set)
        loop.add_signal_handler(signal.SIGTERM, term.set)
        try:
            await first_of(stop.wait(), term.wait())
            seconds = self.hub.config.drain_seconds
            if term.is_set() and not stop.is_set() and seconds > 0:
                await first_of(self.drain(seconds), stop.wait())
        finally:
            for sig in (signal.SIGINT, signal.SIGTERM):
                loop.remove_signal_handler(sig)


async def first_of(*coros: object) -> None:
    """Wait until the first of ``coros`` is done; cancel the others."""
    tasks = [asyncio.ensure_future(c) for c in coros]  # type: ignore[call-overload]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for t in tasks:
            t.cancel()
        for t in tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await t
