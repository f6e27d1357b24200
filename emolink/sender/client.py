"""``Sender``: puts one participant's emotion point into a room, rate-limited and reconnecting.

``set_point`` may be called at any rate from the event loop's thread (or, being a single
attribute store, from another thread such as a GUI's); the send loop quantises, drops unchanged
points, sends at most ``rate`` times a second and always delivers the final resting point.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Callable, Sequence
from ssl import SSLContext

from websockets.asyncio.client import ClientConnection

from ..errors import AuthError, ProtocolError
from ..protocol import (
    ROLE_SEND,
    ErrorCode,
    ErrorMsg,
    Hello,
    Point,
    Status,
    Welcome,
    parse_hub,
    quantise,
    ws_frame_overhead,
)
from ..receiver.notices import ClassBoard
from ..reconnect import ReconnectingClient, Timing

log = logging.getLogger("emolink.sender")

DEFAULT_RATE_HZ = 10.0
REFRESH_S = 5.0               # re-send an unchanged point this often, so the hub knows we live


class Sender(ReconnectingClient):
    """One participant. Use ``async with Sender(url, room, name) as s: s.set_point(x, y)``."""

    def __init__(self, url: str | Sequence[str], room: str, name: str, *,
                 rate: float = DEFAULT_RATE_HZ,
                 token: str | None = None, roles: int = ROLE_SEND,
                 on_sent: Callable[[bytes, float], None] | None = None,
                 ssl: SSLContext | None = None, timing: Timing | None = None) -> None:
        super().__init__(url, ssl, timing, resume=True)
        self.room, self.name = room, name
        self.rate = rate
        self.token = token
        self.roles = roles
        self.on_sent = on_sent
        self.welcome: Welcome | None = None
        self.watchers = 0
        self.participants = 0
        self.points_sent = 0
        self.bytes_sent = 0           # msgpack payload bytes of points
        self.wire_bytes_sent = 0      # the same as websocket frames (client frames are masked)
        self.last_error: ErrorMsg | None = None
        self.board = ClassBoard()     # the hub's notices: recorded, expiring, a host's line
        self._latest: tuple[float, ...] | None = None
        self._sent_q: bytes | None = None

    @property
    def participant_id(self) -> int:
        return self.welcome.participant_id if self.welcome else 0

    @property
    def resumes(self) -> int:
        """Reconnections that kept our participant id (viewers saw no leave)."""
        return self.core.resumes

    @property
    def resume_grace(self) -> float | None:
        """Seconds the hub keeps our seat after a lost connection (its WELCOME's grace)."""
        return self.core.grace

    def set_point(self, x: float, y: float, z: float | None = None) -> None:
        """The latest point, in [-1, 1] per axis (clamped when quantised)."""
        self._latest = (x, y) if z is None else (x, y, z)

    async def close(self, flush_timeout: float = 1.0) -> None:
        """Deliver the final point (if connected), then close."""
        ws = self._ws
        if ws is not None and self.connected.is_set():
            with contextlib.suppress(Exception):
                await asyncio.wait_for(self._send_latest(ws, force=False), flush_timeout)
        await super().close()
        if ws is not None:
            with contextlib.suppress(Exception):
                await ws.close()

    def _q(self) -> bytes | None:
        """The latest point quantised for this room: a missing third axis is 0, an extra one
        is dropped."""
        if self._latest is None:
            return None
        dims = self.welcome.dims if self.welcome else len(self._latest)
        return quantise((*self._latest, 0.0)[:dims])

    async def _send_latest(self, ws: ClientConnection, force: bool) -> None:
        q = self._q()
        if q is None or (q == self._sent_q and not force):
            return
        data = Point(q).serialize()
        await ws.send(data)
        now = time.monotonic()
        self._sent_q = q
        self.points_sent += 1
        self.bytes_sent += len(data)
        self.wire_bytes_sent += len(data) + ws_frame_overhead(len(data), masked=True)
        if self.on_sent is not None:
            self.on_sent(q, now)

    def _hello(self) -> Hello:
        """Our HELLO: it asks for a resume secret, or presents the latest one we were given
        (the core keeps it: ``hello_options``)."""
        return Hello(self.room, self.name, self.roles, token=self.token,
                     options=self.core.hello_options())

    def _welcomed(self, msg: Welcome) -> None:
        self.welcome = msg
        self.board.welcomed()
        self._sent_q = None            # a new connection: re-send the latest point
        self._joined(msg)

    async def _session(self, ws: ClientConnection) -> None:
        await ws.send(self._hello().serialize())
        reader = asyncio.create_task(self._read(ws))
        period = 1.0 / self.rate
        last_send = float("-inf")
        try:
            while not reader.done():
                if self.connected.is_set():
                    now = time.monotonic()
                    before = self.points_sent
                    await self._send_latest(ws, force=now - last_send >= REFRESH_S)
                    if self.points_sent != before:
                        last_send = now
                await asyncio.sleep(period)
        finally:
            reader.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await reader
        reader.result()

    async def _read(self, ws: ClientConnection) -> None:
        welcomed = False
        async for data in self._messages(ws):
            msg = parse_hub(data)
            if isinstance(msg, ErrorMsg):
                self.last_error = msg
                log.warning("hub error %d: %s", msg.code, msg.text)
                if not welcomed:     # (MALFORMED here: the core sends no options again)
                    raise ProtocolError(f"hub refused: {msg.text}", msg.code)
                if msg.code == ErrorCode.AUTH:     # token expired or replaced: for good
                    raise AuthError(f"hub refused: {msg.text}", msg.code)
            elif not welcomed:
                if not isinstance(msg, Welcome):
                    raise ProtocolError("expected WELCOME")
                welcomed = True
                self._welcomed(msg)
            elif isinstance(msg, Status):
                self.watchers, self.participants = msg.watchers, msg.participants
            else:
                self.board.take(msg)
