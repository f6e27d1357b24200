"""``Recorder``: joins a room as a viewer and writes everything it receives to a recording.

It names no model in its HELLO, so the hub always sends the room's MODEL after WELCOME and the
file carries the weights its frames need; its HELLO says it records (options ``records``), so
the hub tells every participant (NOTICE "recorded", protocol.md). Reconnects like every client
(``ReconnectingClient``); a restarted hub shows up in the file as a new WELCOME with a new epoch.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from pathlib import Path
from ssl import SSLContext

from websockets.asyncio.client import ClientConnection

from ..errors import ProtocolError
from ..protocol import ROLE_VIEW, ErrorMsg, Frame, Hello, HelloOptions, Welcome, parse_hub
from ..receiver.table import ParticipantTable
from ..reconnect import ReconnectingClient
from .mcapio import FLUSH_S, RecordingWriter

log = logging.getLogger("emolink.record")


class Recorder(ReconnectingClient):
    """``async with Recorder(url, room, "class.mcap") as r: ...``; the file is finished on close.

    ``table`` follows the room (for progress lines); ``frames`` and ``epochs`` count what was
    written.
    """

    def __init__(self, url: str, room: str, path: str | Path, *, name: str = "recorder",
                 token: str | None = None, anonymise: bool = False,
                 ssl: SSLContext | None = None, flush_s: float = FLUSH_S) -> None:
        super().__init__(url, ssl)
        self.room, self.name, self.token = room, name, token
        self.writer = RecordingWriter(path, {"room": room, "url": url.split("?", 1)[0],
                                             "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")},
                                      anonymise=anonymise, flush_s=flush_s)
        self.table = ParticipantTable()
        self.dims: int | None = None
        self.epochs: list[int] = []
        self._flusher: asyncio.Task[None] | None = None

    @property
    def frames(self) -> int:
        return self.writer.frames

    def start(self) -> None:
        super().start()
        if self._flusher is None:
            self._flusher = asyncio.create_task(self._flush_loop())

    async def _flush_loop(self) -> None:
        try:
            while True:                    # a quiet room still gets its last chunk closed
                await asyncio.sleep(self.writer.flush_s / 2)
                self.writer.maybe_flush()
        except Exception as exc:           # a full disk, say: surfaced, never silent
            self._fail(exc)

    async def close(self) -> None:
        try:
            await super().close()          # raises if the client failed: finish the file first
        finally:
            if self._flusher is not None:
                self._flusher.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await self._flusher
            try:
                self.writer.close()
            except Exception:
                if self.failure is None:   # else the failure being raised already says why
                    raise

    async def _session(self, ws: ClientConnection) -> None:
        # "records": the hub tells everyone in the room that it is recorded, and by whom;
        # "entered": when each participant entered its region (a report's "since").
        await ws.send(Hello(self.room, self.name, ROLE_VIEW, model_id=None, token=self.token,
                            options=HelloOptions(resume_asked=False, records=True,
                                                 entered=True)).serialize())
        async for data in self._messages(ws):
            t_ns = time.time_ns()
            msg = parse_hub(data, self.dims)
            if isinstance(msg, ErrorMsg):
                log.warning("hub error %d: %s", msg.code, msg.text)
                if self.dims is None or not self.connected.is_set():
                    raise ProtocolError(f"hub refused: {msg.text}", msg.code)
                continue
            self.writer.add(data, t_ns)
            if isinstance(msg, Welcome):
                self.dims = msg.dims
                self.epochs.append(msg.epoch)
                self.table.clear(msg.dims)
            elif isinstance(msg, Frame):
                self.table.apply(msg, time.monotonic())
                if not self.connected.is_set():
                    self._joined()         # the backoff starts over, as for every client
