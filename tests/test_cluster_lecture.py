"""A lecture across hubs (issue 30, item 4): a viewer subscribed on hub A gets the participants of
hub B in its window only; the SUMMARY a viewer of a cluster gets equals the one a single hub
sends for the same points; MEMBERS pages hold every hub's members. Real hubs on 127.0.0.1 port
0, on a real redis-server and on a real three-master Redis Cluster."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator
from typing import Any

import numpy as np
import pytest

from emolink.hub import Hub, HubConfig
from emolink.hub.summary import regions_for, summarise
from emolink.protocol import Subscribe, Summary, quantise
from emolink.receiver import Receiver
from emolink.sender import Sender

from .helpers import running_hub, until

FAST = {"heartbeat_ttl": 1.5, "reap_interval": 0.5}
# Names and points: the seat order is amy, bob, cat, dan, eve, fay, gus, hal (by name).
PEOPLE = [("dan", (0.5, 0.5)), ("amy", (-0.6, -0.6)), ("hal", (0.7, -0.4)),
          ("cat", (0.05, 0.1)), ("fay", (-0.8, 0.6)), ("bob", (0.9, 0.9)),
          ("gus", (-0.2, -0.7)), ("eve", (0.3, 0.8))]


def run(coro: Any) -> None:
    asyncio.run(asyncio.wait_for(coro, 120))


@pytest.fixture(params=["redis_server", "redis_cluster"])
def redis_url(request: pytest.FixtureRequest) -> str:
    return str(request.getfixturevalue(request.param).url)


@contextlib.asynccontextmanager
async def cluster_hub(url: str, **config: Any) -> AsyncIterator[Hub]:
    hub = Hub(HubConfig(host="127.0.0.1", port=0, redis=url, **{**FAST, **config}))
    async with hub.running():
        await until(lambda: hub.cluster is not None and hub.cluster.up, timeout=10.0,
                    what="hub joined the cluster")
        yield hub


@contextlib.asynccontextmanager
async def people(urls: list[str], room: str) -> AsyncIterator[list[Sender]]:
    """PEOPLE as senders, each on ``urls[i % len(urls)]``, their points set."""
    async with contextlib.AsyncExitStack() as stack:
        out = []
        for i, (name, _) in enumerate(PEOPLE):
            s = await stack.enter_async_context(Sender(urls[i % len(urls)], room, name))
            out.append(s)
        await asyncio.gather(*(s.wait_connected(20.0) for s in out))
        for s, (_, xy) in zip(out, PEOPLE, strict=True):
            s.set_point(*xy)
        yield out


def content(s: Summary) -> tuple[object, ...]:
    return (s.participants, s.quiet, s.labels, s.counts, s.mean, s.spread, s.grid)


def test_a_window_on_hub_a_holds_hub_b_participants_and_no_others(redis_url: str) -> None:
    async def main() -> None:
        async with cluster_hub(redis_url) as a, cluster_hub(redis_url) as b:
            async with people([a.url, b.url], "lecture") as ss:
                by_name = {name: s for (name, _), s in zip(PEOPLE, ss, strict=True)}
                pages = []
                # Seats 2..5: cat (A), dan (A), eve (B), fay (A); bob (B) and gus (B) are not.
                async with Receiver(a.url, "lecture", subscription=Subscribe(2, 4),
                                    on_members=pages.append) as r:
                    want = ["cat", "dan", "eve", "fay"]
                    await until(lambda: sorted(r.table.names) == want, what="the window")
                    eve = by_name["eve"]
                    await until(lambda: r.table.point_of(eve.participant_id)
                                == quantise((0.3, 0.8)), what="B's point in A's window")
                    frames = r.frames
                    eve.set_point(-0.9, 0.1)
                    by_name["gus"].set_point(0.8, 0.6)      # B's, outside the window
                    await until(lambda: r.table.point_of(eve.participant_id)
                                == quantise((-0.9, 0.1)), what="B's new point at A")
                    assert r.frames > frames
                    assert sorted(r.table.names) == want    # gus never entered its table
                    # A join on B before the window shifts it: abe takes seat 0, fay leaves.
                    async with Sender(b.url, "lecture", "abe") as abe:
                        await abe.wait_connected(20.0)
                        abe.set_point(0.2, 0.2)
                        await until(lambda: sorted(r.table.names) == ["bob", "cat", "dan",
                                                                      "eve"],
                                    what="the window shifted by B's join")
                    await until(lambda: sorted(r.table.names) == want, what="B's leave")
                    # The summary and MEMBERS count both hubs: happy holds bob (B), dan (A)
                    # and gus (B, moved there outside the window).
                    assert r.summary is not None
                    region = r.summary.labels.index("happy")
                    await until(lambda: r.summary is not None
                                and r.summary.counts[region] == 3, what="summary of both")
                    await r.ask_members(region)
                    await until(lambda: bool(pages), what="MEMBERS")
                    assert pages[-1].total == 3
                    assert [n for _, n in pages[-1].members] == ["bob", "dan", "gus"]
    run(main())


def test_the_cluster_summary_is_one_hub_summary_for_the_same_points(redis_url: str) -> None:
    async def main() -> None:
        single: list[Summary] = []
        async with running_hub(tick_hz=20.0) as one, people([one.url], "lecture"):
            async with Receiver(one.url, "lecture", subscription=Subscribe(0, 0)) as r:
                await until(lambda: r.summary is not None
                            and r.summary.participants == len(PEOPLE)
                            and sum(r.summary.counts) == len(PEOPLE), what="one hub's")
                await asyncio.sleep(1.2)    # a point arriving last is in the next summary
                assert r.summary is not None
                single.append(r.summary)
        q = np.array([list(quantise(xy)) for _, xy in PEOPLE], dtype=np.uint8)
        computed = summarise(0, q, np.zeros(len(PEOPLE), bool), regions_for(2))
        assert content(single[0]) == content(computed)
        async with cluster_hub(redis_url) as a, cluster_hub(redis_url) as b, \
                people([a.url, b.url], "lecture"):
            assert len(a.rooms["lecture"].local) == len(b.rooms["lecture"].local) == 4
            async with Receiver(a.url, "lecture", subscription=Subscribe(0, 0)) as ra, \
                    Receiver(b.url, "lecture", subscription=Subscribe(0, 0)) as rb:
                for r in (ra, rb):
                    await until(lambda r=r: r.summary is not None  # type: ignore[misc]
                                and content(r.summary) == content(single[0]),
                                timeout=10.0, what="the cluster's summary")
    run(main())


def test_batches_queued_while_the_writer_waited_go_to_redis_as_one(redis_server: Any) -> None:
    # A class joining at once keeps a hub's event loop busy: its writer gets few turns while
    # the ticks queue a batch each. Everything queued by the writer's next turn goes as one
    # round, in order (before: one round a batch, and 40 queued looked like Redis not keeping
    # up: the hub marked its node lost and refused the joins). Each SET here overwrites the
    # last: the value left is the last batch's.
    from emolink.hub.cluster.state import Batch

    async def main() -> None:
        async with cluster_hub(redis_server.url) as hub:
            bp = hub.cluster
            assert bp is not None
            await asyncio.sleep(0.3)
            rounds = bp.stats.rounds
            done = asyncio.get_running_loop().create_future()
            for i in range(30):
                bp.queue.put_nowait(Batch(commands=[("SET", "emolink:{probe}:v", str(i))],
                                          own={"probe"} if i == 3 else set(),
                                          done=done if i == 3 else None))
            await asyncio.wait_for(done, 5.0)           # the batch owning a room: owned
            await until(lambda: bp.queue.empty(), what="the queue drained")
            await asyncio.sleep(0.2)
            assert bp.stats.rounds - rounds <= 3, bp.stats.rounds - rounds
            assert await bp.redis.get("emolink:{probe}:v") == b"29"
            assert "probe" in bp.owned
    run(main())
