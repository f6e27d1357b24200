"""The lecture bench's load: child processes of raw websocket clients (``benchmarks.rawclient``).

Each child is ``python -m benchmarks.lecture_clients ROLE '{json}'``: it connects its clients,
prints ``ready {json}``, waits for ``go T0`` on stdin (``benchmarks.netlink.child``), runs until
``T0 + seconds``, saves its logs (numpy) to ``out`` and prints ``done``. Times are
``time.monotonic()``: the same clock in every process and network namespace.

- ``senders``: ``n`` senders named ``s00000``.. from ``base`` (so the seat order is the index
  order), each from its own loopback address; each wanders in bursts (``BURST`` changes
  ``BURST_STEP_S`` apart, then a pause drawn so that the mean is ``rate`` changes a second).
  Logs every change sent.
- ``viewers``: ``n`` viewers, each subscribed to a window of ``faces`` seats at a random offset,
  paging up or down now and then (every ``scroll_s`` on average); with ``teacher``, one more
  viewer subscribed to nothing (the overview: SUMMARY only). Logs every point record that is a
  change of a face already shown (not the joins that fill a window), bytes per viewer, and the
  teacher's SUMMARY arrivals.
- ``gprs``: one viewer through the delay proxy (the client side of ``benchmarks.netlink``: run
  in the client's namespace), subscribed to ``faces`` seats; logs its table 10 times a second
  and its SUMMARY arrivals.
"""

from __future__ import annotations

import asyncio
import json
import sys
import time
from typing import Any

import msgpack
import numpy as np

from benchmarks.netlink.child import Log, ready_then_go, save, sleep_until
from benchmarks.rawclient import RawPeer, client_frame, point_frame, source_address
from emolink.protocol import ROLE_SEND, ROLE_VIEW, MsgType, Subscribe

ROOM = "lecture"
BURST = 4                 # changes in a burst ...
BURST_STEP_S = 0.25       # ... this far apart
STEP = 0.08               # how far a point moves per change (about 10 quanta)
LOOP_S = 0.02
FRAME, SUMMARY, ERROR = MsgType.FRAME, MsgType.SUMMARY, MsgType.ERROR


def gap_mean(rate: float) -> float:
    """The mean pause between bursts for ``rate`` changes a second on average."""
    return max(0.0, BURST / rate - BURST * BURST_STEP_S)


async def connect(host: str, port: int, names: list[str], roles: int, base: int,
                  on_message: Any = None, batch: int = 200, local: bool = True,
                  timeout: float = 300.0, retries: list[int] | None = None) -> list[RawPeer]:
    """Peers named ``names``, peer i from loopback address ``base + i``, in batches. A peer
    refused or closed before its WELCOME tries again after a backoff, as any client does (a
    cluster's hub refuses FULL while its Redis node is behind); ``retries`` counts them."""
    loop = asyncio.get_running_loop()
    peers: list[RawPeer | None] = [None] * len(names)
    deadline = time.monotonic() + timeout

    async def one(i: int) -> None:
        delay = 0.5
        while True:
            try:
                _, p = await loop.create_connection(
                    lambda: RawPeer(f"{host}:{port}", ROOM, names[i], roles, None, on_message),
                    host, port, local_addr=source_address(host, base + i) if local else None)
                peers[i] = await asyncio.wait_for(p.joined, max(1.0, deadline - time.monotonic()))
                return
            except (ConnectionError, OSError):
                if time.monotonic() + delay > deadline:
                    raise
                if retries is not None:
                    retries.append(i)
                await asyncio.sleep(delay * (0.5 + np.random.random()))
                delay = min(delay * 2, 4.0)

    for start in range(0, len(names), batch):
        await asyncio.gather(*(one(i) for i in range(start, min(len(names), start + batch))))
    return [p for p in peers if p is not None]


async def senders(cfg: dict[str, Any]) -> None:
    n, base, rate = cfg["n"], cfg["base"], cfg["rate"]
    rng = np.random.default_rng(cfg["seed"])
    retried: list[int] = []
    peers = await connect(cfg["host"], cfg["port"], [f"s{base + i:05d}" for i in range(n)],
                          ROLE_SEND, base, retries=retried)
    pos = rng.uniform(-0.9, 0.9, (n, 2))
    heading = np.zeros((n, 2))
    left = np.zeros(n, dtype=np.int64)                # changes left in the current burst
    sends = Log()

    def send(i: int, now: float) -> None:
        q = np.rint((pos[i] + 1.0) * 127.0).astype(np.uint8)
        peers[i].send(point_frame(q.tobytes()))
        sends.add(peers[i].pid, int(q[0]) << 8 | int(q[1]), now)

    for i in range(n):                                # everyone has a point to start with
        send(i, time.monotonic())
    # A steady state from the start: pauses are memoryless, so each one's first burst is a
    # pause away.
    next_t = time.monotonic() + rng.exponential(gap_mean(rate), n)
    stop = asyncio.Event()

    async def wander() -> None:
        while not stop.is_set():
            now = time.monotonic()
            for i in np.flatnonzero(next_t <= now).tolist():
                if left[i] == 0:                      # a burst starts: a new heading
                    angle = rng.uniform(0, 2 * np.pi)
                    heading[i] = (np.cos(angle) * STEP, np.sin(angle) * STEP)
                    left[i] = BURST
                p = pos[i] + heading[i]
                heading[i] = np.where(np.abs(p) > 0.95, -heading[i], heading[i])
                pos[i] = np.clip(p, -0.95, 0.95)
                send(i, now)
                left[i] -= 1
                next_t[i] = now + (BURST_STEP_S if left[i] else rng.exponential(gap_mean(rate)))
            await asyncio.sleep(LOOP_S)

    task = asyncio.ensure_future(wander())
    t0 = await ready_then_go({"n": len(peers), "retries": len(retried)})
    await sleep_until(t0 + cfg["seconds"])
    stop.set()
    await task
    save(cfg["out"], {"closed": sum(p.closed for p in peers), "retries": len(retried)},
         **sends.arrays("send"))
    for p in peers:
        if p.transport is not None:
            p.transport.abort()
    print("done", flush=True)


class Faces:
    """What viewers are shown: changes of faces they hold (not joins), and SUMMARY arrivals."""

    def __init__(self) -> None:
        self.seen = Log()
        self.summaries: list[tuple[float, int, int]] = []      # (t, bytes, participants)
        self.errors: list[str] = []

    def on_message(self, peer: RawPeer, data: bytes, now: float) -> None:
        kind = data[1] if len(data) > 1 else -1
        if kind == SUMMARY:
            self.summaries.append((now, len(data), int(msgpack.unpackb(data)[2])))
        elif kind == FRAME:
            msg = msgpack.unpackb(data)
            if msg[2] & 1:                          # FULL: a window filled, not a change
                return
            joined = set(msg[4][0::2])
            pts: bytes = msg[3]
            for k in range(0, len(pts) - 3, 4):
                pid = pts[k] << 8 | pts[k + 1]
                if pid not in joined:
                    self.seen.add(pid, pts[k + 2] << 8 | pts[k + 3], now)
        elif kind == ERROR:
            text = str(msgpack.unpackb(data)[2])
            if "SUBSCRIBE to the ones you show" not in text:    # before its SUBSCRIBE: expected
                self.errors.append(text)


def subscribe(peer: RawPeer, offset: int, count: int) -> None:
    peer.send(client_frame(Subscribe(offset, count).serialize()))


async def viewers(cfg: dict[str, Any]) -> None:
    n, faces, total = cfg["n"], cfg["faces"], cfg["participants"]
    rng = np.random.default_rng(cfg["seed"])
    seen = Faces()
    teacher = Faces()
    peers = await connect(cfg["host"], cfg["port"], [f"v{cfg['base'] + i:03d}" for i in range(n)],
                          ROLE_VIEW, 20_000 + cfg["base"], seen.on_message, retries=[])
    offsets = rng.integers(0, max(1, total - faces), n)
    for p, off in zip(peers, offsets.tolist(), strict=True):
        subscribe(p, off, faces)
    overview = []
    if cfg["teacher"]:
        overview = await connect(cfg["host"], cfg["port"], ["teacher"], ROLE_VIEW, 30_000,
                                 teacher.on_message)
        subscribe(overview[0], 0, 0)
    t0 = await ready_then_go({"n": len(peers)})
    start, end = t0 + cfg["warm"], t0 + cfg["seconds"]
    next_scroll = time.monotonic() + rng.exponential(cfg["scroll_s"], n)
    scrolls = 0
    b0: list[int] = []
    while (now := time.monotonic()) < end:
        if not b0 and now >= start:
            b0 = [p.bytes_in for p in peers]
        for i in np.flatnonzero(next_scroll <= now).tolist():
            step = faces if rng.random() < 0.5 else -faces         # a page down or up
            offsets[i] = int(np.clip(offsets[i] + step, 0, max(0, total - faces)))
            subscribe(peers[i], int(offsets[i]), faces)
            next_scroll[i] = now + rng.exponential(cfg["scroll_s"])
            scrolls += 1
        await asyncio.sleep(0.05)
    took = time.monotonic() - start
    per_viewer = [(p.bytes_in - b) / took for p, b in zip(peers, b0 or [0] * n, strict=True)]
    save(cfg["out"], {"closed": sum(p.closed for p in peers + overview), "scrolls": scrolls,
                      "errors": seen.errors[:3] + teacher.errors[:3]},
         **seen.seen.arrays("seen"), bytes_per_s=np.array(per_viewer),
         summary=np.array(teacher.summaries, dtype=np.float64).reshape(-1, 3))
    for p in peers + overview:
        if p.transport is not None:
            p.transport.abort()
    print("done", flush=True)


async def gprs(cfg: dict[str, Any]) -> None:
    from benchmarks.netlink.proxy import DelayProxy

    proxy = DelayProxy((cfg["hub"][0], cfg["hub"][1]), cfg["delay_s"], 0.0)
    await proxy.start()
    table: dict[int, int] = {}
    seen = Faces()

    def on_message(peer: RawPeer, data: bytes, now: float) -> None:
        if len(data) > 1 and data[1] == FRAME:
            msg = msgpack.unpackb(data)
            if msg[2] & 1:
                table.clear()
            for pid in msg[4][0::2]:
                table.setdefault(pid, 127 << 8 | 127)
            pts: bytes = msg[3]
            for k in range(0, len(pts) - 3, 4):
                table[pts[k] << 8 | pts[k + 1]] = pts[k + 2] << 8 | pts[k + 3]
            for pid in msg[5]:
                table.pop(pid, None)
        seen.on_message(peer, data, now)

    peer, = await connect("127.0.0.1", proxy.port, ["gprs viewer"], ROLE_VIEW, 0, on_message,
                          local=False, timeout=60.0)
    subscribe(peer, cfg["offset"], cfg["faces"])
    t0 = await ready_then_go({"n": 1})
    rows: list[tuple[float, list[int], list[int]]] = []
    while (now := time.monotonic()) < t0 + cfg["seconds"]:
        rows.append((now, list(table), list(table.values())))
        await asyncio.sleep(0.1)
    save(cfg["out"], {"closed": peer.closed, "bytes_in": peer.bytes_in},
         table_t=np.array([t for t, _, _ in rows]),
         table_n=np.array([len(i) for _, i, _ in rows]),
         table_id=np.array([p for _, i, _ in rows for p in i], dtype=np.int32),
         table_q=np.array([q for _, _, qs in rows for q in qs], dtype=np.int32),
         summary=np.array(seen.summaries, dtype=np.float64).reshape(-1, 3))
    if peer.transport is not None:
        peer.transport.abort()
    await proxy.close()
    print("done", flush=True)


ROLES = {"senders": senders, "viewers": viewers, "gprs": gprs}

if __name__ == "__main__":
    from emolink.hub.config import raise_open_file_limit

    raise_open_file_limit()
    asyncio.run(ROLES[sys.argv[1]](json.loads(sys.argv[2])))
