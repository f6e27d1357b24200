"""``ReconnectingClient``: the connection life that Sender and Receiver share.

Connect, run a session, and on any failure wait a jittered exponential backoff and connect
again, until ``close()``. Subclasses write ``_session(ws)``.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import random
from collections.abc import Iterator
from ssl import SSLContext

from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, InvalidHandshake, InvalidURI

from .errors import EmolinkError
from .protocol import MAX_HUB_MESSAGE_BYTES

log = logging.getLogger("emolink.client")

BACKOFF_FIRST_S = 0.25
BACKOFF_MAX_S = 10.0
CONNECT_TIMEOUT_S = 5.0


def backoff_delays(first: float = BACKOFF_FIRST_S, cap: float = BACKOFF_MAX_S,
                   rng: random.Random | None = None) -> Iterator[float]:
    """Jittered exponential backoff: each delay uniform in [d/2, d], d doubling up to ``cap``."""
    rng = rng or random.Random()
    d = first
    while True:
        yield rng.uniform(d / 2, d)
        d = min(d * 2, cap)


class ReconnectingClient:
    """Use as ``async with Client(...) as c:`` or ``c.start()`` ... ``await c.close()``."""

    def __init__(self, url: str, ssl: SSLContext | None = None) -> None:
        self.url = url
        self.ssl = ssl                      # None: the default context for wss://
        self.connected = asyncio.Event()
        self.reconnects = 0
        self._ws: ClientConnection | None = None
        self._task: asyncio.Task[None] | None = None
        self._closing = False

    async def __aenter__(self) -> ReconnectingClient:
        self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    def start(self) -> None:
        if self._task is None:
            self._task = asyncio.create_task(self._run())

    async def wait_connected(self, timeout: float = CONNECT_TIMEOUT_S) -> None:
        await asyncio.wait_for(self.connected.wait(), timeout)

    async def close(self) -> None:
        self._closing = True
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._task

    async def _session(self, ws: ClientConnection) -> None:
        raise NotImplementedError

    async def _run(self) -> None:
        delays = backoff_delays()
        while not self._closing:
            try:
                async with connect(self.url, compression=None, max_size=MAX_HUB_MESSAGE_BYTES,
                                   open_timeout=CONNECT_TIMEOUT_S, ssl=self.ssl) as ws:
                    self._ws = ws
                    await self._session(ws)
                    delays = backoff_delays()
            except (OSError, ConnectionClosed, InvalidHandshake, InvalidURI, TimeoutError,
                    EmolinkError) as exc:
                log.debug("%s: %s", type(self).__name__, exc)
            finally:
                self._ws = None
                self.connected.clear()
            if self._closing:
                break
            self.reconnects += 1
            await asyncio.sleep(next(delays))
