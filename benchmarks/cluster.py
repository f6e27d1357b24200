"""The cluster section: hubs in memory, on one Redis and on a Redis Cluster; a peer relay.

Ratios are read only at loads every configuration compared carries (delivered >= 99 % of the
updates the load asks for); the saturating load is its own table, said to be one. A real
``redis-server`` (no persistence) and a real three-master Redis Cluster (``tests/redis_cluster``,
the fixture of the cluster tests) are started here on free loopback ports and stopped after.

Redis's cost is counted three ways: its own counters (``INFO stats`` of every node: commands
and bytes in), its CPU (every node's process), and a subscriber of this benchmark on each room's
channel, which sees every message each hub publishes (each starts with the publishing hub's id)
and so counts messages per hub per room.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import os
import shutil
import socket
import subprocess
import time
from collections import Counter as Tally
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from redis.asyncio.cluster import ClusterPubSub, RedisCluster

from benchmarks.capacity import _Counter
from benchmarks.cluster_load import (
    ROOM,
    WARM_S,
    RoomLoad,
    Run,
    children,
    drive,
    peers_on,
    worker_sockets,
)
from benchmarks.cluster_peer import measure_node, peer_table
from benchmarks.cluster_report import (
    CARRIED,
    HEADER,
    RULE,
    SPREAD_ROOMS,
    TICK_HZ,
    one_more_core,
    row,
    targets,
)
from benchmarks.report import git_rev, write_section
from emolink.hub.cluster import keys as K
from emolink.hub.cluster.connect import open_client
from emolink.protocol import ROLE_SEND, ROLE_VIEW
from emolink.simulate import HubProcess

REDIS_START_TIMEOUT_S = 10.0
# (senders, Hz, receivers). LOW: a load one hub carries in memory, on Redis and on the
# cluster, for the ratios. AT_20K: the cross-hub latency target's 20k points/s, receivers
# on the other worker. SATURATE: the load that fills one hub's core (issue 11).
# Every connection of the load comes from 127.0.0.1, and every socket is connected before its
# handshake (to place it on a worker): the per-address and handshake limits, made for clients
# that each have an address of their own, are lifted for the generator's one address.
ONE_ADDRESS_MANY_CLIENTS = ("--max-handshakes", "100000", "--per-address", "100000",
                            "--unjoined-per-address", "100000", "--new-per-address", "100000")
LOW, QUICK_LOW = (1000, 10.0, 10), (50, 10.0, 3)
AT_20K, QUICK_20K = (2000, 10.0, 4), (60, 10.0, 3)
FEW, QUICK_FEW = (500, 10.0, 4), (20, 10.0, 3)
SATURATE, QUICK_SATURATE = (4000, 20.0, 50), (100, 10.0, 5)
SPREAD, QUICK_SPREAD = (2000, 10.0, 12), (60, 10.0, 6)    # SPREAD_ROOMS rooms, 2 receivers each
SECONDS, QUICK_SECONDS = 8.0, 2.0
PEER, QUICK_PEER = (1000, 10.0, 10), (50, 10.0, 3)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Backend:
    """Where the hubs keep rooms: a URL for ``--redis`` and the server processes' pids."""

    url: str
    pids: list[int]
    cluster: Any = None             # tests.redis_cluster.RedisClusterServer, for a cluster


@contextlib.contextmanager
def redis_server() -> Iterator[Backend]:
    """A real ``redis-server`` on a free loopback port, no persistence."""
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
        yield Backend(f"redis://127.0.0.1:{port}/0", [proc.pid])
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@contextlib.contextmanager
def redis_cluster() -> Iterator[Backend]:
    """A real three-master Redis Cluster (the cluster tests' fixture)."""
    from tests.redis_cluster import RedisClusterServer

    cluster = RedisClusterServer()
    try:
        cluster.start()
        cluster.create()
        yield Backend(cluster.url, [p.pid for p in cluster.procs if p is not None], cluster)
    finally:
        cluster.close()


def spread_rooms(backend: Backend, count: int) -> list[str]:
    """``count`` room names whose slots are spread evenly over the cluster's masters."""
    nodes = len(backend.cluster.ports)
    out: list[str] = []
    i = 0
    while len(out) < count:
        name = f"{ROOM}{i}"
        if backend.cluster.node_of(K.names_key(name)) == len(out) % nodes:
            out.append(name)
        i += 1
    return out


class RoomTap:
    """A subscriber on the rooms' channels (messages per publishing hub and room), and the
    servers' own counters (summed over every node)."""

    def __init__(self, url: str, rooms: list[str]) -> None:
        self.client, self.cluster = open_client(url)
        self.rooms = rooms
        self.counts: Tally[tuple[str, str]] = Tally()
        self.counting = False
        self._task: asyncio.Task[None] | None = None

    async def __aenter__(self) -> RoomTap:
        if isinstance(self.client, RedisCluster):
            await self.client.initialize()
        self.ps = self.client.pubsub()
        await self.ps.ssubscribe(*(K.channel(r) for r in self.rooms))
        self._task = asyncio.create_task(self._read())
        return self

    async def _read(self) -> None:
        while True:
            if isinstance(self.ps, ClusterPubSub):
                msg = await self.ps.get_sharded_message(ignore_subscribe_messages=True,
                                                        timeout=1.0)
            else:
                msg = await self.ps.get_message(ignore_subscribe_messages=True, timeout=1.0)
            if msg is not None and self.counting:
                hub = msg["data"][:K.HUB_ID_BYTES].decode(errors="replace")
                self.counts[hub, K.room_of_channel(msg["channel"])] += 1

    async def counters(self) -> tuple[int, int]:
        """(commands processed, bytes in) over every node."""
        if isinstance(self.client, RedisCluster):
            per_node = await self.client.info("stats", target_nodes=RedisCluster.PRIMARIES)
            infos = list(per_node.values())
        else:
            infos = [await self.client.info("stats")]
        return (sum(int(i["total_commands_processed"]) for i in infos),
                sum(int(i["total_net_input_bytes"]) for i in infos))

    async def __aexit__(self, *exc: object) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        await self.ps.aclose()
        await self.client.aclose()


async def _flush(backend: Backend) -> None:
    if backend.cluster is not None:
        for i in range(len(backend.cluster.ports)):
            backend.cluster._node(i).flushall()
        return
    client, _ = open_client(backend.url)
    await client.flushall()
    await client.aclose()


async def measure(name: str, load: tuple[int, float, int], seconds: float,
                  backend: Backend | None = None, workers: int = 1, rooms: int = 1) -> Run:
    """One configuration on fresh hub processes (Redis flushed first)."""
    from emolink.hub.config import raise_open_file_limit

    raise_open_file_limit()
    senders_n, rate, receivers_n = load
    extra: tuple[str, ...] = ONE_ADDRESS_MANY_CLIENTS
    names = [ROOM]
    if backend is not None:
        extra += ("--redis", backend.url, "--workers", str(workers))
        await _flush(backend)
        if rooms > 1:
            names = spread_rooms(backend, rooms)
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
        loads = []
        for r, room in enumerate(names):
            counter = _Counter()
            viewers = await peers_on(view_socks[r::len(names)], f"{host}:{hub.port}",
                                     ROLE_VIEW, "v", counter.on_message, room)
            senders = await peers_on(send_socks[r::len(names)], f"{host}:{hub.port}",
                                     ROLE_SEND, "s", room=room)
            loads.append(RoomLoad(counter, viewers, senders))
        run = Run(name, workers, senders_n, rate, receivers_n, cross_hub=workers > 1,
                  rooms=len(names))
        if backend is None:
            return await drive(run, loads, seconds, hub_pids)
        async with RoomTap(backend.url, names) as tap:
            before: list[tuple[int, int]] = []

            async def start() -> None:
                before.append(await tap.counters())
                tap.counting = True

            async def end() -> None:
                tap.counting = False
                after = await tap.counters()
                nodes = len(backend.pids)
                run.redis_cmds = after[0] - before[0][0] - nodes     # less our own INFO
                run.redis_bytes_in = after[1] - before[0][1]
            await drive(run, loads, seconds, hub_pids, backend.pids, start, end)
            run.published = dict(tap.counts)
        return run
    finally:
        await hub.stop()


# -- the section ---------------------------------------------------------------------------------

async def carried(name: str, load: tuple[int, float, int], seconds: float,
                  backend: Backend | None = None, workers: int = 1, rooms: int = 1,
                  again: bool = True) -> Run:
    """``measure``, once more if the load was not carried: the better of the two by delivered
    share (the machine is shared, and other work on it only ever lowers delivery)."""
    best = await measure(name, load, seconds, backend, workers, rooms)
    if again and best.carried < CARRIED:
        second = await measure(name, load, seconds, backend, workers, rooms)
        second.attempts = best.attempts = 2
        best = max(best, second, key=lambda r: r.carried)
    return best


async def saturate(name: str, load: tuple[int, float, int], seconds: float,
                   backend: Backend | None = None) -> Run:
    """``measure`` at a saturating load. Opening thousands of connections on a busy machine
    can outlast the hub's handshake timeout: then once more, and if it fails again a row that
    says so (this load is not what the comparisons read)."""
    for _ in range(2):
        try:
            return await measure(name, load, seconds, backend)
        except (ConnectionError, RuntimeError, TimeoutError) as exc:
            failed = exc
    run = Run(f"{name} (not every peer connected: {failed})", 1, *load)
    run.seconds = seconds
    return run


async def _all(quick: bool) -> dict[str, Run]:
    low, at20k, few = (QUICK_LOW, QUICK_20K, QUICK_FEW) if quick else (LOW, AT_20K, FEW)
    sat = QUICK_SATURATE if quick else SATURATE
    seconds = QUICK_SECONDS if quick else SECONDS
    carried_ = functools.partial(carried, again=not quick)   # a smoke run: each load once
    runs = {"mem": await carried_("1 hub, in memory", low, seconds)}
    with redis_server() as one:
        runs["one"] = await carried_("1 hub, Redis", low, seconds, one)
        runs["two"] = await carried_("2 workers, Redis", at20k, seconds, one, workers=2)
        runs["two_few"] = await carried_("2 workers, Redis", few, seconds, one, workers=2)
    with redis_cluster() as cl:
        runs["c_one"] = await carried_("1 hub, Redis Cluster", low, seconds, cl)
        runs["c_two"] = await carried_("2 workers, Redis Cluster", at20k, seconds, cl, workers=2)
        runs["c_spread"] = await carried_("2 workers, Redis Cluster",
                                          QUICK_SPREAD if quick else SPREAD, seconds, cl,
                                          workers=2, rooms=SPREAD_ROOMS)
        runs["c_sat"] = await saturate("1 hub, Redis Cluster", sat, seconds, cl)
    runs["mem_sat"] = await saturate("1 hub, in memory", sat, seconds)
    peer = QUICK_PEER if quick else PEER
    runs["peer_hub"] = await carried_("emolink hub, in memory", peer, seconds)
    runs["peer_node"] = await measure_node(peer, seconds, 0.0 if quick else CARRIED)
    return runs


def table(quick: bool = False) -> str:
    """Run the cluster configurations; return the BENCHMARKS.md section."""
    load_before = os.getloadavg()[0]
    runs = asyncio.run(_all(quick))
    load_after = os.getloadavg()[0]
    seconds = QUICK_SECONDS if quick else SECONDS
    carried_rows = [runs[k] for k in ("mem", "one", "c_one", "two", "two_few", "c_two",
                                      "c_spread")]
    lines = [
        "## Cluster: hubs on Redis and on a Redis Cluster (`scripts/bench`)", "",
        "The light generator (`benchmarks/rawclient.py`) drives every configuration, "
        f"{seconds:g} s measured after {WARM_S:g} s of warm-up, hubs at {TICK_HZ:g} Hz ticks. "
        "Redis: one real `redis-server` (no persistence) on loopback; Redis Cluster: three "
        "real masters on loopback (`redis-cli --cluster create`, no replicas). With "
        "`--workers 2` every sender is on worker 0 and every receiver on worker 1 (each "
        "connection's worker found from `/proc`), so every update and every latency sample "
        "crosses Redis. *Offered*: the updates the load asks for (points/s x viewers of the "
        "room); *delivered*: what reached the receivers. "
        f"**This machine has {os.cpu_count()} cores**, shared by the generator, Redis and "
        f"the hubs. This section was measured on {time.strftime('%Y-%m-%d %H:%M %Z')} at "
        f"commit {git_rev()} (`python -m benchmarks.cluster --write` writes it alone), "
        f"the machine's load average {load_before:.1f} before and {load_after:.1f} after "
        "(other work on it shows up as a generator that does not send its full rate, and "
        "as updates not delivered).", "",
        "Redis columns per hub: commands/s and bytes/s into Redis (`INFO stats` of every "
        "node, `total_commands_processed` and `total_net_input_bytes`, divided by hubs; "
        "deliveries out of Redis are not in them); Redis CPU is every node's process. "
        "Messages/s to a room: counted by a subscriber of this benchmark on each room's "
        "channel, per publishing hub and room (the most of any). Updates per hub "
        "CPU-second: delivered updates over all hub processes' CPU (Redis's not included).",
        "", "### At loads every configuration carries", "",
        "A row whose load was not carried (delivered below "
        f"{100 * CARRIED:.0f}%) was measured once more and the better of the two is shown "
        "(*runs* 2): other work on this shared machine only ever lowers delivery.", "",
        HEADER.replace("| configuration |", "| configuration | runs |"),
        RULE.replace("|---|", "|---|---:|", 1),
        *(row(r).replace(f"| {r.name} |", f"| {r.name} | {r.attempts} |", 1)
          for r in carried_rows),
        "", "### Saturation (a separate question: how far one hub goes)", "",
        "The load that fills one hub's core: the generator needs most of the other one, so "
        "these rows say where a hub stops, not how configurations compare.", "", HEADER, RULE,
        *(row(runs[k]) for k in ("mem_sat", "c_sat")),
        "", *targets(runs), "", *one_more_core(runs),
    ]
    lines += peer_table(runs["peer_hub"], runs["peer_node"], CARRIED)
    if quick:
        lines.append("\n(quick smoke run: small loads, not the targets' configuration)")
    return "\n".join(lines)


if __name__ == "__main__":
    import sys

    body = table("--quick" in sys.argv)
    print(body)
    if "--write" in sys.argv:           # replace the cluster section of BENCHMARKS.md
        write_section("cluster", body)
