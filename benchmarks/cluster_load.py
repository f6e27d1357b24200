"""The load of the cluster section: connections placed on workers, and the measured window.

The light generator of ``benchmarks/rawclient.py`` (pre-encoded frames, every sender's point
changing at its rate, receivers counting records, a few of them matching records to send times
for latency), spread over one or more rooms.

With ``--workers 2`` the kernel spreads connections over the two worker processes
(SO_REUSEPORT), so which worker a connection reaches is not ours to choose. The generator opens
plain TCP connections, finds the worker that accepted each one (the server side's socket inode in
``/proc/net/tcp`` against each worker's open files), keeps senders on worker 0 and receivers on
worker 1 and closes the surplus before any handshake: every delivery then crosses Redis.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import socket
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.capacity import PROBES, _Counter
from benchmarks.rawclient import Motion, RawPeer, point_frame
from emolink.model import EmotionModel
from emolink.protocol import ROLE_VIEW
from emolink.simulate import cpu_seconds

ROOM = "bench"
WARM_S = 1.0
CONNECT_TIMEOUT_S = 90.0
CLASSIFY_TIMEOUT_S = 10.0
CONNECT_ROUNDS = 8               # rounds of over-connecting to fill each worker's share
CONNECT_BATCH = 200


# -- which worker holds a connection -------------------------------------------------------------

def children(pid: int) -> list[int]:
    """The child processes of ``pid`` (Linux /proc)."""
    text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    return [int(p) for p in text.split()]


def socket_inodes(pid: int) -> set[int]:
    out = set()
    with contextlib.suppress(OSError):
        for fd in os.listdir(f"/proc/{pid}/fd"):
            with contextlib.suppress(OSError):
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
                if link.startswith("socket:["):
                    out.add(int(link[8:-1]))
    return out


def server_sides(port: int) -> dict[int, int]:
    """Client port -> inode of the hub side's accepted socket, for connections to ``port``."""
    out = {}
    with open("/proc/net/tcp") as f:
        next(f)
        for line in f:
            cols = line.split()
            local, remote, inode = cols[1], cols[2], int(cols[9])
            if inode and int(local.rsplit(":", 1)[1], 16) == port:
                out[int(remote.rsplit(":", 1)[1], 16)] = inode
    return out


async def worker_sockets(host: str, port: int, workers: list[int],
                         want: list[int]) -> list[list[socket.socket]]:
    """Connected sockets, ``want[i]`` of them accepted by worker ``workers[i]``."""
    loop = asyncio.get_running_loop()
    got: list[list[socket.socket]] = [[] for _ in workers]
    for _ in range(CONNECT_ROUNDS):
        missing = sum(max(0, w - len(g)) for w, g in zip(want, got, strict=True))
        if not missing:
            break
        # With several workers each gets about its share: open twice what is missing, and some.
        total = missing if len(workers) == 1 else 2 * missing + CONNECT_BATCH // 4
        for start in range(0, total, CONNECT_BATCH):
            n = min(CONNECT_BATCH, total - start)
            socks = [socket.socket() for _ in range(n)]
            for s in socks:
                s.setblocking(False)
            await asyncio.gather(*(loop.sock_connect(s, (host, port)) for s in socks))
            pending = {s.getsockname()[1]: s for s in socks}
            deadline = time.monotonic() + CLASSIFY_TIMEOUT_S
            while pending and time.monotonic() < deadline:
                sides = server_sides(port)
                owned = [socket_inodes(w) for w in workers]
                for cport in list(pending):
                    inode = sides.get(cport)
                    for i, inodes in enumerate(owned):
                        if inode in inodes:
                            s = pending.pop(cport)
                            if len(got[i]) < want[i]:
                                got[i].append(s)
                            else:
                                s.close()
                            break
                if pending:
                    await asyncio.sleep(0.02)
            for s in pending.values():
                s.close()
    if any(len(g) < w for w, g in zip(want, got, strict=True)):
        raise RuntimeError(f"could not place connections on the workers: {want} wanted")
    return got


async def peers_on(socks: list[socket.socket], host: str, roles: int, prefix: str,
                   on_message: Callable[[RawPeer, bytes, float], None] | None = None,
                   room: str = ROOM) -> list[RawPeer]:
    """Websocket peers (handshake, HELLO) in ``room`` on already connected sockets; wait for
    WELCOME."""
    loop = asyncio.get_running_loop()
    model_id = EmotionModel.builtin().id if roles == ROLE_VIEW else None
    peers: list[RawPeer] = []
    t0 = time.monotonic()
    for start in range(0, len(socks), CONNECT_BATCH):
        made = await asyncio.gather(*(loop.create_connection(
            lambda i=i: RawPeer(host, room, f"{prefix}{i:05d}", roles, model_id, on_message),
            sock=socks[i]) for i in range(start, min(len(socks), start + CONNECT_BATCH))))
        group = [p for _, p in made]
        await asyncio.wait_for(asyncio.gather(*(p.joined for p in group)),
                               max(1.0, CONNECT_TIMEOUT_S - (time.monotonic() - t0)))
        peers += group
    return peers


# -- the measured window -------------------------------------------------------------------------

@dataclass
class Run:
    """One configuration under one load."""

    name: str
    hubs: int
    senders: int
    rate: float
    receivers: int
    seconds: float = 0.0
    points_per_s: float = 0.0
    delivered_per_s: float = 0.0
    p50_ms: float = float("nan")
    p99_ms: float = float("nan")
    hub_cpu_s: float = 0.0          # all hub processes
    hub_cpu_each: list[float] = field(default_factory=list)     # per hub process, in order
    redis_cpu_s: float = 0.0
    generator_cpu_s: float = 0.0
    redis_cmds: int = 0
    redis_bytes_in: int = 0
    # (hub id, room) -> messages that hub published to that room
    published: dict[tuple[str, str], int] = field(default_factory=dict)
    cross_hub: bool = False
    offered_per_s: float = 0.0      # updates the load asks for: points x viewers of the room
    rooms: int = 1
    attempts: int = 1               # measured this many times (the best shown)

    @property
    def carried(self) -> float:
        """Delivered over offered updates (1.0: every point reached every viewer)."""
        return self.delivered_per_s / max(self.offered_per_s, 1e-9)

    @property
    def hub_cpu_percent(self) -> float:
        return 100 * self.hub_cpu_s / self.seconds

    @property
    def per_cpu_second(self) -> float:
        return self.delivered_per_s * self.seconds / max(self.hub_cpu_s, 1e-9)

    def redis_per_hub(self) -> tuple[float, float]:
        """(commands/s, bytes in/s) to Redis per hub."""
        return (self.redis_cmds / self.hubs / self.seconds,
                self.redis_bytes_in / self.hubs / self.seconds)

    @property
    def max_published_per_s(self) -> float:
        """Messages per second to one room from one hub (the most of any)."""
        return max(self.published.values(), default=0) / self.seconds


@dataclass
class RoomLoad:
    """One room's peers under load, and the counter its viewers report to."""

    counter: _Counter
    viewers: list[RawPeer]
    senders: list[RawPeer]


async def drive(run: Run, rooms: list[RoomLoad], seconds: float, hub_pids: list[int],
                redis_pids: Sequence[int] = (),
                on_start: Callable[[], Any] | None = None,
                on_end: Callable[[], Any] | None = None) -> Run:
    """Send every sender's point at ``run.rate`` for warm-up + ``seconds``; fill ``run``."""
    for load in rooms:
        for i, v in enumerate(load.viewers):
            v.probe = i < PROBES                   # type: ignore[attr-defined]
    pids = [np.array([p.pid for p in load.senders]) for load in rooms]
    motions = [Motion(len(load.senders)) for load in rooms]
    step = 0.01
    groups = max(1, round(1.0 / (run.rate * step)))     # senders split over `groups` steps
    frames: dict[bytes, bytes] = {}
    sent = k = 0
    tm0 = t0 = time.monotonic()
    watched = [*hub_pids, *redis_pids, os.getpid()]
    cpu0: list[float] = []
    while (t := time.monotonic() - t0) < seconds + WARM_S:
        if not rooms[0].counter.measuring and t >= WARM_S:
            for load in rooms:
                load.counter.measuring = True
            cpu0 = [cpu_seconds(p) for p in watched]
            if on_start is not None:
                await on_start()
            sent = 0
            tm0 = time.monotonic()
        for load, room_pids, motion in zip(rooms, pids, motions, strict=True):
            idx = np.arange(k % groups, len(load.senders), groups)
            qs = motion.q(idx, t)
            now = time.monotonic()
            load.counter.last_q[room_pids[idx]] = qs
            load.counter.last_t[room_pids[idx]] = now
            raw = qs.tobytes()
            for j, i in enumerate(idx.tolist()):
                q = raw[2 * j:2 * j + 2]
                f = frames.get(q)
                if f is None:
                    f = frames[q] = point_frame(q)
                load.senders[i].send(f)
            sent += len(idx)
        k += 1
        await asyncio.sleep(max(0.0, t0 + k * step - time.monotonic()))
    run.seconds = time.monotonic() - tm0
    cpu1 = [cpu_seconds(p) for p in watched]
    if on_end is not None:
        await on_end()
    for load in rooms:
        load.counter.measuring = False
    d = [b - a for a, b in zip(cpu0, cpu1, strict=True)]
    run.hub_cpu_s = sum(d[:len(hub_pids)])
    run.hub_cpu_each = d[:len(hub_pids)]
    run.redis_cpu_s = sum(d[len(hub_pids):-1])
    run.generator_cpu_s = d[-1]
    run.points_per_s = sent / run.seconds
    run.delivered_per_s = sum(load.counter.records for load in rooms) / run.seconds
    run.offered_per_s = sum(len(load.senders) * run.rate * len(load.viewers) for load in rooms)
    parts = [x for load in rooms for x in load.counter.latencies]
    lat = np.concatenate(parts) * 1000 if parts else np.array([])
    if not len(lat):            # nothing arrived in the window (a saturated configuration)
        lat = np.array([np.nan])
    run.p50_ms = float(np.percentile(lat, 50))
    run.p99_ms = float(np.percentile(lat, 99))
    for load in rooms:
        for p in [*load.senders, *load.viewers]:
            if p.transport is not None:
                p.transport.close()
    return run
