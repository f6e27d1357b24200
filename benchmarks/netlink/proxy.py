"""An order-keeping TCP proxy that adds one-way delay and jitter to both directions.

The kernel here has no netem qdisc, so delay is added in user space: every chunk read from one
side is written to the other at ``arrival + delay + jitter``, never before the chunk ahead of it
(so bytes keep their order and jitter never reorders). A close or reset on one side reaches the
other after the bytes ahead of it. Each direction's queue is bounded in bytes: past the bound the
proxy stops reading, and the sender's TCP sees backpressure as it would on a slow link.

It terminates TCP: the leg across the impaired veth sees the veth's round trip (and its tbf
queue), not the added delay; the application sees the delay.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import random
import time

MAX_QUEUED_BYTES = 256 * 1024
CHUNK = 65536
CONNECT_TIMEOUT_S = 10.0     # a SYN lost in a stall is retried by the kernel for minutes


class CloseWatch:
    """Watches one direction of a websocket connection for its first close frame.

    Only frame headers are read (after the HTTP upgrade's blank line), to learn which side
    began the closing handshake: the relay itself never changes a byte.
    """

    def __init__(self) -> None:
        self.buf = bytearray()
        self.upgraded = False
        self.skip = 0                      # payload bytes of the current frame still to pass
        self.closed_at: float | None = None

    def feed(self, data: bytes, now: float) -> None:
        if self.closed_at is not None:
            return
        if self.skip >= len(data):
            self.skip -= len(data)
            return
        self.buf += data[self.skip:]
        self.skip = 0
        if not self.upgraded:
            end = self.buf.find(b"\r\n\r\n")
            if end < 0:
                del self.buf[:-3]
                return
            del self.buf[:end + 4]
            self.upgraded = True
        self._frames(now)

    def _frames(self, now: float) -> None:
        buf = self.buf
        while len(buf) >= 2:
            n, head = buf[1] & 0x7F, 2
            if n == 126:
                head = 4
            elif n == 127:
                head = 10
            head += 4 if buf[1] & 0x80 else 0          # the mask key of a client frame
            if len(buf) < head:
                return
            if n >= 126:
                n = int.from_bytes(buf[2:4] if n == 126 else buf[2:10], "big")
            if buf[0] & 0x0F == 8:
                self.closed_at = now
                return
            if len(buf) < head + n:
                self.skip = head + n - len(buf)
                buf.clear()
                return
            del buf[:head + n]


class DelayLine:
    """One direction: read, hold each chunk until its due time, write, keeping order."""

    def __init__(self, delay_s: float, jitter_s: float, rng: random.Random) -> None:
        self.delay_s, self.jitter_s, self.rng = delay_s, jitter_s, rng
        self.queue: collections.deque[tuple[float, bytes]] = collections.deque()
        self.queued = 0
        self.last_due = 0.0
        self.ready = asyncio.Event()
        self.room = asyncio.Event()
        self.room.set()
        self.eof = False
        self.ended_at: float | None = None    # when the reading side closed or reset
        self.watch = CloseWatch()

    def due(self, now: float) -> float:
        jitter = self.rng.uniform(-self.jitter_s, self.jitter_s) if self.jitter_s else 0.0
        self.last_due = max(self.last_due, now + max(0.0, self.delay_s + jitter))
        return self.last_due

    async def pump_in(self, reader: asyncio.StreamReader) -> None:
        try:
            while data := await reader.read(CHUNK):
                now = time.monotonic()
                self.watch.feed(data, now)
                self.queue.append((self.due(now), data))
                self.queued += len(data)
                self.ready.set()
                if self.queued > MAX_QUEUED_BYTES:
                    self.room.clear()
                    await self.room.wait()
        except (ConnectionError, OSError):
            pass
        finally:
            self.eof = True
            self.ended_at = time.monotonic()
            self.ready.set()

    async def pump_out(self, writer: asyncio.StreamWriter) -> None:
        try:
            while True:
                while not self.queue:
                    if self.eof:
                        return
                    self.ready.clear()
                    await self.ready.wait()
                due, data = self.queue[0]
                wait = due - time.monotonic()
                if wait > 0:
                    await asyncio.sleep(wait)
                self.queue.popleft()
                self.queued -= len(data)
                if self.queued <= MAX_QUEUED_BYTES:
                    self.room.set()
                writer.write(data)
                await writer.drain()
        except (ConnectionError, OSError):
            pass


class DelayProxy:
    """Listen on ``listen_host``:0; each connection is relayed to ``upstream`` with delay."""

    def __init__(self, upstream: tuple[str, int], delay_s: float = 0.0, jitter_s: float = 0.0,
                 seed: int = 0, listen_host: str = "127.0.0.1") -> None:
        self.upstream, self.delay_s, self.jitter_s = upstream, delay_s, jitter_s
        self.listen_host = listen_host
        self.rng = random.Random(seed)
        self.server: asyncio.Server | None = None
        self.port = 0
        self.connections = 0
        # Connections the hub ended (``hub_ended``), and when.
        self.hub_closed = 0
        self.hub_closed_at: list[float] = []
        self.tasks: set[asyncio.Task[None]] = set()

    async def start(self) -> None:
        self.server = await asyncio.start_server(self._relay, self.listen_host, 0)
        self.port = self.server.sockets[0].getsockname()[1]

    async def close(self) -> None:
        if self.server is not None:
            self.server.close()
        for task in list(self.tasks):
            task.cancel()
        for task in list(self.tasks):
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task

    async def _relay(self, c_reader: asyncio.StreamReader, c_writer: asyncio.StreamWriter
                     ) -> None:
        task = asyncio.current_task()
        assert task is not None
        self.tasks.add(task)
        self.connections += 1
        try:
            try:
                u_reader, u_writer = await asyncio.wait_for(
                    asyncio.open_connection(*self.upstream), CONNECT_TIMEOUT_S)
            except (OSError, TimeoutError):
                c_writer.close()
                return
            up = DelayLine(self.delay_s, self.jitter_s, self.rng)
            down = DelayLine(self.delay_s, self.jitter_s, self.rng)
            parts = [asyncio.create_task(p) for p in (
                up.pump_in(c_reader), up.pump_out(u_writer),
                down.pump_in(u_reader), down.pump_out(c_writer))]
            try:
                # Either side's end (after the bytes ahead of it) ends the relay.
                await asyncio.wait([parts[1], parts[3]], return_when=asyncio.FIRST_COMPLETED)
                at = hub_ended(up, down)
                if at is not None:
                    self.hub_closed += 1
                    self.hub_closed_at.append(at)
            finally:
                for p in parts:
                    p.cancel()
                for w in (u_writer, c_writer):
                    with contextlib.suppress(Exception):
                        w.close()
        finally:
            self.tasks.discard(task)


def hub_ended(up: DelayLine, down: DelayLine) -> float | None:
    """When the hub ended a finished relay, or None if the client did: the hub began the
    closing handshake, or its end closed or reset while the client's was open and the client
    had not begun one (a client closing a stalled link with 4000 may get the hub's echo and
    FIN before its own end closes: that is the client's close)."""
    client_close, hub_close = up.watch.closed_at, down.watch.closed_at
    if client_close is not None and (hub_close is None or client_close < hub_close):
        return None
    if hub_close is not None:
        return hub_close
    if down.ended_at is not None and up.ended_at is None:
        return down.ended_at
    return None
