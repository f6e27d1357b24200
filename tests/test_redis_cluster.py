"""Hubs on a real three-master Redis Cluster: rooms on different shards, faults of one node."""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import AsyncIterator
from typing import Any

from emolink.hub import Hub, HubConfig
from emolink.hub.cluster import keys as K
from emolink.hub.cluster.keys import dead_hub_gone
from emolink.protocol import ErrorCode, Frame, quantise
from emolink.receiver import Receiver
from emolink.sender import Sender

from .helpers import until
from .redis_cluster import RedisClusterServer

FAST = {"heartbeat_ttl": 1.5, "reap_interval": 0.5}


def run(coro: Any) -> None:
    asyncio.run(asyncio.wait_for(coro, 120))


@contextlib.asynccontextmanager
async def cluster_hub(url: str, **config: Any) -> AsyncIterator[Hub]:
    hub = Hub(HubConfig(host="127.0.0.1", port=0, redis=url, **{**FAST, **config}))
    async with hub.running():
        assert hub.cluster is not None
        await until(lambda: hub.cluster is not None and hub.cluster.up, timeout=10.0,
                    what="hub joined the cluster")
        yield hub


def rooms_on(cluster: RedisClusterServer, nodes: list[int], prefix: str = "room") -> list[str]:
    """A room name whose keys live on each of ``nodes`` (by the cluster's slot map)."""
    out = []
    for want in nodes:
        i = 0
        while cluster.node_of(K.names_key(f"{prefix}{i}")) != want or f"{prefix}{i}" in out:
            i += 1
        out.append(f"{prefix}{i}")
    return out


def hub_node(cluster: RedisClusterServer, hub: Hub) -> int:
    assert hub.cluster is not None
    return cluster.node_of(K.own_key(hub.cluster.id))


def test_rooms_on_two_shards_across_two_hubs(redis_cluster: RedisClusterServer) -> None:
    r1, r2 = rooms_on(redis_cluster, [0, 1])

    async def main() -> None:
        async with cluster_hub(redis_cluster.url, max_participants=2) as a, \
                cluster_hub(redis_cluster.url, max_participants=2) as b:
            async with contextlib.AsyncExitStack() as stack:
                enter = stack.enter_async_context
                v1 = await enter(Receiver(b.url, r1))
                v2 = await enter(Receiver(a.url, r2))
                s1a = await enter(Sender(a.url, r1, "Aiko"))
                s1b = await enter(Sender(b.url, r1, "Ben"))
                s2b = await enter(Sender(b.url, r2, "Chen"))
                await asyncio.gather(*(c.wait_connected(10.0) for c in
                                       (v1, v2, s1a, s1b, s2b)))
                # Ids are room-wide: two hubs, one room, two different ids.
                assert s1a.participant_id != s1b.participant_id
                s1a.set_point(1.0, 1.0)
                s1b.set_point(-1.0, 0.5)
                s2b.set_point(0.25, -0.25)
                want1 = {s1a.participant_id: quantise([1, 1]),
                         s1b.participant_id: quantise([-1, 0.5])}
                await until(lambda: v1.table.snapshot() == want1, what="room 1 at B")
                await until(lambda: v2.table.snapshot() == {s2b.participant_id:
                                                            quantise([.25, -.25])},
                            what="room 2 at A (another shard)")
                # The limit is room-wide: room 1 is full with one sender on each hub.
                extra = Sender(a.url, r1, "one too many")
                extra.start()
                try:
                    await until(lambda: extra.last_error is not None, what="refusal")
                    assert extra.last_error is not None
                    assert extra.last_error.code == ErrorCode.FULL
                finally:
                    await extra.close()
                # A late joiner on hub A, which never showed room 1, gets everyone at once.
                fulls: list[Frame] = []
                late = await enter(Receiver(a.url, r1,
                                            on_frame=lambda f, now: fulls.append(f)))
                await until(lambda: late.table.snapshot() == want1, what="late joiner")
                assert fulls and fulls[0].full
                assert sorted(late.table.names) == ["Aiko", "Ben"]
                # Every key of a room is on its own shard; the hubs' keys in their own slots.
                for name, node in ((r1, 0), (r2, 1)):
                    for key in redis_cluster.keys():
                        if key.startswith(f"emolink:{{{name}}}".encode()):
                            assert redis_cluster.node_of(key.decode()) == node
                    assert redis_cluster.node_of(K.channel(name)) == node
    run(main())


def test_a_room_nobody_is_in_leaves_no_key_on_any_node(
        redis_cluster: RedisClusterServer) -> None:
    rooms = rooms_on(redis_cluster, [0, 1, 2, 0, 1, 2], prefix="once")

    async def main() -> None:
        async with cluster_hub(redis_cluster.url) as a, cluster_hub(redis_cluster.url) as b:
            for i, name in enumerate(rooms):
                async with Sender(a.url, name, "x") as s, Receiver(b.url, name) as v, \
                        Sender(b.url, name, "y") as t:
                    await asyncio.gather(s.wait_connected(), v.wait_connected(),
                                         t.wait_connected())
                    s.set_point(i / 8, 0.5)
                    await until(lambda s=s, v=v: s.participant_id in v.table.snapshot(),
                                what="a point")
            await until(lambda: not a.rooms and not b.rooms, what="rooms released")

            def room_keys() -> list[bytes]:
                return [k for k in redis_cluster.keys() if not k.startswith(b"emolink:{hub:")
                        and k != K.HUBS.encode()]
            await until(lambda: room_keys() == [], what="no room key on any node")
            # Only the hubs' own keys are left while they run, and nothing once they stop.
            assert all(k.startswith(b"emolink:{hub:") or k == K.HUBS.encode()
                       for k in redis_cluster.keys())
        await until(lambda: redis_cluster.keys() == [], what="nothing left after the hubs")
    run(main())


def test_node_stopped_and_started(redis_cluster: RedisClusterServer) -> None:
    async def main() -> None:
        fulls: list[float] = []
        async with cluster_hub(redis_cluster.url) as a, cluster_hub(redis_cluster.url) as b:
            # Stop a node that holds neither hub's own keys, so both keep admitting elsewhere.
            busy = {hub_node(redis_cluster, a), hub_node(redis_cluster, b)}
            lost = next(i for i in range(3) if i not in busy)
            other = next(i for i in range(3) if i != lost)
            r_lost, r_up = rooms_on(redis_cluster, [lost, other])
            async with contextlib.AsyncExitStack() as stack:
                enter = stack.enter_async_context
                va = await enter(Receiver(a.url, r_lost, on_frame=lambda f, now:
                                          fulls.append(now) if f.full else None))
                vu = await enter(Receiver(a.url, r_up))
                local = await enter(Sender(a.url, r_lost, "local"))
                remote = await enter(Sender(b.url, r_lost, "remote"))
                up_b = await enter(Sender(b.url, r_up, "on the other shard"))
                await asyncio.gather(*(c.wait_connected(10.0) for c in
                                       (va, vu, local, remote, up_b)))
                remote.set_point(0.2, 0.2)
                await until(lambda: va.table.point_of(remote.participant_id)
                            == quantise([.2, .2]), what="remote point before the outage")
                redis_cluster.stop(lost)
                assert a.cluster is not None and b.cluster is not None
                await until(lambda: not a.cluster.up, what="hub A notices")  # type: ignore
                code, body = a.ops.health()
                assert code == 503 and f"127.0.0.1:{redis_cluster.ports[lost]}" in body
                assert "1 room served on this hub only" in body, body
                # The room on the lost shard is served locally ...
                local.set_point(-0.7, 0.3)
                await until(lambda: va.table.point_of(local.participant_id)
                            == quantise([-.7, .3]), what="local point during the outage")
                # ... and the room on another shard goes on across hubs, new senders too.
                up_b.set_point(0.9, 0.1)
                await until(lambda: vu.table.point_of(up_b.participant_id)
                            == quantise([.9, .1]), what="other shard during the outage")
                newcomer = await enter(Sender(b.url, r_up, "newcomer"))
                await newcomer.wait_connected(10.0)
                assert newcomer.participant_id not in (0, up_b.participant_id)
                fulls_before = len(fulls)
                redis_cluster.start(lost)       # empty: the hubs rewrite their part
                started = time.monotonic()
                remote.set_point(0.9, -0.9)
                await until(lambda: va.table.point_of(remote.participant_id)
                            == quantise([.9, -.9]) and len(fulls) > fulls_before,
                            timeout=15.0, what="room converged after the restart")
                converged = time.monotonic() - started
                await until(lambda: a.cluster.up and b.cluster.up,  # type: ignore
                            what="both hubs back")
                assert a.ops.health()[0] == 200
                assert sorted(va.table.names) == ["local", "remote"]
                late = await enter(Receiver(b.url, r_lost))
                await until(lambda: late.table.snapshot() == va.table.snapshot()
                            and len(late.table) == 2, what="late joiner after the restart")
                # Counted from the node's start, its own rejoin to the cluster included.
                assert converged <= 5.0, converged
    run(main())


def test_sigkilled_hub_leaves_every_room_on_every_shard(
        redis_cluster: RedisClusterServer) -> None:
    from emolink.simulate import HubProcess

    rooms = rooms_on(redis_cluster, [0, 1, 2])
    bound = dead_hub_gone(FAST["heartbeat_ttl"], FAST["reap_interval"])

    async def main() -> None:
        async with cluster_hub(redis_cluster.url) as b:
            killed = await HubProcess.start("--redis", redis_cluster.url, "--heartbeat-ttl",
                                            str(FAST["heartbeat_ttl"]), "--reap-interval",
                                            str(FAST["reap_interval"]))
            try:
                async with contextlib.AsyncExitStack() as stack:
                    enter = stack.enter_async_context
                    viewers = [await enter(Receiver(b.url, r)) for r in rooms]
                    senders = [await enter(Sender(killed.url, r, f"doomed {i}"))
                               for i, r in enumerate(rooms)]
                    await asyncio.gather(*(c.wait_connected(10.0)
                                           for c in [*viewers, *senders]))
                    for s in senders:
                        s.set_point(0.4, -0.4)
                    pids = [s.participant_id for s in senders]
                    for v, pid in zip(viewers, pids, strict=True):
                        await until(lambda v=v, pid=pid: v.table.point_of(pid)
                                    == quantise([.4, -.4]), what="point from the doomed hub")
                    killed.proc.kill()
                    await killed.proc.wait()
                    took = await until(lambda: all(pid not in v.table.snapshot() for v, pid
                                                   in zip(viewers, pids, strict=True)),
                                       timeout=bound + 5, what="dead hub's participants")
                    assert took <= bound, (took, bound)
                    await until(lambda: [k for k in redis_cluster.keys()
                                         if b"names" in k or b"pts" in k] == [],
                                what="its entries gone from every node")
            finally:
                await killed.stop()
    run(main())


def test_a_room_whose_slot_migrates_goes_on(redis_cluster: RedisClusterServer) -> None:
    (room,) = rooms_on(redis_cluster, [0])
    client = redis_cluster.client()
    slot = client.keyslot(K.names_key(room))
    client.close()

    async def main() -> None:
        async with cluster_hub(redis_cluster.url) as a, cluster_hub(redis_cluster.url) as b:
            async with contextlib.AsyncExitStack() as stack:
                enter = stack.enter_async_context
                v = await enter(Receiver(a.url, room))
                s = await enter(Sender(b.url, room, "mover"))
                await asyncio.gather(v.wait_connected(), s.wait_connected())
                s.set_point(0.1, 0.1)
                await until(lambda: v.table.point_of(s.participant_id) == quantise([.1, .1]),
                            what="before the migration")
                # Half the room's keys moved: redis-py follows ASK for them.
                redis_cluster.begin_migration(slot, 0, 1)
                s.set_point(0.2, 0.2)
                await until(lambda: v.table.point_of(s.participant_id) == quantise([.2, .2]),
                            what="during the migration")
                mid = await enter(Sender(a.url, room, "joined mid-migration"))
                await mid.wait_connected(10.0)
                # The slot is on node 1 now: MOVED, followed by redis-py.
                redis_cluster.end_migration(slot, 0, 1)
                s.set_point(0.3, 0.3)
                await until(lambda: v.table.point_of(s.participant_id) == quantise([.3, .3]),
                            timeout=10.0, what="after the migration")
                late = await enter(Sender(b.url, room, "joined after"))
                await late.wait_connected(10.0)
                ids = {s.participant_id, mid.participant_id, late.participant_id}
                assert len(ids) == 3 and 0 not in ids
                viewer_b = await enter(Receiver(b.url, room))
                await until(lambda: len(viewer_b.table) == 3, what="late viewer sees all")
                assert redis_cluster.node_of(K.names_key(room)) == 1
                assert not a.cluster.down and not b.cluster.down  # type: ignore[union-attr]
    run(main())


def test_cluster_urls_are_read_or_refused_clearly() -> None:
    import pytest

    from emolink.hub.cluster.connect import cluster_seeds, open_client
    from emolink.hub.options import ConfigError

    assert cluster_seeds("redis://h:1/0") is None
    assert cluster_seeds("redis+cluster://a:7000,b:7001") == ("redis://a:7000", [("b", 7001)])
    assert cluster_seeds("rediss+cluster://u:pw@a:7000,[::1]:7001?ssl_cert_reqs=none") == (
        "rediss://u:pw@a:7000?ssl_cert_reqs=none", [("::1", 7001)])
    for bad in ("redis+cluster://a", "redis+cluster://a:0", "redis+cluster://a:1,:2",
                "redis+cluster://a:1/3"):
        with pytest.raises(ConfigError):
            cluster_seeds(bad)
    with pytest.raises(ConfigError, match="redis"):
        open_client("http://a:1")


def test_a_plain_url_to_a_cluster_node_is_refused_at_start(
        redis_cluster: RedisClusterServer) -> None:
    import subprocess
    import sys

    plain = f"redis://127.0.0.1:{redis_cluster.ports[0]}/0"
    out = subprocess.run([sys.executable, "-m", "emolink", "hub", "--port", "0", "--redis",
                          plain], capture_output=True, text=True, timeout=30)
    assert out.returncode != 0
    assert "redis+cluster://" in out.stderr and "Traceback" not in out.stderr, out.stderr


def test_node_outages_leave_every_node_with_bounded_connections(
        redis_cluster: RedisClusterServer) -> None:
    import redis as sync_redis

    from emolink.hub.cluster.keys import REDIS_POOL_CONNECTIONS

    async def main() -> None:
        async with cluster_hub(redis_cluster.url) as a, cluster_hub(redis_cluster.url) as b:
            busy = {hub_node(redis_cluster, a), hub_node(redis_cluster, b)}
            lost = next(i for i in range(3) if i not in busy)
            # Rooms on every shard, shown on both hubs: each hub's PubSub reads from every
            # node, so one left open at a recovery would keep connections to the others.
            room, *others = rooms_on(redis_cluster, [lost, *(i for i in range(3) if i != lost)])
            async with contextlib.AsyncExitStack() as stack:
                enter = stack.enter_async_context
                v = await enter(Receiver(a.url, room))
                s = await enter(Sender(b.url, room, "s"))
                watchers = [await enter(Receiver(h.url, r)) for h in (a, b) for r in others]
                await asyncio.gather(*(c.wait_connected() for c in [v, s, *watchers]))
                counts: list[int] = []
                for i in range(5):
                    redis_cluster.stop(lost)
                    await until(lambda: bool(a.cluster and a.cluster.down), timeout=10.0,
                                what=f"outage {i} noticed")
                    redis_cluster.start(lost)
                    await until(lambda: bool(a.cluster and b.cluster and a.cluster.up
                                             and b.cluster.up), timeout=20.0,
                                what=f"back after outage {i}")
                    q = quantise([i / 5, 0.5])
                    s.set_point(i / 5, 0.5)
                    await until(lambda q=q: v.table.point_of(s.participant_id) == q,
                                timeout=10.0, what=f"the room after outage {i}")
                    total = 0
                    for port in redis_cluster.ports:
                        node = sync_redis.Redis(port=port, socket_timeout=2.0)
                        here = len(node.client_list()) - 1      # less this one
                        node.close()
                        # Two hubs, each within its pool on each node (pub/sub included).
                        assert here <= 2 * REDIS_POOL_CONNECTIONS, (i, port, here)
                        total += here
                    counts.append(total)
                # A PubSub left open at each recovery would keep one connection per hub on
                # each of the two nodes that stayed up, every time: 4 more per outage, 12 over
                # the last three (measured so: 24 to 39). Closed, the pools only settle (up
                # to five more, seen, for resyncs and room loads that ran at once).
                print("connections on the nodes after each outage:", counts)
                assert counts[-1] - counts[1] <= 7, counts
    run(main())
