"""``Receiver``: watches a room and keeps its participant table current, reconnecting as needed.

All network work happens on the event loop that runs the receiver. A GUI on another thread reads
``table`` only through ``copy_state()``, which takes a consistent copy under a lock.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
import time
from collections.abc import Callable
from ssl import SSLContext

from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, InvalidHandshake, InvalidURI

from ..errors import EmolinkError, ModelError, ProtocolError
from ..model import EmotionModel
from ..protocol import (
    MAX_HUB_MESSAGE_BYTES,
    ROLE_VIEW,
    ErrorMsg,
    Frame,
    Hello,
    ModelMsg,
    Welcome,
    parse_hub,
    ws_frame_overhead,
)
from ..sender.client import CONNECT_TIMEOUT_S, backoff_delays
from .table import ParticipantTable

log = logging.getLogger("emolink.receiver")


class Receiver:
    """A viewer of one room. ``async with Receiver(url, room) as r: ... r.table ...``."""

    def __init__(self, url: str, room: str, *, name: str = "viewer", token: str | None = None,
                 model: EmotionModel | None = None,
                 on_frame: Callable[[Frame, float], None] | None = None,
                 ssl: SSLContext | None = None) -> None:
        self.url, self.room, self.name, self.token = url, room, name, token
        self.ssl = ssl                      # None: the default context for wss://
        self.model = model or EmotionModel.builtin()
        self.on_frame = on_frame
        self.table = ParticipantTable(self.model.dims)
        self.lock = threading.Lock()
        self.welcome: Welcome | None = None
        self.epoch: int | None = None
        self.watchers = 0
        self.connected = asyncio.Event()
        self.frames = 0
        self.bytes_received = 0          # msgpack payload bytes
        self.wire_bytes_received = 0     # the same with websocket frame headers
        self.reconnects = 0
        self.epoch_changes = 0
        self.last_error: ErrorMsg | None = None
        self._task: asyncio.Task[None] | None = None
        self._ws: ClientConnection | None = None
        self._closing = False

    async def __aenter__(self) -> Receiver:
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

    def copy_state(self) -> tuple[list[int], list[str], object, object, int]:
        """(ids, names, points (n, d) copy, stale (n,) copy, version) under the lock."""
        with self.lock:
            t, n = self.table, self.table.n
            return (t.ids[:n].tolist(), list(t.names), t.points[:n].copy(), t.stale[:n].copy(),
                    t.version)

    async def _run(self) -> None:
        delays = backoff_delays()
        while not self._closing:
            try:
                async with connect(self.url, compression=None, max_size=MAX_HUB_MESSAGE_BYTES,
                                   open_timeout=CONNECT_TIMEOUT_S, ssl=self.ssl) as ws:
                    await self._session(ws)
                    delays = backoff_delays()
            except (OSError, ConnectionClosed, InvalidHandshake, InvalidURI, TimeoutError,
                    EmolinkError) as exc:
                log.debug("receiver: %s", exc)
            finally:
                self.connected.clear()
            if self._closing:
                break
            self.reconnects += 1
            await asyncio.sleep(next(delays))

    async def _session(self, ws: ClientConnection) -> None:
        self._ws = ws
        await ws.send(Hello(self.room, self.name, ROLE_VIEW, model_id=self.model.id,
                            token=self.token).serialize())
        async for data in ws:
            assert isinstance(data, bytes)
            now = time.monotonic()
            self.bytes_received += len(data)
            self.wire_bytes_received += len(data) + ws_frame_overhead(len(data), masked=False)
            msg = parse_hub(data, self.welcome.dims if self.welcome else None)
            if isinstance(msg, Frame):
                with self.lock:
                    self.table.apply(msg, now)
                self.frames += 1
                self.watchers = msg.watchers
                if self.on_frame is not None:
                    self.on_frame(msg, now)
                self.connected.set()
            elif isinstance(msg, Welcome):
                if self.epoch is not None and msg.epoch != self.epoch:
                    self.epoch_changes += 1      # a restarted hub: ids mean nothing now
                self.epoch = msg.epoch
                self.welcome = msg
                with self.lock:
                    self.table.clear(msg.dims)   # the snapshot that follows refills it
            elif isinstance(msg, ModelMsg):
                self._adopt_model(msg)
            elif isinstance(msg, ErrorMsg):
                self.last_error = msg
                log.warning("hub error %d: %s", msg.code, msg.text)
                if self.welcome is None:
                    raise ProtocolError(f"hub refused: {msg.text}", msg.code)

    def _adopt_model(self, msg: ModelMsg) -> None:
        model = EmotionModel(msg.weights)
        if model.id != msg.model_id:
            raise ModelError(f"hub sent weights whose id {model.id} is not {msg.model_id}")
        self.model = model
