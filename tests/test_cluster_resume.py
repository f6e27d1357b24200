"""Resume on any hub of a room, on one redis-server and on a three-master Redis Cluster.

Raw websocket clients, so the test decides exactly how a link dies (the socket aborted, no close
frame) and sees every FRAME a viewer gets: a resumed sender keeps its id, and no viewer on any
hub ever sees it leave or join again.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import AsyncIterator
from typing import Any

import msgpack
import pytest
from redis.cluster import RedisCluster
from websockets.asyncio.client import ClientConnection, connect

from emolink.errors import WireError
from emolink.hub import Hub, HubConfig
from emolink.hub.auth import mint_token
from emolink.hub.cluster import keys as K
from emolink.protocol import (
    FLAG_FULL,
    ROLE_SEND,
    ROLE_VIEW,
    ErrorCode,
    ErrorMsg,
    Frame,
    Hello,
    HelloOptions,
    Point,
    Welcome,
    parse_hub,
    quantise,
)
from emolink.receiver import Receiver
from emolink.sender import Sender

from .helpers import until
from .redis_cluster import RedisClusterServer
from .redis_server import RedisServer

FAST = {"heartbeat_ttl": 1.5, "reap_interval": 0.5}
GRACE = 3.0


def run(coro: Any) -> None:
    asyncio.run(asyncio.wait_for(coro, 120))


@contextlib.asynccontextmanager
async def cluster_hub(url: str, **config: Any) -> AsyncIterator[Hub]:
    hub = Hub(HubConfig(host="127.0.0.1", port=0, redis=url,
                        **{"resume_grace": GRACE, **FAST, **config}))
    async with hub.running():
        await until(lambda: hub.cluster is not None and hub.cluster.up, timeout=10.0,
                    what="hub joined the cluster")
        yield hub


class Watcher:
    """A raw viewer: every FRAME it gets, and what it makes of them."""

    def __init__(self, hub: Hub, room: str, token: str | None = None) -> None:
        self.hub, self.room, self.token = hub, room, token
        self.points: dict[int, bytes] = {}
        self.joins: list[int] = []
        self.leaves: list[int] = []
        self.shown: set[int] = set()        # the participants of the viewer's table now
        self.fulls = 0
        self.ws: ClientConnection | None = None
        self.task: asyncio.Task[None] | None = None
        self.frames = 0

    async def __aenter__(self) -> Watcher:
        self.ws = await connect(self.hub.url)
        await self.ws.send(Hello(self.room, "viewer", ROLE_VIEW, token=self.token).serialize())
        self.task = asyncio.create_task(self._read(self.ws))
        await until(lambda: self.frames > 0, what="the viewer's snapshot")   # joined first
        return self

    async def __aexit__(self, *exc: object) -> None:
        assert self.ws is not None and self.task is not None
        await self.ws.close()
        self.task.cancel()
        await asyncio.gather(self.task, return_exceptions=True)

    async def _read(self, ws: ClientConnection) -> None:
        async for data in ws:
            assert isinstance(data, bytes)
            with contextlib.suppress(WireError):
                msg = parse_hub(data, 2)
                if isinstance(msg, Frame):
                    self.frames += 1
                    self.joins += [pid for pid, _ in msg.joins]
                    self.leaves += list(msg.leaves)
                    if msg.flags & FLAG_FULL:
                        self.fulls += 1
                        self.shown = set()
                    self.shown = (self.shown | {pid for pid, _ in msg.joins}) - set(msg.leaves)
                    for i in range(0, len(msg.points), 4):
                        rec = msg.points[i:i + 4]
                        self.points[int.from_bytes(rec[:2], "big")] = rec[2:]


async def attempt(hub: Hub, room: str, name: str, secret: bytes | None = None,
                  roles: int = ROLE_SEND, token: str | None = None) -> tuple[ClientConnection, Any]:
    """A raw sender: HELLO asking for a secret (or presenting ``secret``); the first answer."""
    ws = await connect(hub.url)
    await ws.send(Hello(room, name, roles, token=token,
                        options=HelloOptions(resume=secret)).serialize())
    return ws, parse_hub(await ws.recv(), 2)          # type: ignore[arg-type]


async def join(hub: Hub, room: str, name: str, secret: bytes | None = None,
               roles: int = ROLE_SEND, token: str | None = None
               ) -> tuple[ClientConnection, Welcome]:
    """A raw sender that is welcomed; its WELCOME."""
    ws, welcome = await attempt(hub, room, name, secret, roles, token)
    assert isinstance(welcome, Welcome), welcome
    return ws, welcome


def secret_of(welcome: Welcome) -> bytes:
    assert welcome.options is not None and welcome.options.resume is not None
    return welcome.options.resume


def cut(ws: ClientConnection) -> None:
    """The link dies: the socket is aborted, no close frame (a phone losing its network)."""
    ws.transport.abort()


def held_in_redis(client: Any, room: str) -> list[Any]:
    """The room's held-seat keys, each with its value and milliseconds to live."""
    pattern = K.resume_key(room, b"") + "*"
    if isinstance(client, RedisCluster):
        keys = client.keys(pattern, target_nodes=RedisCluster.ALL_NODES)
    else:
        keys = client.keys(pattern)
    return [(key, client.get(key), client.pttl(key)) for key in keys]


async def resume_across_hubs(url: str, room: str, caplog: pytest.LogCaptureFixture,
                             redis: Any) -> None:
    async with cluster_hub(url) as a, cluster_hub(url) as b, \
            Watcher(a, room) as va, Watcher(b, room) as vb:
        ws, w = await join(a, room, "Aiko")
        pid, secret = w.participant_id, secret_of(w)
        await ws.send(Point(quantise([0.5, 0.5])).serialize())
        await until(lambda: va.points.get(pid) == vb.points.get(pid) == quantise([0.5, 0.5]),
                    what="the point on both hubs")
        cut(ws)
        await until(lambda: pid in a.rooms[room].held, what="A holds the seat")
        # The seat was in Redis from the WELCOME on; held, it expires after the grace.
        await until(lambda: [t for _, _, t in held_in_redis(redis, room)] != []
                    and held_in_redis(redis, room)[0][2] <= GRACE * 1000,
                    what="the held seat in Redis")
        [(key, value, ttl)] = held_in_redis(redis, room)
        # Hashed, in the room's slot, expiring after the grace; the secret nowhere in clear.
        assert secret not in key and secret.hex().encode() not in key
        assert secret not in value and 0 < ttl <= GRACE * 1000
        assert msgpack.unpackb(value)[:3] == [pid, ROLE_SEND, "Aiko"]
        ws2, w2 = await join(b, room, "Aiko", secret)
        assert w2.participant_id == pid and secret_of(w2) != secret
        assert w2.options is not None and w2.options.resumed          # the client is told
        await until(lambda: [k for k, _, _ in held_in_redis(redis, room)] not in ([], [key]),
                    what="B's seat for the new secret")
        [(key2, value2, _)] = held_in_redis(redis, room)  # taken once; B's new secret's seat
        assert key2 != key and msgpack.unpackb(value2)[:3] == [pid, ROLE_SEND, "Aiko"]
        await ws2.send(Point(quantise([-0.5, 0.25])).serialize())
        await until(lambda: va.points.get(pid) == vb.points.get(pid) == quantise([-0.5, 0.25]),
                    what="B's point for the resumed id on both hubs")
        assert b.cluster is not None
        assert pid in b.rooms[room].local and a.rooms[room].remote[pid].hub == b.cluster.id
        await asyncio.sleep(GRACE + 1.0)       # A's grace passes: nothing leaves
        await ws2.send(Point(quantise([0.0, 1.0])).serialize())
        await until(lambda: va.points.get(pid) == vb.points.get(pid) == quantise([0.0, 1.0]),
                    what="a point after A's grace")
        assert pid not in va.leaves and pid not in vb.leaves
        assert va.joins.count(pid) == 1 and vb.joins.count(pid) == 1   # the first join only
        await ws2.close()
        await until(lambda: pid in va.leaves and pid in vb.leaves, what="a real leave")
    logged = "\n".join(r.getMessage() + repr(r.args) for r in caplog.records)
    for s in (secret, secret_of(w2)):
        assert s.hex() not in logged and repr(s) not in logged


def test_a_sender_cut_from_one_hub_resumes_on_another(
        redis_server: RedisServer, caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.DEBUG):
        run(resume_across_hubs(redis_server.url, "r", caplog, redis_server.client()))


def test_resume_across_hubs_on_a_redis_cluster(
        redis_cluster: RedisClusterServer, caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.DEBUG):
        run(resume_across_hubs(redis_cluster.url, "resume-room", caplog, redis_cluster.client()))


def test_a_spent_foreign_or_misnamed_secret_gets_no_seat(redis_server: RedisServer) -> None:
    async def main() -> None:
        url = redis_server.url
        async with cluster_hub(url, resume_grace=10.0) as a, \
                cluster_hub(url, resume_grace=10.0) as b, Watcher(b, "r") as vb:
            ws, w = await join(a, "r", "Aiko")
            pid, secret = w.participant_id, secret_of(w)
            cut(ws)
            await until(lambda: pid in a.rooms["r"].held, what="A holds the seat")
            await until(lambda: redis_server.client().keys("emolink:{r}:resume:*") != [],
                        what="the held seat in Redis")
            # Another room, another name, other roles: a plain new join, the seat stays held.
            for hub, room, name, roles in ((b, "elsewhere", "Aiko", ROLE_SEND),
                                           (b, "r", "Mallory", ROLE_SEND),
                                           (a, "r", "Mallory", ROLE_SEND),
                                           (b, "r", "Aiko", ROLE_SEND | ROLE_VIEW)):
                other, wo = await join(hub, room, name, secret, roles)
                assert room != "r" or wo.participant_id not in (0, pid)
                assert pid in a.rooms["r"].held
                assert redis_server.client().keys("emolink:{r}:resume:*") != []
                await other.close()
            ws2, w2 = await join(b, "r", "Aiko", secret)       # the owner: its seat back
            assert w2.participant_id == pid
            for hub in (a, b):                                  # the same secret again
                replay, wr = await join(hub, "r", "Aiko", secret)
                assert wr.participant_id != pid
                assert wr.options is not None and not wr.options.resumed
                await replay.close()
            assert pid in b.rooms["r"].local
            await ws2.send(Point(quantise([0.25, 0.25])).serialize())
            await until(lambda: vb.points.get(pid) == quantise([0.25, 0.25]),
                        what="the owner's point")
            assert pid not in vb.leaves and vb.joins.count(pid) == 1
            await ws2.close()
    run(main())


def test_a_private_cluster_resumes_only_with_a_valid_token_and_the_old_hub_lets_go(
        redis_server: RedisServer) -> None:
    """The held seat's hub shows no viewer of the room: it hears of the resume on its own
    channel and lets the seat go at once; nobody sees a leave and Redis keeps the seat as the
    new hub's."""
    key = "a-test-secret-that-is-long-enough-0123456789"
    aiko, ben = (mint_token(key, "c", n, "sender") for n in ("Aiko", "Ben"))

    async def main() -> None:
        url = redis_server.url
        async with cluster_hub(url, secret=key) as a, cluster_hub(url, secret=key) as b, \
                Watcher(b, "c", mint_token(key, "c", "v", "viewer")) as vb:
            ws, w = await join(a, "c", "x", token=aiko)
            pid, secret = w.participant_id, secret_of(w)
            cut(ws)
            await until(lambda: redis_server.client().keys("emolink:{c}:resume:*") != [],
                        what="the held seat in Redis")
            thief, answer = await attempt(b, "c", "Aiko", secret)       # no token: refused
            assert isinstance(answer, ErrorMsg) and answer.code == ErrorCode.AUTH
            await thief.close()
            other, wo = await join(b, "c", "x", secret, token=ben)      # someone else's
            assert wo.participant_id != pid
            await other.close()
            ws2, w2 = await join(b, "c", "x", secret, token=aiko)
            assert w2.participant_id == pid
            assert b.cluster is not None
            await until(lambda: pid not in a.rooms["c"].local, timeout=2.0,
                        what="A let the seat go")
            await until(lambda: "c" not in a.rooms, timeout=GRACE + 3.0, what="A's grace over")
            await ws2.send(Point(quantise([0.75, -0.75])).serialize())
            await until(lambda: vb.points.get(pid) == quantise([0.75, -0.75]),
                        what="the point after A let go")
            entry = redis_server.client().hget(K.names_key("c"), str(pid))
            assert entry is not None and msgpack.unpackb(entry) == ["Aiko", b.cluster.id]
            assert pid not in vb.leaves and vb.joins.count(pid) == 1
            await ws2.close()
    run(main())


def test_the_python_sender_keeps_its_id_when_it_comes_back_through_the_other_hub(
        redis_server: RedisServer) -> None:
    """``Sender`` given both hubs tries the next one after a lost link (a load balancer's
    choice, here made certain): it presents its secret there and is the same participant."""
    async def main() -> None:
        url = redis_server.url
        async with cluster_hub(url) as a, cluster_hub(url) as b, Watcher(a, "r") as va, \
                Receiver(b.url, "r") as rb, Sender([a.url, b.url], "r", "Aiko") as s:
            await asyncio.gather(s.wait_connected(), rb.wait_connected())
            pid = s.participant_id
            s.set_point(0.5, -0.5)
            await until(lambda: rb.table.point_of(pid) == quantise([0.5, -0.5]), what="point")
            assert s._ws is not None          # the test cuts the client's own socket
            cut(s._ws)
            await until(lambda: s.resumes == 1 and s.url == b.url, timeout=10.0,
                        what="the resume on hub B")
            assert s.participant_id == pid and pid in b.rooms["r"].local
            s.set_point(-0.5, 0.5)
            await until(lambda: rb.table.point_of(pid) == va.points.get(pid)
                        == quantise([-0.5, 0.5]), what="B's point on both hubs")
            assert pid not in va.leaves and va.joins.count(pid) == 1
    run(main())


def test_on_its_own_hub_of_a_cluster_a_lingering_or_held_seat_comes_back(
        redis_server: RedisServer) -> None:
    async def main() -> None:
        url = redis_server.url
        async with cluster_hub(url) as a, cluster_hub(url) as b, Watcher(b, "r") as vb:
            old, w = await join(a, "r", "Aiko")
            pid = w.participant_id
            # The old connection is still up here: the seat moves, the old one is closed.
            ws, w2 = await join(a, "r", "Aiko", secret_of(w))
            assert w2.participant_id == pid and w2.options is not None and w2.options.resumed
            await old.wait_closed()
            assert old.close_code == 1000 and old.close_reason == "resumed on a newer connection"
            redis = redis_server.client()
            await until(lambda: len(held_in_redis(redis, "r")) == 1,
                        what="only the newer secret's seat in Redis")   # the first one spent
            cut(ws)                                    # now held, and written to Redis again
            await until(lambda: pid in a.rooms["r"].held
                        and held_in_redis(redis, "r")[0][2] <= GRACE * 1000,
                        what="the held seat in Redis")
            [(key, _, _)] = held_in_redis(redis, "r")
            ws3, w3 = await join(a, "r", "Aiko", secret_of(w2))
            assert w3.participant_id == pid and key not in [k for k, _, _ in
                                                            held_in_redis(redis, "r")]
            await ws3.send(Point(quantise([0.5, 0.0])).serialize())
            await until(lambda: vb.points.get(pid) == quantise([0.5, 0.0]), what="the point")
            assert pid not in vb.leaves and vb.joins.count(pid) == 1
            await ws3.close()
    run(main())


def test_a_seat_held_through_a_redis_restart_stays_and_resumes_on_another_hub(
        redis_server: RedisServer) -> None:
    """Redis restarts empty while a lost sender's seat is held: the holding hub writes it back
    (names, point, resume key) at its resync, so no viewer on another hub sees it go, and its
    secret still gets it back there."""
    async def main() -> None:
        url = redis_server.url
        async with cluster_hub(url, resume_grace=20.0) as a, cluster_hub(url) as b, \
                Watcher(b, "r") as vb:
            ws, w = await join(a, "r", "Aiko")
            pid = w.participant_id
            await ws.send(Point(quantise([0.5, 0.5])).serialize())
            await until(lambda: vb.points.get(pid) == quantise([0.5, 0.5]), what="the point")
            cut(ws)
            await until(lambda: pid in a.rooms["r"].held, what="A holds the seat")
            assert a.cluster is not None and b.cluster is not None
            redis_server.stop()
            await until(lambda: not a.cluster.up and not b.cluster.up, what="both see it go")
            fulls = vb.fulls
            redis_server.start()
            await until(lambda: a.cluster.up and b.cluster.up, timeout=20.0,
                        what="both resynchronised")
            await until(lambda: vb.fulls > fulls, what="B's viewer reloaded, FULL")
            await asyncio.sleep(1.0)                  # whatever else the resyncs publish
            assert pid in vb.shown and pid not in vb.leaves
            assert pid in a.rooms["r"].held and pid in b.rooms["r"].remote
            joins = vb.joins.count(pid)               # the FULL frames list everyone again
            ws2, w2 = await join(b, "r", "Aiko", secret_of(w))
            assert w2.participant_id == pid and w2.options is not None and w2.options.resumed
            await ws2.send(Point(quantise([-0.5, 0.0])).serialize())
            await until(lambda: vb.points.get(pid) == quantise([-0.5, 0.0]), what="B's point")
            assert pid not in vb.leaves and vb.joins.count(pid) == joins   # no join again
            # A hears of it through Redis (its moved channel, or the room's join), B's viewer
            # on B: A lets the seat go a little later.
            await until(lambda: pid not in a.rooms["r"].local, what="A let the seat go")
            await asyncio.sleep(0.5)
            assert pid not in vb.leaves and pid in vb.shown
            await ws2.close()
    run(main())


def test_a_name_this_hub_refuses_in_the_rooms_state_is_left_out(
        redis_server: RedisServer) -> None:
    """From this session's review: names in a room's state in Redis (another hub's, perhaps an
    older version's in a rolling upgrade) were taken as they were; one this hub refuses (here
    an Arabic number sign, refused since a75233c) made every FRAME of the room fail to build."""
    async def main() -> None:
        url = redis_server.url
        async with cluster_hub(url) as a, cluster_hub(url) as b, \
                Sender(b.url, "r", "Ben") as ben:
            await ben.wait_connected()
            ben.set_point(0.5, 0.5)
            assert b.cluster is not None
            redis_server.client().hset(K.names_key("r"), "7777",
                                       msgpack.packb(["Ann\u0600", b.cluster.id]))
            async with Receiver(a.url, "r") as rx:
                await rx.wait_connected()
                await until(lambda: "Ben" in rx.table.names, what="A's viewer sees Ben")
                await until(lambda: rx.table.point_of(ben.participant_id)
                            == quantise([0.5, 0.5]), what="and Ben's point")
                assert 7777 not in a.rooms["r"].participants
    run(main())
