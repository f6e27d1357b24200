"""``Receiver``: watches a room and keeps its participant table current, reconnecting as needed.

All network work happens on the event loop that runs the receiver. A GUI on another thread reads
``table`` only through ``copy_state()``, which takes a consistent copy under a lock.
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from collections.abc import AsyncIterator, Callable, Sequence
from ssl import SSLContext

from websockets.asyncio.client import ClientConnection

from ..errors import ModelError, ProtocolError
from ..model import EmotionModel
from ..mood import MoodSummary, MoodTracker
from ..protocol import (
    ROLE_VIEW,
    Entered,
    ErrorCode,
    ErrorMsg,
    Frame,
    Hello,
    HelloOptions,
    HubNotice,
    Members,
    MembersAsk,
    ModelMsg,
    RateMsg,
    Subscribe,
    Summary,
    Welcome,
    parse_hub,
    ws_frame_overhead,
)
from ..reconnect import ReconnectingClient, Timing
from .notices import ClassBoard
from .table import ParticipantTable

log = logging.getLogger("emolink.receiver")


class Receiver(ReconnectingClient):
    """A viewer of one room. ``async with Receiver(url, room) as r: ... r.table ...``.

    ``subscription`` (or ``subscribe()`` later): show only those participants (protocol.md,
    *Subscriptions*); the table then holds exactly them, and ``summary`` the room's SUMMARY.
    It is sent again after every WELCOME, so a reconnection keeps it. ``ask_members`` asks a
    page of a region's members; the answer lands in ``members`` (and ``on_members``).
    ``board`` holds the hub's notices (who records, the link expiring, a host's line, to a
    host who is removed). Its HELLO asks for ENTERED: ``entered`` holds the last one and when
    it came (monotonic), ``on_entered`` gets it too (an alert's "since": protocol.md, ENTERED).
    """

    def __init__(self, url: str | Sequence[str], room: str, *, name: str = "viewer",
                 token: str | None = None,
                 model: EmotionModel | None = None,
                 on_frame: Callable[[Frame, float], None] | None = None,
                 ssl: SSLContext | None = None, timing: Timing | None = None,
                 subscription: Subscribe | None = None,
                 on_summary: Callable[[Summary], None] | None = None,
                 on_members: Callable[[Members], None] | None = None,
                 on_entered: Callable[[Entered, float], None] | None = None) -> None:
        super().__init__(url, ssl, timing)
        self.board = ClassBoard()
        self.on_entered = on_entered
        self.entered: tuple[Entered, float] | None = None
        self.subscription = subscription
        self.on_summary, self.on_members = on_summary, on_members
        self.summary: Summary | None = None
        self.members: Members | None = None
        self.summaries = 0
        self.room, self.name, self.token = room, name, token
        self.model = model or EmotionModel.builtin()
        self.on_frame = on_frame
        self.table = ParticipantTable(self.model.dims)
        self.lock = threading.Lock()
        self.welcome: Welcome | None = None
        self.epoch: int | None = None
        self.watchers = 0
        self.frames = 0
        self.bytes_received = 0          # msgpack payload bytes
        self.wire_bytes_received = 0     # the same with websocket frame headers
        self.epoch_changes = 0
        self.last_error: ErrorMsg | None = None
        self.frame_hz: float | None = None   # frames a second the hub sends us (RATE), if paced

    def copy_state(self) -> tuple[list[int], list[str], object, object, int]:
        """(ids, names, points (n, d) copy, stale (n,) copy, version) under the lock."""
        with self.lock:
            t, n = self.table, self.table.n
            return (t.ids[:n].tolist(), list(t.names), t.points[:n].copy(), t.stale[:n].copy(),
                    t.version)

    async def moods(self, tracker: MoodTracker | None = None, interval: float = 1.0
                    ) -> AsyncIterator[MoodSummary]:
        """Every ``interval`` seconds, the room's mood summary (with its alerts) from the table.

        ``async for s in receiver.moods(MoodTracker(rules=[AlertRule("sadness")])): ...``;
        ``tracker.fired`` then holds the alerts that fired at that summary.
        """
        tracker = tracker or MoodTracker()
        while True:
            with self.lock:
                n = self.table.n
                points, stale = self.table.points[:n].copy(), self.table.stale[:n].copy()
            yield tracker.update(points, stale)
            await asyncio.sleep(interval)

    async def subscribe(self, subscription: Subscribe) -> None:
        """Show ``subscription`` from now on (sent at once if joined, else after WELCOME)."""
        self.subscription = subscription
        ws = self._ws
        if ws is not None and self.welcome is not None:
            await ws.send(subscription.serialize())

    async def ask_members(self, region: int, offset: int = 0, count: int = 200) -> None:
        """Ask the hub for a page of region ``region``'s members (the answer: ``members``)."""
        ws = self._ws
        if ws is None or self.welcome is None:
            raise ProtocolError("not joined", ErrorCode.BAD_STATE)
        await ws.send(MembersAsk(region, offset, count).serialize())

    async def _session(self, ws: ClientConnection) -> None:
        await ws.send(Hello(self.room, self.name, ROLE_VIEW, model_id=self.model.id,
                            token=self.token,
                            options=HelloOptions(resume_asked=False, rate=True,
                                                entered=True)).serialize())
        async for data in self._messages(ws):
            now = time.monotonic()
            self.bytes_received += len(data)
            self.wire_bytes_received += len(data) + ws_frame_overhead(len(data), masked=False)
            try:
                msg = parse_hub(data, self.welcome.dims if self.welcome else None)
            except ProtocolError as exc:        # a type this client does not know: ignored
                if exc.code != ErrorCode.UNKNOWN_TYPE:
                    raise
                log.info("ignored a message of a type this client does not know")
                continue
            if isinstance(msg, Frame):
                with self.lock:
                    self.table.apply(msg, now)
                self.frames += 1
                self.watchers = msg.watchers
                if self.on_frame is not None:
                    self.on_frame(msg, now)
                if not self.connected.is_set():
                    self._joined()
            elif isinstance(msg, Welcome):
                if self.epoch is not None and msg.epoch != self.epoch:
                    self.epoch_changes += 1      # a restarted hub: ids mean nothing now
                self.epoch = msg.epoch
                self.welcome = msg
                self.board.welcomed()
                with self.lock:
                    self.table.clear(msg.dims)   # the snapshot that follows refills it
                if self.subscription is not None:
                    await ws.send(self.subscription.serialize())
            elif isinstance(msg, Summary):
                self.summary = msg
                self.summaries += 1
                if self.on_summary is not None:
                    self.on_summary(msg)
            elif isinstance(msg, Members):
                self.members = msg
                if self.on_members is not None:
                    self.on_members(msg)
            elif isinstance(msg, Entered):
                self.entered = (msg, now)
                if self.on_entered is not None:
                    self.on_entered(msg, now)
            elif isinstance(msg, HubNotice):
                self.board.take(msg)
            elif isinstance(msg, ModelMsg):
                self._adopt_model(msg)
            elif isinstance(msg, RateMsg):
                self.frame_hz = msg.frames_per_s
            elif isinstance(msg, ErrorMsg):
                self.last_error = msg
                log.warning("hub error %d: %s", msg.code, msg.text)
                if self.welcome is None or msg.code == ErrorCode.AUTH:
                    raise ProtocolError(f"hub refused: {msg.text}", msg.code)

    def _adopt_model(self, msg: ModelMsg) -> None:
        model = EmotionModel(msg.weights)
        if model.id != msg.model_id:
            raise ModelError(f"hub sent weights whose id {model.id} is not {msg.model_id}")
        self.model = model
