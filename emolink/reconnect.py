"""``ReconnectingClient``: the connection life that Sender and Receiver share.

Connect, run a session, and on any failure wait a jittered exponential backoff and connect
again, until ``close()``. A permanent refusal (the hub's ERROR AUTH, VERSION or BAD_FIELD, HTTP
401/403, a bad URL) ends the life instead: retrying could not help. ``state`` says where the
client is, ``reason`` says why in words. Subclasses write ``_session(ws)`` and call
``_joined()`` once the hub has welcomed them.
"""

from __future__ import annotations

import asyncio
import contextlib
import enum
import logging
import random
from collections.abc import Iterator
from ssl import SSLContext

from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, InvalidHandshake, InvalidStatus, InvalidURI

from .errors import EmolinkError, WireError
from .protocol import MAX_HUB_MESSAGE_BYTES, ErrorCode

log = logging.getLogger("emolink.client")

BACKOFF_FIRST_S = 0.25
BACKOFF_MAX_S = 10.0
CONNECT_TIMEOUT_S = 5.0

# Refusals that the same HELLO would get again: the client stops and says why.
PERMANENT_CODES = frozenset({ErrorCode.AUTH, ErrorCode.VERSION, ErrorCode.BAD_FIELD})
PERMANENT_HTTP = frozenset({400, 401, 403, 404})


class ClientState(enum.Enum):
    CONNECTING = "connecting"
    JOINED = "joined"
    BACKOFF = "reconnecting"        # waiting before the next attempt
    REFUSED = "refused"             # a permanent refusal: no more attempts
    CLOSED = "closed"               # close() was called


class RefusedError(EmolinkError):
    """The hub refused this client for good; the message is the reason in words."""


def backoff_delays(first: float = BACKOFF_FIRST_S, cap: float = BACKOFF_MAX_S,
                   rng: random.Random | None = None) -> Iterator[float]:
    """Jittered exponential backoff: each delay uniform in [d/2, d], d doubling up to ``cap``."""
    rng = rng or random.Random()
    d = first
    while True:
        yield rng.uniform(d / 2, d)
        d = min(d * 2, cap)


def describe(exc: BaseException) -> str:
    """A failure to connect or to stay connected, in words for a status line."""
    if isinstance(exc, WireError):
        try:
            name = ErrorCode(exc.code).name
        except ValueError:
            name = str(exc.code)
        return f"{exc} ({name})"
    if isinstance(exc, InvalidStatus):
        body = exc.response.body.decode("utf-8", "replace").strip().splitlines()
        return f"hub answered HTTP {exc.response.status_code}" + (f": {body[0]}" if body else "")
    if isinstance(exc, InvalidURI):
        return f"bad hub URL: {exc}"
    if isinstance(exc, ConnectionClosed):
        rcvd = exc.rcvd
        if rcvd is None:
            return "connection lost"
        return f"hub closed the connection ({rcvd.code}{' ' + rcvd.reason if rcvd.reason else ''})"
    if isinstance(exc, TimeoutError):
        return "timed out"
    if isinstance(exc, OSError):
        return f"cannot reach the hub: {exc.strerror or exc}"
    return str(exc) or type(exc).__name__


def is_permanent(exc: BaseException) -> bool:
    if isinstance(exc, WireError):
        return exc.code in PERMANENT_CODES
    if isinstance(exc, InvalidStatus):
        return exc.response.status_code in PERMANENT_HTTP
    return isinstance(exc, InvalidURI)


class ReconnectingClient:
    """Use as ``async with Client(...) as c:`` or ``c.start()`` ... ``await c.close()``."""

    def __init__(self, url: str, ssl: SSLContext | None = None) -> None:
        self.url = url
        self.ssl = ssl                      # None: the default context for wss://
        self.connected = asyncio.Event()    # set while joined
        self.state = ClientState.CONNECTING
        self.reason: str | None = None      # why the last attempt failed, in words
        self.reconnects = 0
        self._ended = asyncio.Event()       # refused or closed
        self._ws: ClientConnection | None = None
        self._task: asyncio.Task[None] | None = None
        self._delays = backoff_delays()

    @property
    def refused(self) -> bool:
        return self.state is ClientState.REFUSED

    async def __aenter__(self) -> ReconnectingClient:
        self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    def start(self) -> None:
        if self._task is None:
            self._task = asyncio.create_task(self._run())

    async def wait_connected(self, timeout: float = CONNECT_TIMEOUT_S) -> None:
        """Return once joined; RefusedError on a permanent refusal, TimeoutError after
        ``timeout`` seconds (``reason`` then says what went wrong)."""
        joined = asyncio.ensure_future(self.connected.wait())
        ended = asyncio.ensure_future(self._ended.wait())
        try:
            await asyncio.wait([joined, ended], timeout=timeout,
                               return_when=asyncio.FIRST_COMPLETED)
        finally:
            joined.cancel()
            ended.cancel()
        if self.connected.is_set():
            return
        if self.refused:
            raise RefusedError(self.reason or "refused by the hub")
        raise TimeoutError(self.reason or "not joined yet")

    async def close(self) -> None:
        self.state = ClientState.CLOSED
        self._ended.set()
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._task

    async def _session(self, ws: ClientConnection) -> None:
        raise NotImplementedError

    def _joined(self) -> None:
        """The hub welcomed us: the backoff starts over after the next failure."""
        self.state = ClientState.JOINED
        self.reason = None
        self._delays = backoff_delays()
        self.connected.set()

    async def _run(self) -> None:
        while self.state is not ClientState.CLOSED:
            self.state = ClientState.CONNECTING
            try:
                async with connect(self.url, compression=None, max_size=MAX_HUB_MESSAGE_BYTES,
                                   open_timeout=CONNECT_TIMEOUT_S, ssl=self.ssl) as ws:
                    self._ws = ws
                    await self._session(ws)
                    self.reason = "the hub closed the connection"
            except (OSError, ConnectionClosed, InvalidHandshake, InvalidURI, TimeoutError,
                    EmolinkError) as exc:
                self.reason = describe(exc)
                log.debug("%s: %s", type(self).__name__, self.reason)
                if is_permanent(exc):
                    log.warning("%s refused: %s", type(self).__name__, self.reason)
                    self.state = ClientState.REFUSED
                    self._ended.set()
            finally:
                self._ws = None
                self.connected.clear()
            if self.state in (ClientState.CLOSED, ClientState.REFUSED):
                break
            self.state = ClientState.BACKOFF
            self.reconnects += 1
            await asyncio.sleep(next(self._delays))
