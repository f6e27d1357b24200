"""Hubs sharing rooms through a real redis-server: one room across hubs behaves as one room."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator
from typing import Any

from emolink.hub import Hub, HubConfig
from emolink.hub.cluster import dead_hub_gone
from emolink.hub.cluster.keys import REDIS_POOL_CONNECTIONS
from emolink.protocol import ErrorCode, Frame, quantise
from emolink.receiver import Receiver
from emolink.sender import Sender

from .helpers import until
from .redis_server import RedisServer


def run(coro: Any) -> None:
    asyncio.run(asyncio.wait_for(coro, 90))


@contextlib.asynccontextmanager
async def cluster_hub(url: str, **config: Any) -> AsyncIterator[Hub]:
    hub = Hub(HubConfig(host="127.0.0.1", port=0, redis=url, **config))
    async with hub.running():
        yield hub


def test_cross_hub_join_point_leave_and_late_joiner(redis_server: RedisServer) -> None:
    async def main() -> None:
        async with cluster_hub(redis_server.url) as a, cluster_hub(redis_server.url) as b:
            async with Receiver(b.url, "r") as rb, Sender(a.url, "r", "Aiko") as sa, \
                    Sender(b.url, "r", "Ben") as sb:
                await asyncio.gather(rb.wait_connected(), sa.wait_connected(),
                                     sb.wait_connected())
                assert sa.participant_id != sb.participant_id
                sa.set_point(1.0, 1.0)
                sb.set_point(-1.0, 0.5)
                want = {sa.participant_id: quantise([1, 1]),
                        sb.participant_id: quantise([-1, 0.5])}
                await until(lambda: rb.table.snapshot() == want, what="A's point at B")
                assert sorted(rb.table.names) == ["Aiko", "Ben"]
                # A late joiner on hub A, which has never shown the room, gets everyone.
                async with Receiver(a.url, "r") as ra:
                    await until(lambda: ra.table.snapshot() == want, what="late snapshot on A")
                    assert sorted(ra.table.names) == ["Aiko", "Ben"]
                    await until(lambda: ra.watchers == 2 and rb.watchers == 2,
                                what="room-wide watchers")
                    await until(lambda: sa.watchers == 2 and sa.participants == 2,
                                what="room-wide STATUS")
                    sb.set_point(0.0, -1.0)
                    await until(lambda: ra.table.point_of(sb.participant_id)
                                == quantise([0, -1]), what="B's point at A")
                    gone = sa.participant_id
                    await sa.close()
                    await until(lambda: gone not in ra.table.snapshot()
                                and gone not in rb.table.snapshot(), what="leave on both")
                # A's last viewer left: A drops the room's remote state, B still shows Ben.
                assert a.cluster is not None
                await until(lambda: "r" not in a.cluster.links, what="A unsubscribed")
                assert list(rb.table.snapshot()) == [sb.participant_id]
    run(main())


def test_stale_marks_cross_hubs(redis_server: RedisServer) -> None:
    async def main() -> None:
        async with cluster_hub(redis_server.url, stale_after=0.5) as a, \
                cluster_hub(redis_server.url) as b:
            async with Receiver(b.url, "r") as rb, Sender(a.url, "r", "Aiko") as sa:
                await asyncio.gather(rb.wait_connected(), sa.wait_connected())
                sa.set_point(0.5, 0.5)
                pid = sa.participant_id
                await until(lambda: rb.table.point_of(pid) == quantise([0.5, 0.5]),
                            what="point")
                a.config.stale_after = 0.5
                for room in a.rooms.values():
                    room.stale_after = 0.5

                def stale() -> bool:
                    row = rb.table.row_of[pid]
                    return bool(row >= 0 and rb.table.stale[row])
                await until(stale, timeout=5.0, what="stale mark at B")
                sa.set_point(-0.5, 0.5)
                await until(lambda: not stale(), what="stale cleared at B")
    run(main())


def test_ids_unique_and_limit_room_wide(redis_server: RedisServer) -> None:
    async def main() -> None:
        async with cluster_hub(redis_server.url, max_participants=3) as a, \
                cluster_hub(redis_server.url, max_participants=3) as b:
            senders = [Sender(h.url, "r", f"s{i}") for i, h in enumerate([a, b, a])]
            async with contextlib.AsyncExitStack() as stack:
                for s in senders:
                    await stack.enter_async_context(s)
                await asyncio.gather(*(s.wait_connected() for s in senders))
                ids = [s.participant_id for s in senders]
                assert len(set(ids)) == 3 and all(1 <= i <= 3 for i in ids)
                extra = Sender(b.url, "r", "one too many")
                extra.start()
                try:
                    await until(lambda: extra.last_error is not None, what="refusal")
                    assert extra.last_error is not None
                    assert extra.last_error.code == ErrorCode.FULL
                    assert extra.participant_id == 0
                finally:
                    await extra.close()
                # A free slot is room-wide too: one leaves on A, the next joins on B.
                await senders[0].close()
                async with Sender(b.url, "r", "next") as nxt:
                    await nxt.wait_connected(10.0)
                    assert nxt.participant_id not in ids[1:]
    run(main())


def test_redis_stopped_and_restarted(redis_server: RedisServer) -> None:
    async def main() -> None:
        fulls: list[float] = []

        def on_frame(frame: Frame, now: float) -> None:
            if frame.full:
                fulls.append(now)
        async with cluster_hub(redis_server.url) as a, cluster_hub(redis_server.url) as b:
            async with Receiver(a.url, "r", on_frame=on_frame) as ra, \
                    Sender(a.url, "r", "local") as sa, \
                    Sender(b.url, "r", "remote") as sb:
                await asyncio.gather(ra.wait_connected(), sa.wait_connected(),
                                     sb.wait_connected())
                sb.set_point(0.2, 0.2)
                await until(lambda: ra.table.point_of(sb.participant_id) == quantise([.2, .2]),
                            what="remote point before the outage")
                redis_server.stop()
                assert a.cluster is not None and b.cluster is not None
                await until(lambda: not a.cluster.up, what="hub A notices")  # type: ignore
                assert a.ops.health()[0] == 503 and "Redis" in a.ops.health()[1]
                # Local service goes on: A's own sender still reaches A's viewer.
                sa.set_point(-0.7, 0.3)
                await until(lambda: ra.table.point_of(sa.participant_id) == quantise([-.7, .3]),
                            what="local point during the outage")
                fulls_before = len(fulls)
                redis_server.start()        # empty: the hubs must rewrite their state
                await until(lambda: a.cluster.up and b.cluster.up,  # type: ignore
                            timeout=20.0, what="both hubs back")
                await until(lambda: a.ops.health()[0] == 200, what="/healthz back to 200")
                sample = a.metrics.registry.get_sample_value
                await until(lambda: (sample("emolink_hub_redis_reconnects_total") or 0) >= 1,
                            what="the reconnection counted")     # right after the resync
                assert (sample("emolink_hub_redis_messages_out_total") or 0) > 0
                assert (sample("emolink_hub_redis_messages_in_total") or 0) > 0
                sb.set_point(0.9, -0.9)
                await until(lambda: ra.table.point_of(sb.participant_id) == quantise([.9, -.9]),
                            timeout=10.0, what="remote point after the restart")
                assert len(fulls) > fulls_before        # the viewer was resynchronised
                assert sorted(ra.table.names) == ["local", "remote"]
                # A late joiner on B, after the restart, sees both (state was rewritten).
                async with Receiver(b.url, "r") as rb:
                    await until(lambda: rb.table.snapshot() == ra.table.snapshot()
                                and len(rb.table) == 2, what="late joiner after restart")
                # New senders are admitted again.
                async with Sender(b.url, "r", "new") as sn:
                    await sn.wait_connected(10.0)
                    assert sn.participant_id not in (sa.participant_id, sb.participant_id)
    run(main())


def test_sigkilled_hub_loses_its_participants_and_clients_move(
        redis_server: RedisServer) -> None:
    from emolink.simulate import HubProcess

    ttl, reap = 1.5, 0.5          # the settings, short: the bound below follows them
    gone_within = dead_hub_gone(ttl, reap)
    fast = ("--heartbeat-ttl", str(ttl), "--reap-interval", str(reap))

    async def main() -> None:
        async with cluster_hub(redis_server.url, heartbeat_ttl=ttl, reap_interval=reap) as b:
            killed = await HubProcess.start("--redis", redis_server.url, *fast)
            port = killed.port
            async with Receiver(b.url, "r") as rb, Sender(killed.url, "r", "mover") as s:
                await asyncio.gather(rb.wait_connected(), s.wait_connected())
                s.set_point(0.4, -0.4)
                pid = s.participant_id
                await until(lambda: rb.table.point_of(pid) == quantise([.4, -.4]),
                            what="point from the doomed hub")
                killed.proc.kill()
                await killed.proc.wait()
                took = await until(lambda: pid not in rb.table.snapshot(),
                                   timeout=gone_within + 2, what="dead hub's participant")
                assert took <= gone_within
                # Another hub takes the address; the client reconnects and re-sends its point.
                again = await HubProcess.start("--redis", redis_server.url, *fast, port=port)
                try:
                    await until(lambda: s.participant_id not in (0, pid)
                                and rb.table.point_of(s.participant_id)
                                == quantise([.4, -.4]), timeout=20.0, what="re-sent point")
                finally:
                    await again.stop()
            await killed.stop()
    run(main())


def test_two_workers_behind_one_port(redis_server: RedisServer) -> None:
    from emolink.simulate import HubProcess

    async def main() -> None:
        sup = await HubProcess.start("--redis", redis_server.url, "--workers", "2")
        try:
            client = redis_server.client()
            await until(lambda: client.scard("emolink:hubs") == 2, what="two workers joined")
            senders = [Sender(sup.url, "r", f"s{i}") for i in range(8)]
            async with contextlib.AsyncExitStack() as stack:
                viewers = [await stack.enter_async_context(Receiver(sup.url, "r"))
                           for _ in range(4)]
                for s in senders:
                    await stack.enter_async_context(s)
                await asyncio.gather(*(c.wait_connected(10.0) for c in [*senders, *viewers]))
                for i, s in enumerate(senders):
                    s.set_point(i / 8, -i / 8)
                want = {s.participant_id: quantise([i / 8, -i / 8])
                        for i, s in enumerate(senders)}
                assert len(want) == 8
                for v in viewers:
                    await until(lambda v=v: v.table.snapshot() == want,  # type: ignore
                                timeout=10.0, what="every point at every viewer")
                # Both workers hold connections (the kernel spread them).
                owners = {client.hget("emolink:{r}:names", pid) for pid in want}
                assert len({o[-16:] for o in owners if o}) == 2
        finally:
            await sup.stop()
        await until(lambda: client.scard("emolink:hubs") == 0, what="workers left cleanly")
    run(main())


def test_rooms_used_once_leave_nothing_in_redis(redis_server: RedisServer) -> None:
    # A client that makes a fresh room per join must not grow Redis without bound.
    import redis.asyncio as aioredis

    async def main() -> None:
        async with cluster_hub(redis_server.url) as a:
            r = aioredis.from_url(redis_server.url)
            try:
                base = await r.dbsize()
                for i in range(40):
                    async with Sender(a.url, f"once-{i}", "x") as s, \
                            Receiver(a.url, f"once-{i}") as v:
                        await asyncio.gather(s.wait_connected(), v.wait_connected())
                await until(lambda: not a.rooms, what="rooms released")
                left: list[bytes] = []

                async def poll() -> None:
                    left[:] = [k async for k in r.scan_iter(match="emolink:{once-*")]
                for _ in range(100):
                    await poll()
                    if not left:
                        break
                    await asyncio.sleep(0.05)
                assert left == [] and await r.dbsize() <= base + 1, left[:5]
                # Ids start over in an empty room, and are unique again once it fills.
                async with Sender(a.url, "once-0", "y") as s1, Sender(a.url, "once-0", "z") as s2:
                    await asyncio.gather(s1.wait_connected(), s2.wait_connected())
                    assert {s1.participant_id, s2.participant_id} == {1, 2}
            finally:
                await r.aclose()
    run(main())


def test_twenty_outages_leave_the_pool_bounded(redis_server: RedisServer) -> None:
    # Each outage replaces the hub's PubSub; one not closed keeps a connection of the bounded
    # pool (16) for good, so without aclose() the 17th connection would never come.
    async def main() -> None:
        async with cluster_hub(redis_server.url, heartbeat_ttl=1.5) as a, \
                cluster_hub(redis_server.url, heartbeat_ttl=1.5) as b:
            async with Receiver(a.url, "r") as ra, Sender(b.url, "r", "remote") as sb:
                await asyncio.gather(ra.wait_connected(), sb.wait_connected())
                assert a.cluster is not None and b.cluster is not None
                most = 0
                for i in range(20):
                    redis_server.stop()
                    await until(lambda: not a.cluster.up, what=f"outage {i}")  # type: ignore
                    redis_server.start()
                    await until(lambda: a.cluster.up and b.cluster.up,  # type: ignore
                                timeout=20.0, what=f"back after outage {i}")
                    q = quantise([i / 20, -i / 20])
                    sb.set_point(i / 20, -i / 20)
                    await until(lambda q=q: ra.table.point_of(sb.participant_id) == q,
                                timeout=10.0, what=f"a remote point after outage {i}")
                    client = redis_server.client()
                    most = max(most, len(client.client_list()) - 1)   # less this client
                    client.close()
                assert a.cluster.stats.outages >= 20
                # Two hubs, each within its pool (pub/sub included).
                assert most <= 2 * REDIS_POOL_CONNECTIONS, most
    run(main(), )


def test_workers_restart_with_backoff_and_their_output_is_logged(
        redis_server: RedisServer) -> None:
    import os
    import signal

    from emolink.hub.cluster.workers import RESTART_DELAY_S
    from emolink.simulate import HubProcess

    async def main() -> None:
        sup = await HubProcess.start("--redis", redis_server.url, "--workers", "2",
                                     "--heartbeat-ttl", "1.5", "--reap-interval", "0.5",
                                     quiet=False)
        try:
            client = redis_server.client()
            await until(lambda: client.scard("emolink:hubs") == 2, what="two workers joined")
            for n in range(3):      # killed again and again: started again each time, later
                await until(lambda n=n: sup.logged("worker 0 pid") and sum(
                    "worker 0 pid" in line for line in sup.log) == n + 1,
                    timeout=15.0, what=f"worker 0 started ({n})")
                pid = int(next(line for line in reversed(sup.log) if "worker 0 pid" in line)
                          .split("worker 0 pid ")[1].split(":")[0])
                os.kill(pid, signal.SIGKILL)
                delay = RESTART_DELAY_S * 2 ** n
                await until(lambda d=delay: sup.logged(f"restarting in {d:.1f} s"),
                            what=f"restart {n} after {delay} s")
            await until(lambda: sum("worker 0 pid" in line for line in sup.log) == 4,
                        timeout=15.0, what="the last restart")
            # The restarted worker's first line went to the supervisor's log, as the first did.
            assert sum("emolink hub listening" in line for line in sup.log
                       if "worker 0 pid" in line) == 4
            # The dead workers were reaped, the live two serve one room together.
            await until(lambda: client.scard("emolink:hubs") == 2, timeout=10.0,
                        what="dead workers reaped")
            async with Sender(sup.url, "r", "s") as s, Receiver(sup.url, "r") as v:
                await asyncio.gather(s.wait_connected(10.0), v.wait_connected(10.0))
                s.set_point(0.5, 0.5)
                await until(lambda: v.table.point_of(s.participant_id) == quantise([.5, .5]),
                            timeout=10.0, what="a point through the restarted workers")
        finally:
            await sup.stop()
    run(main())


def test_a_killed_hub_that_held_a_rooms_only_viewers_leaves_no_key(
        redis_server: RedisServer) -> None:
    # The reaper's path must forget an empty room as the normal path does (its id counter
    # stayed in Redis forever once).
    import redis.asyncio as aioredis

    from emolink.simulate import HubProcess

    ttl, reap = 1.5, 0.5
    fast = ("--heartbeat-ttl", str(ttl), "--reap-interval", str(reap))

    async def main() -> None:
        async with cluster_hub(redis_server.url, heartbeat_ttl=ttl, reap_interval=reap):
            killed = await HubProcess.start("--redis", redis_server.url, *fast)
            r = aioredis.from_url(redis_server.url)
            try:
                async with Sender(killed.url, "lonely", "once") as s:   # makes the id counter
                    await s.wait_connected()
                v = Receiver(killed.url, "lonely")
                v.start()
                await v.wait_connected()
                # The viewer's keys go out with the hub's next batch: waited for, not read at
                # once (a race the test lost now and then on a loaded machine).
                keys: list[bytes] = []
                for _ in range(50):
                    keys = [k async for k in r.scan_iter(match="emolink:{lonely}*")]
                    if keys:
                        break
                    await asyncio.sleep(0.1)
                assert keys, "the room should have keys while its viewer is there"
                killed.proc.kill()
                await killed.proc.wait()
                left: list[bytes] = keys

                async def poll() -> bool:
                    left[:] = [k async for k in r.scan_iter(match="emolink:{lonely}*")]
                    return not left
                for _ in range(int((dead_hub_gone(ttl, reap) + 5) / 0.1)):
                    if await poll():
                        break
                    await asyncio.sleep(0.1)
                assert left == [], left
                await v.close()
            finally:
                await r.aclose()
                await killed.stop()
    run(main())


def test_the_shutdown_waits_for_a_task_that_lost_its_cancellation(
        redis_server: RedisServer) -> None:
    """A cluster task whose cancellation is swallowed once (as one was inside the Redis client)
    is cancelled again: the hub's shutdown ends, and the task with it."""
    async def stubborn() -> None:
        try:
            await asyncio.sleep(3600)
        except asyncio.CancelledError:
            pass                                  # lost: the loop goes on to its next sleep
        await asyncio.sleep(3600)

    async def main() -> None:
        async with cluster_hub(redis_server.url) as hub:
            assert hub.cluster is not None
            task = hub.cluster.spawn(stubborn())
            await asyncio.sleep(0)
        assert task.done()
    run(asyncio.wait_for(main(), 20))
