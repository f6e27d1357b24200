"""The cluster section: one hub in memory, one hub on Redis, ``--workers 2`` on Redis; a peer.

Every configuration gets the same load from the light generator of ``benchmarks/rawclient.py``
(pre-encoded frames, every sender's point changing at its rate, receivers counting records, a few
of them matching records to send times for latency). A real ``redis-server`` is started here on a
free loopback port, without persistence, and stopped after.

With ``--workers 2`` the kernel spreads connections over the two worker processes
(SO_REUSEPORT), so which worker a connection reaches is not ours to choose. The generator opens
plain TCP connections, finds the worker that accepted each one (the server side's socket inode in
``/proc/net/tcp`` against each worker's open files), keeps senders on worker 0 and receivers on
worker 1 and closes the surplus before any handshake: every delivery then crosses Redis.

Redis's cost is counted three ways: its own counters (``INFO stats``: commands and bytes in),
its CPU, and a subscriber of this benchmark on the room's channel, which sees every message each
hub publishes (each starts with the publishing hub's id) and so counts messages per hub per room.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import shutil
import socket
import subprocess
import time
from collections import Counter as Tally
from collections.abc import AsyncIterator, Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import redis.asyncio as aioredis

from benchmarks.capacity import PROBES, _Counter
from benchmarks.rawclient import Motion, RawPeer, point_frame
from emolink.hub.cluster import keys as K
from emolink.model import EmotionModel
from emolink.protocol import ROLE_SEND, ROLE_VIEW
from emolink.simulate import HubProcess, cpu_seconds

ROOM = "bench"
TICK_HZ = 20.0
WARM_S = 1.0
REDIS_START_TIMEOUT_S = 10.0
CONNECT_TIMEOUT_S = 90.0
CLASSIFY_TIMEOUT_S = 10.0
CONNECT_ROUNDS = 8               # rounds of over-connecting to fill each worker's share
CONNECT_BATCH = 200

# (senders, Hz, receivers). SATURATE is the load that fills one hub's core (issue 11: 4000
# senders at 20 Hz); AT_20K the cross-hub latency target's 20k points/s, the second sender count
# for the messages-per-tick target.
SATURATE, AT_20K = (4000, 20.0, 50), (2000, 10.0, 50)
QUICK_SATURATE, QUICK_20K = (100, 10.0, 5), (50, 10.0, 5)
# A second load below saturation for the messages-per-tick target: a saturated hub skips
# ticks, and publishing less than once a tick then says nothing about the bound.
FEW, QUICK_FEW = (500, 10.0, 50), (20, 10.0, 5)
SECONDS, QUICK_SECONDS = 8.0, 2.0
# The peer comparison: a load both the hub and the Node relay carry on one core.
PEER, QUICK_PEER = (1000, 10.0, 10), (50, 10.0, 3)
NODE_RELAY = Path(__file__).resolve().parent / "node_relay"
NODE_START_TIMEOUT_S = 15.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def redis_server() -> Iterator[tuple[str, int]]:
    """A real ``redis-server`` on a free loopback port, no persistence: yields (url, pid)."""
    exe = shutil.which("redis-server")
    if exe is None:
        raise RuntimeError("redis-server is missing (Debian: apt-get install redis-server)")
    port = free_port()
    proc = subprocess.Popen(
        [exe, "--port", str(port), "--bind", "127.0.0.1", "--save", "", "--appendonly", "no",
         "--protected-mode", "yes"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + REDIS_START_TIMEOUT_S
        while True:
            try:
                with socket.create_connection(("127.0.0.1", port), 0.2) as s:
                    s.sendall(b"PING\r\n")
                    if s.recv(16).startswith(b"+PONG"):
                        break
            except OSError:
                if time.monotonic() > deadline:
                    raise RuntimeError("redis-server did not start") from None
                time.sleep(0.05)
        yield f"redis://127.0.0.1:{port}/0", proc.pid
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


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
                   ) -> list[RawPeer]:
    """Websocket peers (handshake, HELLO) on already connected sockets; wait for WELCOME."""
    loop = asyncio.get_running_loop()
    model_id = EmotionModel.builtin().id if roles == ROLE_VIEW else None
    peers: list[RawPeer] = []
    t0 = time.monotonic()
    for start in range(0, len(socks), CONNECT_BATCH):
        made = await asyncio.gather(*(loop.create_connection(
            lambda i=i: RawPeer(host, ROOM, f"{prefix}{i:05d}", roles, model_id, on_message),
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
    redis_cpu_s: float = 0.0
    generator_cpu_s: float = 0.0
    redis_cmds: int = 0
    redis_bytes_in: int = 0
    published: dict[str, int] = field(default_factory=dict)    # hub id -> messages to the room
    cross_hub: bool = False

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
        """Messages to the room per second from the hub that published most."""
        return max(self.published.values(), default=0) / self.seconds


async def drive(run: Run, viewers: list[RawPeer], senders: list[RawPeer], counter: _Counter,
                seconds: float, hub_pids: list[int], redis_pid: int = 0,
                on_start: Callable[[], Any] | None = None,
                on_end: Callable[[], Any] | None = None) -> Run:
    """Send every sender's point at ``run.rate`` for warm-up + ``seconds``; fill ``run``."""
    for i, v in enumerate(viewers):
        v.probe = i < PROBES                   # type: ignore[attr-defined]
    pids = np.array([p.pid for p in senders])
    n = len(senders)
    motion = Motion(n)
    step = 0.01
    groups = max(1, round(1.0 / (run.rate * step)))     # senders split over `groups` steps
    frames: dict[bytes, bytes] = {}
    sent = k = 0
    tm0 = t0 = time.monotonic()
    cpu0: list[float] = []
    while (t := time.monotonic() - t0) < seconds + WARM_S:
        if not counter.measuring and t >= WARM_S:
            counter.measuring = True
            cpu0 = [cpu_seconds(p) for p in [*hub_pids, redis_pid, os.getpid()] if p]
            if on_start is not None:
                await on_start()
            sent = 0
            tm0 = time.monotonic()
        idx = np.arange(k % groups, n, groups)
        qs = motion.q(idx, t)
        now = time.monotonic()
        counter.last_q[pids[idx]] = qs
        counter.last_t[pids[idx]] = now
        raw = qs.tobytes()
        for j, i in enumerate(idx.tolist()):
            q = raw[2 * j:2 * j + 2]
            f = frames.get(q)
            if f is None:
                f = frames[q] = point_frame(q)
            senders[i].send(f)
        sent += len(idx)
        k += 1
        await asyncio.sleep(max(0.0, t0 + k * step - time.monotonic()))
    run.seconds = time.monotonic() - tm0
    cpu1 = [cpu_seconds(p) for p in [*hub_pids, redis_pid, os.getpid()] if p]
    if on_end is not None:
        await on_end()
    counter.measuring = False
    d = [b - a for a, b in zip(cpu0, cpu1, strict=True)]
    run.hub_cpu_s = sum(d[:len(hub_pids)])
    run.redis_cpu_s = d[len(hub_pids)] if redis_pid else 0.0
    run.generator_cpu_s = d[-1]
    run.points_per_s = sent / run.seconds
    run.delivered_per_s = counter.records / run.seconds
    lat = np.concatenate(counter.latencies) * 1000 if counter.latencies else np.array([])
    if not len(lat):            # nothing arrived in the window (a saturated configuration)
        lat = np.array([np.nan])
    run.p50_ms = float(np.percentile(lat, 50))
    run.p99_ms = float(np.percentile(lat, 99))
    for p in [*senders, *viewers]:
        if p.transport is not None:
            p.transport.close()
    return run


class RoomTap:
    """A subscriber on the room's channel: messages per publishing hub in a window."""

    def __init__(self, url: str) -> None:
        self.client = aioredis.from_url(url)
        self.counts: Tally[str] = Tally()
        self.counting = False
        self._task: asyncio.Task[None] | None = None

    async def __aenter__(self) -> RoomTap:
        info = await self.client.info("server")
        sharded = int(str(info["redis_version"]).split(".")[0]) >= K.SHARDED_PUBSUB_VERSION
        self.ps = self.client.pubsub(ignore_subscribe_messages=True)
        if sharded:
            await self.ps.ssubscribe(K.channel(ROOM))
        else:
            await self.ps.subscribe(K.channel(ROOM))
        self._task = asyncio.create_task(self._read())
        return self

    async def _read(self) -> None:
        while True:
            msg = await self.ps.get_message(ignore_subscribe_messages=True, timeout=1.0)
            if msg is not None and self.counting:
                self.counts[msg["data"][:K.HUB_ID_BYTES].decode(errors="replace")] += 1

    async def counters(self) -> tuple[int, int]:
        info = await self.client.info("stats")
        return int(info["total_commands_processed"]), int(info["total_net_input_bytes"])

    async def __aexit__(self, *exc: object) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        await self.ps.aclose()
        await self.client.aclose()


async def measure(name: str, load: tuple[int, float, int], seconds: float,
                  redis: tuple[str, int] | None = None, workers: int = 1) -> Run:
    """One configuration on fresh hub processes (Redis flushed first)."""
    from emolink.hub.config import raise_open_file_limit

    raise_open_file_limit()
    senders_n, rate, receivers_n = load
    extra: tuple[str, ...] = ()
    if redis is not None:
        extra = ("--redis", redis[0], "--workers", str(workers))
        client = aioredis.from_url(redis[0])
        await client.flushall()
        await client.aclose()
    hub = await HubProcess.start(*extra, tick_hz=TICK_HZ)
    try:
        host = "127.0.0.1"
        hub_pids = [hub.pid]
        if workers > 1:
            await asyncio.sleep(0.5)
            hub_pids = children(hub.pid)
            if len(hub_pids) != workers:
                raise RuntimeError(f"expected {workers} workers, found {hub_pids}")
            send_socks, view_socks = await worker_sockets(host, hub.port, hub_pids,
                                                          [senders_n, receivers_n])
        else:
            both = (await worker_sockets(host, hub.port, hub_pids,
                                         [senders_n + receivers_n]))[0]
            view_socks, send_socks = both[:receivers_n], both[receivers_n:]
        counter = _Counter()
        viewers = await peers_on(view_socks, f"{host}:{hub.port}", ROLE_VIEW, "v",
                                 counter.on_message)
        senders = await peers_on(send_socks, f"{host}:{hub.port}", ROLE_SEND, "s")
        run = Run(name, workers, senders_n, rate, receivers_n, cross_hub=workers > 1)
        if redis is None:
            return await drive(run, viewers, senders, counter, seconds, hub_pids)
        async with RoomTap(redis[0]) as tap:
            before: list[tuple[int, int]] = []

            async def start() -> None:
                before.append(await tap.counters())
                tap.counting = True

            async def end() -> None:
                tap.counting = False
                after = await tap.counters()
                run.redis_cmds = after[0] - before[0][0] - 1      # less our own INFO
                run.redis_bytes_in = after[1] - before[0][1]
            await drive(run, viewers, senders, counter, seconds, hub_pids, redis[1], start, end)
            run.published = dict(tap.counts)
        return run
    finally:
        await hub.stop()


# -- the peer: a Node relay with ws -------------------------------------------------------------

def install_node_relay() -> None:
    """``npm install`` into benchmarks/node_relay when its node_modules is missing."""
    if (NODE_RELAY / "node_modules" / "ws").is_dir():
        return
    npm = shutil.which("npm")
    if npm is None or shutil.which("node") is None:
        raise RuntimeError("node and npm are needed for the peer relay (Node >= 18)")
    subprocess.run([npm, "install", "--no-audit", "--no-fund", "--silent"], cwd=NODE_RELAY,
                   check=True, timeout=300)


@contextlib.asynccontextmanager
async def node_relay() -> AsyncIterator[tuple[int, int]]:
    """``node relay.js`` on a free loopback port: yields (port, pid)."""
    install_node_relay()
    proc = await asyncio.create_subprocess_exec(
        shutil.which("node") or "node", str(NODE_RELAY / "relay.js"), "0",
        stdout=asyncio.subprocess.PIPE)
    try:
        assert proc.stdout is not None
        line = await asyncio.wait_for(proc.stdout.readline(), NODE_START_TIMEOUT_S)
        if not line.startswith(b"listening "):
            raise RuntimeError(f"node relay did not start: {line!r}")
        yield int(line.split()[1]), proc.pid
    finally:
        if proc.returncode is None:
            proc.terminate()
            try:
                await asyncio.wait_for(proc.wait(), 5.0)
            except TimeoutError:
                proc.kill()
                await proc.wait()


async def measure_node(load: tuple[int, float, int], seconds: float) -> Run:
    """The Node relay under ``load`` from the same generator as the hubs."""
    senders_n, rate, receivers_n = load
    async with node_relay() as (port, pid):
        host = "127.0.0.1"
        both = (await worker_sockets(host, port, [pid], [senders_n + receivers_n]))[0]
        counter = _Counter()
        viewers = await peers_on(both[:receivers_n], f"{host}:{port}", ROLE_VIEW, "v",
                                 counter.on_message)
        senders = await peers_on(both[receivers_n:], f"{host}:{port}", ROLE_SEND, "s")
        run = Run("Node ws relay, each point at once", 1, senders_n, rate, receivers_n)
        return await drive(run, viewers, senders, counter, seconds, [pid])


def peer_table(hub: Run, node: Run) -> list[str]:
    lines = [
        "", "### The peer: a relay written with Node's `ws`", "",
        "What a chat app might write instead (`benchmarks/node_relay/relay.js`, `ws` pinned in "
        "its `package.json`, installed there by the bench when missing): each incoming point "
        "is sent at once to every viewer as its own websocket message (a FRAME of one record, "
        "so the generator counts it as it counts the hub's), with no ticks, coalescing, limits "
        "or backpressure. It reads the generator's HELLO only for its role, answers a "
        "WELCOME-shaped message with an id, and forwards POINTs. Same generator and load for "
        "both; CPU is the server process's user + system time.", "",
        "| server | senders | Hz | receivers | points sent/s | updates delivered/s | p50 ms | "
        "p99 ms | server CPU % | updates per CPU-second |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in (hub, node):
        lines.append(f"| {r.name} | {r.senders} | {r.rate:g} | {r.receivers} | "
                     f"{r.points_per_s:,.0f} | {r.delivered_per_s:,.0f} | {r.p50_ms:.1f} | "
                     f"{r.p99_ms:.1f} | {r.hub_cpu_percent:.0f} | {r.per_cpu_second:,.0f} |")
    lines += ["", f"Per CPU-second the hub delivers "
              f"{hub.per_cpu_second / max(node.per_cpu_second, 1e-9):.1f}x the relay's updates "
              "(the hub sends each viewer one frame per tick holding every change; the relay "
              "one message per point and viewer)."]
    return lines


# -- the section ---------------------------------------------------------------------------------

def _row(r: Run) -> str:
    cmds, nbytes = r.redis_per_hub() if r.hubs and r.redis_cmds else (float("nan"),) * 2
    pub = f"{r.max_published_per_s:.1f}" if r.published else "-"
    redis = "- | -" if not r.redis_cmds else f"{cmds:,.0f} | {nbytes:,.0f}"
    rcpu = f"{100 * r.redis_cpu_s / r.seconds:.0f}" if r.redis_cmds else "-"
    return (f"| {r.name} | {r.senders} | {r.rate:g} | {r.receivers} | {r.points_per_s:,.0f} | "
            f"{r.delivered_per_s:,.0f} | {r.p50_ms:.1f} | {r.p99_ms:.1f} | "
            f"{r.hub_cpu_percent:.0f} | {rcpu} | {redis} | {pub} | {r.per_cpu_second:,.0f} |")


async def _all(quick: bool) -> list[Run]:
    sat, low = (QUICK_SATURATE, QUICK_20K) if quick else (SATURATE, AT_20K)
    few = QUICK_FEW if quick else FEW
    seconds = QUICK_SECONDS if quick else SECONDS
    runs = [await measure("1 hub, in memory", sat, seconds)]
    with redis_server() as redis:
        runs.append(await measure("1 hub, Redis", sat, seconds, redis))
        runs.append(await measure("2 workers, Redis", sat, seconds, redis, workers=2))
        runs.append(await measure("2 workers, Redis", low, seconds, redis, workers=2))
        runs.append(await measure("2 workers, Redis", few, seconds, redis, workers=2))
    peer = QUICK_PEER if quick else PEER
    runs.append(await measure("emolink hub, in memory", peer, seconds))
    runs.append(await measure_node(peer, seconds))
    return runs


def table(quick: bool = False) -> str:
    """Run the cluster configurations; return the BENCHMARKS.md section."""
    runs = asyncio.run(_all(quick))
    mem, one, two_sat, two_low, two_few, peer_hub, peer_node = runs
    runs = runs[:5]
    seconds = QUICK_SECONDS if quick else SECONDS
    ok = lambda c: "yes" if c else "**no**"  # noqa: E731
    ratio = one.delivered_per_s / max(mem.delivered_per_s, 1e-9)
    eff = one.per_cpu_second / max(mem.per_cpu_second, 1e-9)
    pubs = [(r.senders, r.max_published_per_s) for r in (two_few, two_low)]
    lines = [
        "## Cluster: hubs on Redis (`scripts/bench`)", "",
        f"One room, one load for every configuration: {mem.senders} senders at {mem.rate:g} Hz "
        f"and {mem.receivers} receivers from the light generator (`benchmarks/rawclient.py`), "
        f"{seconds:g} s measured after {WARM_S:g} s of warm-up, hubs at {TICK_HZ:g} Hz ticks, "
        "a real `redis-server` (no persistence) on loopback. With `--workers 2` every sender is "
        "on worker 0 and every receiver on worker 1 (each connection's worker found from "
        "`/proc`), so every update and every latency sample crosses Redis. "
        f"**This machine has {os.cpu_count()} cores**, shared by the generator, Redis and the "
        "hubs: two workers cannot show two cores' worth of hub here, and each configuration's "
        "CPU columns say where the time went.", "",
        "Redis columns per hub: commands/s and bytes/s into Redis (`INFO stats`, "
        "`total_commands_processed` and `total_net_input_bytes`, divided by hubs; "
        "subscriptions' deliveries out of Redis are not in them). Messages/s to the room: "
        "counted by a subscriber of this benchmark on the room's channel, per publishing hub "
        "(the most of any hub). Updates per CPU-second: delivered updates over all hub "
        "processes' CPU (Redis's not included; it has its own column).", "",
        "| configuration | senders | Hz | receivers | points sent/s | updates delivered/s | "
        "p50 ms | p99 ms | hub CPU % | Redis CPU % | Redis commands/s per hub | "
        "Redis bytes/s per hub | messages/s to the room per hub | updates per hub "
        "CPU-second |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        *(_row(r) for r in runs),
        "", f"At {two_sat.senders} senders x {two_sat.rate:g} Hz the generator alone needs "
        "most of a core, so two workers share what is left with it and with Redis and fall "
        "behind (ticks skipped, few messages published); the rows below saturation are the ones "
        "the targets read.",
        "", "| target | measured | met |", "|---|---:|:---|",
        f"| Redis messages per hub per room <= tick rate ({TICK_HZ:g}/s), whatever the number "
        f"of senders | " + ", ".join(f"{p:.1f}/s at {s} senders" for s, p in pubs) + " | "
        f"{ok(all(0 < p <= TICK_HZ * 1.02 for _, p in pubs))} |",
        f"| cross-hub p99 <= 150 ms at 20k points/s | p99 {two_low.p99_ms:.1f} ms at "
        f"{two_low.points_per_s:,.0f} points/s | "
        f"{ok(two_low.p99_ms <= 150 and two_low.points_per_s >= 20000 * 0.98)} |",
        f"| 1 hub on Redis within 25% of 1 hub in memory (updates delivered/s) | "
        f"{100 * ratio:.0f}% ({one.delivered_per_s:,.0f} vs {mem.delivered_per_s:,.0f}/s) | "
        f"{ok(ratio >= 0.75)} |",
        f"| ... and in hub CPU per delivered update | {100 * eff:.0f}% "
        f"({one.per_cpu_second:,.0f} vs {mem.per_cpu_second:,.0f} updates per CPU-second) | "
        f"{ok(eff >= 0.75)} |",
    ]
    lines += peer_table(peer_hub, peer_node)
    if quick:
        lines.append("\n(quick smoke run: small loads, not the targets' configuration)")
    return "\n".join(lines)


if __name__ == "__main__":
    import sys

    print(table("--quick" in sys.argv))
