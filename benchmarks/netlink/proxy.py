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

    def due(self, now: float) -> float:
        jitter = self.rng.uniform(-self.jitter_s, self.jitter_s) if self.jitter_s else 0.0
        self.last_due = max(self.last_due, now + max(0.0, self.delay_s + jitter))
        return self.last_due

    async def pump_in(self, reader: asyncio.StreamReader) -> None:
        try:
            while data := await reader.read(CHUNK):
                self.queue.append((self.due(time.monotonic()), data))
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
        # Relays whose upstream (the hub's end) closed or reset while the client's end was
        # open: connections the hub ended. A client's own give-up (websockets' keepalive
        # timeout) aborts its end first and is not counted.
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
                if down.ended_at is not None and up.ended_at is None:
                    self.hub_closed += 1
                    self.hub_closed_at.append(down.ended_at)
            finally:
                for p in parts:
                    p.cancel()
                for w in (u_writer, c_writer):
                    with contextlib.suppress(Exception):
                        w.close()
        finally:
            self.tasks.discard(task)
