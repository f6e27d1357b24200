"""The hub's asyncio shell: moves bytes between websockets and the pure ``Room`` logic."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import secrets
import signal
import socket
import time
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field

from websockets.asyncio.server import Server, ServerConnection, broadcast, serve
from websockets.exceptions import ConnectionClosed
from websockets.frames import apply_mask  # type: ignore[attr-defined]
from websockets.protocol import Event, State

from ..errors import LimitError, WireError
from ..model import EmotionModel
from ..protocol import (
    MAX_CLIENT_MESSAGE_BYTES,
    CloseCode,
    ConnState,
    ErrorCode,
    ErrorMsg,
    Hello,
    Point,
    next_state,
    parse_client,
)
from .room import SLOW_CLOSE_S, STALE_AFTER_S, Room

log = logging.getLogger("emolink.hub")

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
DEFAULT_TICK_HZ = 20.0
JOIN_DEADLINE_S = 10.0          # a connection must send HELLO this soon after the handshake
WRITE_BUFFER_LIMIT = 16 * 1024  # bytes queued for a viewer before it counts as blocked
SOCKET_SEND_BUFFER = 32 * 1024  # kernel send buffer per connection (Linux doubles it): a slow
                                # peer's backlog shows up in our write buffer, not in the kernel
MAX_BAD_MESSAGES = 20           # a connection sending more invalid messages than this is closed
MAX_ROOMS = 1000
STATS_INTERVAL_S = 10.0
LISTEN_BACKLOG = 4096           # pending connections the kernel may queue (a class joining at once)
PING_INTERVAL_S = 20.0
PING_TIMEOUT_S = 20.0


def raise_open_file_limit() -> int:
    """Raise this process's open-file limit to its hard limit; return the new soft limit."""
    import resource

    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if hard == resource.RLIM_INFINITY or soft < hard:
        target = hard if hard != resource.RLIM_INFINITY else max(soft, 1 << 20)
        with contextlib.suppress(ValueError, OSError):
            resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
    return resource.getrlimit(resource.RLIMIT_NOFILE)[0]


@dataclass
class HubConfig:
    """Everything a hub can be told at start; defaults are the documented limits."""

    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT
    tick_hz: float = DEFAULT_TICK_HZ
    stale_after: float = STALE_AFTER_S
    slow_close: float = SLOW_CLOSE_S
    join_deadline: float = JOIN_DEADLINE_S
    write_buffer_limit: int = WRITE_BUFFER_LIMIT
    socket_send_buffer: int = SOCKET_SEND_BUFFER
    max_rooms: int = MAX_ROOMS
    stats_interval: float = STATS_INTERVAL_S
    # Benchmark only: send each point to every viewer at once instead of batching per tick, to
    # measure what batching saves. Not for production: it multiplies frames by the point rate.
    forward_each: bool = False


@dataclass
class HubStats:
    """Counters since start; ``rate()`` turns the deltas into per-second figures."""

    points_in: int = 0
    bad_messages: int = 0
    frames_out: int = 0
    bytes_out: int = 0
    closed_slow: int = 0
    _last: tuple[float, int, int] = field(default=(0.0, 0, 0))

    def rate(self, now: float) -> tuple[float, float]:
        t0, p0, b0 = self._last
        self._last = (now, self.points_in, self.bytes_out)
        dt = max(now - t0, 1e-9)
        return (self.points_in - p0) / dt, (self.bytes_out - b0) / dt


class HubConnection(ServerConnection):
    """A server connection with a fast path for the hub's stream of small binary messages.

    websockets queues every message for ``recv()`` in the handler task, and parses frames in a
    generator; for 4-byte points that is most of the hub's CPU. Once the connection has joined
    (``on_message`` is set), a chunk of complete, unfragmented, masked binary frames under 126
    bytes is unmasked and handed to ``on_message`` right here. Anything else (control frames,
    text, longer or fragmented frames, a frame split across reads) goes to websockets unchanged,
    in order; ``_tail`` remembers a frame left incomplete so the fast path only ever starts on a
    frame boundary.
    """

    on_message: Callable[[bytes | str], None] | None = None
    _tail = b""

    def data_received(self, data: bytes) -> None:
        handler = self.on_message
        if (handler is None or self._tail or self.protocol.state is not State.OPEN
                or self.protocol.current_size is not None):
            self._slow(data)
            return
        at, end = 0, len(data)
        while at + 6 <= end:
            n = data[at + 1] ^ 0x80               # masked, so the top bit must be set
            if data[at] != 0x82 or n >= 126 or at + 6 + n > end:
                break
            handler(apply_mask(data[at + 6:at + 6 + n], data[at + 2:at + 6]))
            at += 6 + n
        if at < end:
            self._slow(data[at:])

    def _slow(self, data: bytes) -> None:
        """Give ``data`` to websockets, and note whether it ends inside a frame."""
        if self.protocol.state is State.OPEN:     # after that the fast path never resumes
            self._tail = frame_remainder(self._tail + data)
        super().data_received(data)

    def process_event(self, event: Event) -> None:
        # Fragmented or otherwise slow-path messages still reach on_message, via the queue.
        super().process_event(event)


def frame_remainder(data: bytes) -> bytes:
    """The trailing bytes of ``data`` that do not complete a client frame (empty at a boundary)."""
    at, end = 0, len(data)
    while at < end:
        if end - at < 2:
            return data[at:]
        n = data[at + 1] & 0x7F
        head = 2 + (2 if n == 126 else 8 if n == 127 else 0) + (4 if data[at + 1] & 0x80 else 0)
        if end - at < head:
            return data[at:]
        if n == 126:
            n = int.from_bytes(data[at + 2:at + 4], "big")
        elif n == 127:
            n = int.from_bytes(data[at + 2:at + 10], "big")
        if end - at < head + n:
            return data[at:]
        at += head + n
    return b""


class Hub:
    """Rooms keyed by name, one model, one epoch; ``serve()`` runs it on a socket."""

    def __init__(self, config: HubConfig | None = None, model: EmotionModel | None = None) -> None:
        self.config = config or HubConfig()
        self.model = model or EmotionModel.builtin()
        self.epoch = secrets.randbits(32)
        self.rooms: dict[str, Room] = {}
        self.stats = HubStats()
        self.server: Server | None = None

    # -- connections -----------------------------------------------------------------------------

    def _room(self, name: str) -> Room:
        room = self.rooms.get(name)
        if room is None:
            if len(self.rooms) >= self.config.max_rooms:
                raise LimitError(f"hub holds at most {self.config.max_rooms} rooms",
                                 ErrorCode.FULL)
            room = self.rooms[name] = Room(
                name, model_id=self.model.id, model_data=self.model.data, dims=self.model.dims,
                epoch=self.epoch, tick_hz=self.config.tick_hz,
                stale_after=self.config.stale_after, slow_close=self.config.slow_close)
        return room

    def _refuse(self, ws: ServerConnection, exc: WireError) -> None:
        self.stats.bad_messages += 1
        with contextlib.suppress(Exception):
            broadcast([ws], ErrorMsg(exc.code, str(exc)).serialize())

    async def handler(self, ws: HubConnection) -> None:  # type: ignore[override]
        """One connection's life: HELLO within the deadline, then points until it closes."""
        state = ConnState.CONNECTED
        sock = ws.transport.get_extra_info("socket")
        if sock is not None and self.config.socket_send_buffer:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, self.config.socket_send_buffer)
        try:
            data = await asyncio.wait_for(ws.recv(), self.config.join_deadline)
        except (TimeoutError, ConnectionClosed):
            await ws.close(CloseCode.POLICY, "no HELLO before the join deadline")
            return
        try:
            msg = parse_client(data)  # type: ignore[arg-type]
            state = next_state(state, msg)
            assert isinstance(msg, Hello)
            room = self._room(msg.room)
            greeting = room.join(ws, msg, time.monotonic())
        except WireError as exc:
            self._refuse(ws, exc)
            code = CloseCode.TRY_AGAIN if exc.code == ErrorCode.FULL else CloseCode.PROTOCOL_ERROR
            await ws.close(code, "refused")
            return
        for frame in greeting:
            await ws.send(frame)
        participant = room.by_key.get(ws)
        who = f"room={room.name!r} id={participant.pid if participant else 0} name={msg.name!r}"
        log.info("join %s roles=%d", who, msg.roles)
        bad = 0
        too_many = asyncio.get_running_loop().create_future()

        def on_message(data: bytes | str) -> None:
            nonlocal bad, state
            try:
                m = parse_client(data, room.dims)  # type: ignore[arg-type]
                state = next_state(state, m)
                assert isinstance(m, Point)
                changed = room.point(ws, m.q, time.monotonic())
                self.stats.points_in += 1
                if changed and self.config.forward_each:
                    self._forward(room)
            except WireError as exc:
                bad += 1
                self._refuse(ws, exc)
                if bad > MAX_BAD_MESSAGES and not too_many.done():
                    ws.on_message = None
                    too_many.set_result(None)

        async def queued() -> None:
            async for data in ws:       # what the fast path left to websockets' queue
                on_message(data)

        ws.on_message = on_message
        reader = asyncio.ensure_future(queued())
        try:
            await asyncio.wait([reader, too_many], return_when=asyncio.FIRST_COMPLETED)
            if too_many.done():
                await ws.close(CloseCode.POLICY, "too many invalid messages")
        except ConnectionClosed:
            pass
        finally:
            ws.on_message = None
            reader.cancel()
            room.leave(ws)
            if room.empty and self.rooms.get(room.name) is room:
                del self.rooms[room.name]
            log.info("leave %s", who)

    def _forward(self, room: Room) -> None:
        """Per-update forwarding (benchmark mode): this point to every viewer now."""
        data = room.encode(room.delta)
        room.delta.points.clear()
        viewers = [k for k in room.viewers if not self._blocked(k)]
        broadcast(viewers, data)  # type: ignore[arg-type]
        self.stats.frames_out += len(viewers)
        self.stats.bytes_out += len(data) * len(viewers)

    # -- ticks -----------------------------------------------------------------------------------

    def _blocked(self, ws: object) -> bool:
        assert isinstance(ws, ServerConnection)
        transport = ws.transport
        return transport is None or (transport.get_write_buffer_size()
                                     > self.config.write_buffer_limit)

    def tick_once(self, now: float) -> None:
        """Send every room's frames for this tick; close viewers stuck too long."""
        for room in list(self.rooms.values()):
            out = room.tick(now, self._blocked)
            for data, recipients in out.sends:
                broadcast(recipients, data)  # type: ignore[arg-type]
                self.stats.frames_out += len(recipients)
                self.stats.bytes_out += len(data) * len(recipients)
            for ws in out.close:
                assert isinstance(ws, ServerConnection)
                log.warning("closing stuck viewer in room=%r (write buffer %d bytes)",
                            room.name, ws.transport.get_write_buffer_size())
                self.stats.closed_slow += 1
                room.leave(ws)
                ws.transport.abort()   # its buffer is the problem: drop it, not flush it

    async def _ticker(self) -> None:
        period = 1.0 / self.config.tick_hz
        next_at = time.monotonic()
        while True:
            next_at += period
            await asyncio.sleep(max(0.0, next_at - time.monotonic()))
            now = time.monotonic()
            if now - next_at > period:      # fell behind: skip ticks rather than burst
                next_at = now
            self.tick_once(now)

    async def _stats_logger(self) -> None:
        self.stats.rate(time.monotonic())
        while True:
            await asyncio.sleep(self.config.stats_interval)
            pin, bout = self.stats.rate(time.monotonic())
            n = sum(len(r.participants) for r in self.rooms.values())
            v = sum(len(r.viewers) for r in self.rooms.values())
            log.info("stats rooms=%d participants=%d viewers=%d points_in/s=%.0f "
                     "bytes_out/s=%.0f bad=%d points_total=%d", len(self.rooms), n, v, pin,
                     bout, self.stats.bad_messages, self.stats.points_in)

    @contextlib.asynccontextmanager
    async def running(self) -> AsyncIterator[Hub]:
        """Serve on ``config.host:config.port`` (0 picks a free port, see ``.port``)."""
        self.server = await serve(
            self.handler, self.config.host, self.config.port, compression=None,  # type: ignore
            create_connection=HubConnection,
            max_size=MAX_CLIENT_MESSAGE_BYTES, ping_interval=PING_INTERVAL_S,
            ping_timeout=PING_TIMEOUT_S, max_queue=64, backlog=LISTEN_BACKLOG)
        tasks = [asyncio.create_task(self._ticker()), asyncio.create_task(self._stats_logger())]
        try:
            yield self
        finally:
            for t in tasks:
                t.cancel()
            self.server.close()     # closes every connection with 1001 going away
            await self.server.wait_closed()

    @property
    def port(self) -> int:
        assert self.server is not None
        return int(self.server.sockets[0].getsockname()[1])

    @property
    def url(self) -> str:
        return f"ws://{self.config.host}:{self.port}"

    async def serve_forever(self, ready: asyncio.Event | None = None) -> None:
        """Run until SIGINT or SIGTERM, then close every connection cleanly."""
        raise_open_file_limit()
        loop = asyncio.get_running_loop()
        stop = asyncio.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        async with self.running():
            print(f"emolink hub listening on {self.url} (model {self.model.id}, "
                  f"tick {self.config.tick_hz:g} Hz, epoch {self.epoch:08x})", flush=True)
            if ready is not None:
                ready.set()
            await stop.wait()
            log.info("shutting down")
