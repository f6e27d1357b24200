"""``ReconnectingClient``: the asyncio shell around ``ClientCore``, shared by Sender, Receiver and
the recorder.

It connects, runs a session, feeds the core every message (``_messages``) and the time, does what
the core answers (ping, drop a silent socket), and on the end of a connection waits the delay the
core chose and connects again, until ``close()``; the rules themselves are ``clientcore``'s.
``state`` says where the client is, ``reason`` says why in words. Subclasses write
``_session(ws)``, read the hub through ``self._messages(ws)`` and call ``_joined()`` once the hub
has welcomed them.

An unexpected exception (a bug, a callback that raised) ends the client: it is logged with its
traceback, ``state`` becomes FAILED with the reason, and ``wait_connected()`` and ``close()``
raise ``ClientFailedError`` from it, so it cannot pass unseen.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import random
import time
from collections.abc import AsyncIterator, Iterator, Sequence
from dataclasses import replace
from ssl import SSLContext

from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, InvalidHandshake, InvalidStatus, InvalidURI

from .clientcore import (
    BACKOFF_FIRST_S,
    BACKOFF_MAX_S,
    ENDED,
    PERMANENT_CODES,
    PERMANENT_HTTP,
    RESTART_JITTER_S,
    TAKEN_OVER_REASON,
    Action,
    ClientCore,
    ClientState,
    Ending,
    Timing,
)
from .errors import EmolinkError, WireError
from .protocol import MAX_HUB_MESSAGE_BYTES, CloseCode, ErrorCode, Welcome

log = logging.getLogger("emolink.client")
# websockets logs every frame's bytes at DEBUG: a HELLO's token and resume secret among them.
# Our connections log through this logger, which never goes below INFO, whatever the root level.
wire_log = logging.getLogger("emolink.client.websockets")
wire_log.setLevel(logging.INFO)

CONNECT_TIMEOUT_S = 5.0     # how long wait_connected() waits by default
CLOSE_TIMEOUT_S = 2.0       # a close frame the hub does not answer: the socket is cut after this
STALLED_CLOSE = CloseCode.STALLED   # the close of a silent link: the hub holds the seat
TAKEN_OVER_WORDS = ("another connection took this participant's seat with its resume secret "
                    "(the same client started twice?): stopped")

__all__ = [
    "BACKOFF_FIRST_S", "BACKOFF_MAX_S", "CONNECT_TIMEOUT_S", "PERMANENT_CODES", "PERMANENT_HTTP",
    "RESTART_JITTER_S", "TAKEN_OVER_REASON", "TAKEN_OVER_WORDS", "ClientFailedError",
    "ClientState", "ReconnectingClient", "RefusedError", "StalledError", "Timing",
    "backoff_delays", "closed_for_restart", "describe", "ending_of", "is_permanent",
    "taken_over_words",
]


class RefusedError(EmolinkError):
    """The hub refused this client for good; the message is the reason in words."""


class ClientFailedError(EmolinkError):
    """The client's task ended on an unexpected exception (its ``__cause__``)."""


class StalledError(EmolinkError):
    """Nothing was heard from the hub for ``reconnect_after`` seconds: the socket was dropped."""


def backoff_delays(first: float = BACKOFF_FIRST_S, cap: float = BACKOFF_MAX_S,
                   rng: random.Random | None = None) -> Iterator[float]:
    """Jittered exponential backoff: each delay uniform in [d/2, d], d doubling up to ``cap``
    (the delays ``ClientCore`` hands out after consecutive failures)."""
    core = ClientCore(Timing(backoff_first=first, backoff_max=max(first, cap)), rng)
    while True:
        delay = core.ended(0.0, Ending("failed"))
        assert delay is not None
        yield delay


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


def ending_of(exc: BaseException, close_code: int | None = None,
              close_reason: str | None = None) -> Ending:
    """The data the core decides on, read off a failure (``close_code`` and ``close_reason``:
    the socket's own)."""
    rcvd = exc.rcvd if isinstance(exc, ConnectionClosed) else None
    ending = Ending(describe(exc),
                    error_code=exc.code if isinstance(exc, WireError) else None,
                    http_status=(exc.response.status_code if isinstance(exc, InvalidStatus)
                                 else None),
                    close_code=rcvd.code if rcvd is not None else close_code,
                    close_reason=rcvd.reason if rcvd is not None else close_reason,
                    bad_url=isinstance(exc, InvalidURI),
                    stalled=isinstance(exc, StalledError))
    return taken_over_words(ending)


def taken_over_words(ending: Ending) -> Ending:
    """A seat taken over (the hub's 1000 "resumed on a newer connection") says so in words."""
    return replace(ending, reason=TAKEN_OVER_WORDS) if ending.taken_over else ending


def closed_for_restart(exc: BaseException) -> bool:
    """Whether the hub closed the connection with 1012 (service restart)."""
    return ending_of(exc).close_code == CloseCode.SERVICE_RESTART


def is_permanent(exc: BaseException) -> bool:
    return ending_of(exc).permanent


# What ends one connection and is retried (or refused for good); anything else is a bug: FAILED.
EXPECTED = (OSError, ConnectionClosed, InvalidHandshake, InvalidURI, TimeoutError, EmolinkError)


class ReconnectingClient:
    """Use as ``async with Client(...) as c:`` or ``c.start()`` ... ``await c.close()``."""

    def __init__(self, url: str | Sequence[str], ssl: SSLContext | None = None,
                 timing: Timing | None = None, *, resume: bool = False) -> None:
        # Several URLs (hubs behind no balancer): the next one after a failure or a 1012.
        self.urls = [url] if isinstance(url, str) else list(url)
        if not self.urls:
            raise ValueError("no hub URL")
        self.url = self.urls[0]
        self.ssl = ssl                      # None: the default context for wss://
        self.core = ClientCore(timing, resume=resume)   # resume: a sender's secret
        self.connected = asyncio.Event()    # set while joined (stalled included)
        self.failure: BaseException | None = None   # what ended the client, when FAILED
        self._ended = asyncio.Event()       # refused, failed or closed
        self._rearm = asyncio.Event()       # the core's deadlines moved: recompute the sleep
        self._ws: ClientConnection | None = None
        self._task: asyncio.Task[None] | None = None
        self._closing: set[asyncio.Task[None]] = set()   # sockets dropped for silence

    # The core's view, for status lines and tests.
    @property
    def state(self) -> ClientState:
        return self.core.state

    @property
    def reason(self) -> str | None:
        return self.core.reason

    @property
    def reconnects(self) -> int:
        return self.core.reconnects

    @property
    def restarts(self) -> int:
        return self.core.restarts

    @property
    def refused(self) -> bool:
        return self.core.state is ClientState.REFUSED

    @property
    def closed(self) -> bool:
        """Over for good without a refusal: ``close()``, or a host ended the class (``reason``
        then says "the class has ended")."""
        return self.core.state is ClientState.CLOSED

    @property
    def stalled(self) -> bool:
        """Joined, but nothing heard for ``stall_after`` seconds (a grid dims and says so)."""
        return self.core.state is ClientState.STALLED

    async def __aenter__(self) -> ReconnectingClient:
        self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    def start(self) -> None:
        if self._task is None:
            self._task = asyncio.create_task(self._run())

    async def wait_connected(self, timeout: float = CONNECT_TIMEOUT_S) -> None:
        """Return once joined; RefusedError on a permanent refusal, ClientFailedError if the
        client failed, TimeoutError after ``timeout`` seconds (``reason`` then says why)."""
        joined = asyncio.ensure_future(self.connected.wait())
        ended = asyncio.ensure_future(self._ended.wait())
        try:
            await asyncio.wait([joined, ended], timeout=timeout,
                               return_when=asyncio.FIRST_COMPLETED)
        finally:
            joined.cancel()
            ended.cancel()
        self._raise_failure()
        if self.connected.is_set():
            return
        if self.refused:
            raise RefusedError(self.reason or "refused by the hub")
        raise TimeoutError(self.reason or "not joined yet")

    async def close(self) -> None:
        """Stop; raise ClientFailedError if an unexpected exception had ended the client."""
        self.core.close()
        self._ended.set()
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        for task in list(self._closing):
            with contextlib.suppress(Exception):
                await task
        self._raise_failure()

    def _raise_failure(self) -> None:
        if self.failure is not None:
            raise ClientFailedError(f"{type(self).__name__} failed: {self.reason}") \
                from self.failure

    def _fail(self, exc: BaseException) -> None:
        """An unexpected exception: log it with its traceback, surface it, end the client."""
        if self.failure is not None or self.core.state is ClientState.CLOSED:
            return
        log.error("%s failed", type(self).__name__, exc_info=exc)
        self.failure = exc
        self.core.failed(f"{type(exc).__name__}: {exc}")
        self.connected.clear()
        self._ended.set()
        if self._task is not None and self._task is not asyncio.current_task():
            self._task.cancel()            # a helper task failed: the connection ends too

    async def _session(self, ws: ClientConnection) -> None:
        raise NotImplementedError

    async def _messages(self, ws: ClientConnection) -> AsyncIterator[bytes]:
        """The hub's messages, each counted as a sign of life first."""
        async for data in ws:
            self.core.heard(time.monotonic())
            if not isinstance(data, bytes):
                raise EmolinkError("the hub sent a text frame")
            yield data

    def _joined(self, welcome: Welcome | None = None) -> None:
        """The hub welcomed us: the backoff starts over after the next failure. A sender passes
        its WELCOME: the core keeps its resume secret and counts a seat given back."""
        if welcome is None:
            self.core.joined(time.monotonic())
        else:
            self.core.welcomed(time.monotonic(), welcome.participant_id, welcome.epoch,
                               welcome.options)
        self.connected.set()
        self._rearm.set()

    async def _run(self) -> None:
        try:
            while self.core.state not in ENDED:
                delay = await self._attempt()
                if delay is None:
                    break
                self.url = self.urls[(self.urls.index(self.url) + 1) % len(self.urls)]
                await asyncio.sleep(delay)
        except asyncio.CancelledError:
            raise
        except Exception as exc:          # a bug: never a silent end with state JOINED
            self._fail(exc)

    async def _attempt(self) -> float | None:
        """One connection, start to end: the delay before the next one, or None to stop."""
        self.core.connecting(time.monotonic())
        ws: ClientConnection | None = None
        stalled = False
        try:
            ws = await connect(self.url, compression=None, max_size=MAX_HUB_MESSAGE_BYTES,
                               open_timeout=self.core.timing.open_timeout,
                               close_timeout=CLOSE_TIMEOUT_S, logger=wire_log,
                               ssl=self.ssl)
            self._ws = ws
            self.core.connecting(time.monotonic())
            await self._watch(ws)
            ending = taken_over_words(Ending("the hub closed the connection",
                                             close_code=ws.close_code,
                                             close_reason=ws.close_reason))
        except EXPECTED as exc:
            stalled = isinstance(exc, StalledError)
            ending = ending_of(exc, ws.close_code if ws is not None else None,
                               ws.close_reason if ws is not None else None)
        finally:
            self._ws = None
            self.connected.clear()
            if ws is not None:
                self._close_later(ws, stalled)
        delay = self.core.ended(time.monotonic(), ending)
        log.debug("%s: %s", type(self).__name__, ending.reason)
        if self.core.state is ClientState.REFUSED:
            log.warning("%s refused: %s", type(self).__name__, ending.reason)
            self._ended.set()
        elif delay is None:                 # the class has ended: closed, for good
            log.info("%s: %s", type(self).__name__, self.core.reason)
            self._ended.set()
        return delay

    async def _watch(self, ws: ClientConnection) -> None:
        """Run the session while keeping the core's deadlines; StalledError on a silent link."""
        session = asyncio.create_task(self._session(ws))
        probe: asyncio.Task[None] | None = None
        try:
            while True:
                # Sleep until the core's next deadline, or until joining moves it earlier.
                self._rearm.clear()
                rearm = asyncio.ensure_future(self._rearm.wait())
                timeout = max(0.0, self.core.next_poll() - time.monotonic())
                try:
                    await asyncio.wait([session, rearm], timeout=timeout,
                                       return_when=asyncio.FIRST_COMPLETED)
                finally:
                    rearm.cancel()
                if session.done():
                    return session.result()
                action = self.core.poll(time.monotonic())
                if action is Action.PROBE and (probe is None or probe.done()):
                    probe = asyncio.create_task(self._probe(ws))
                elif action is Action.STALL:
                    log.info("%s: %s", type(self).__name__, self.core.reason)
                elif action is Action.RECONNECT:
                    silent = time.monotonic() - self.core.last_heard
                    raise StalledError(f"link stalled: nothing heard for {silent:.1f} s; "
                                       "reconnecting")
        finally:
            for task in (session, probe):
                if task is not None:
                    task.cancel()
                    with contextlib.suppress(asyncio.CancelledError, *EXPECTED):
                        await task

    async def _probe(self, ws: ClientConnection) -> None:
        """A ping whose pong counts as heard. Its own task: ``ping`` waits for the socket to
        drain, which on a stalled link is never, and the deadlines must go on."""
        with contextlib.suppress(ConnectionClosed):
            pong = await ws.ping()
            await pong
            self.core.heard(time.monotonic())

    def _close_later(self, ws: ClientConnection, stalled: bool) -> None:
        """Close the socket without waiting: a stalled hub never answers the close frame, and
        the next attempt should not wait ``CLOSE_TIMEOUT_S`` for it. A stalled link closes
        with 4000, which is no leave (protocol.md): the hub holds a resumable seat."""
        task = asyncio.create_task(ws.close(STALLED_CLOSE, "link stalled") if stalled
                                   else ws.close())
        self._closing.add(task)
        task.add_done_callback(self._closing.discard)
