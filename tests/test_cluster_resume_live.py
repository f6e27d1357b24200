"""A resume on another hub of the room while the old hub still holds the sender's live seat.

The sender's link to hub A goes silent (the test stops reading and writing its socket, so A
notices nothing before its keepalive gives up, 10-20 s on), and the client comes back through
hub B within a few seconds with its secret. B takes the seat through Redis; A hears of it
(on its own ``moved`` channel when it shows no viewer of the room, also through the room's
channel when it does) and closes the old connection with 1000 "resumed on a newer connection",
with no leave. On one redis-server and on a three-master Redis Cluster.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import logging
from typing import Any

import msgpack
import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

from emolink.hub import Hub
from emolink.hub.cluster import keys as K
from emolink.protocol import ROLE_SEND, ErrorMsg, Hello, HelloOptions, Point, parse_hub, quantise

from .helpers import until
from .redis_cluster import RedisClusterServer
from .redis_server import RedisServer
from .test_cluster_resume import GRACE, Watcher, cluster_hub, held_in_redis, join, run, secret_of


def key_of(room: str, secret: bytes) -> str:
    return K.resume_key(room, hashlib.sha256(secret).digest())


def seat_in_redis(redis: Any, room: str, secret: bytes) -> tuple[list[Any], int] | None:
    """The resume key of ``secret``: its value unpacked and its milliseconds to live."""
    for key, value, ttl in held_in_redis(redis, room):
        if key.decode() == key_of(room, secret):
            return msgpack.unpackb(value), ttl
    return None


def mine(hub: Hub, room: str, pid: int) -> bool:
    return room in hub.rooms and pid in hub.rooms[room].local


async def live_resume(url: str, room: str, redis: Any, viewer_on_a: bool,
                      caplog: pytest.LogCaptureFixture) -> None:
    async with cluster_hub(url) as a, cluster_hub(url) as b, Watcher(b, room) as vb, \
            contextlib.AsyncExitStack() as stack:
        assert a.cluster is not None and b.cluster is not None
        va = await stack.enter_async_context(Watcher(a, room)) if viewer_on_a else None
        old = await connect(a.url, ping_interval=None)      # the client pings nothing either
        await old.send(Hello(room, "Aiko", ROLE_SEND,
                             options=HelloOptions(resume_asked=True)).serialize())
        w = parse_hub(await old.recv(), 2)                 # type: ignore[arg-type]
        pid, secret = w.participant_id, secret_of(w)       # type: ignore[union-attr,arg-type]
        await old.send(Point(quantise([0.5, 0.5])).serialize())
        await until(lambda: vb.points.get(pid) == quantise([0.5, 0.5]), what="the point on B")
        # The seat is in Redis from the WELCOME on, live (a long expiry), hashed.
        await until(lambda: seat_in_redis(redis, room, secret) is not None, what="the live seat")
        value, ttl = seat_in_redis(redis, room, secret)    # type: ignore[misc]
        assert value == [pid, ROLE_SEND, "Aiko", a.cluster.id] and ttl > GRACE * 1000 * 100
        # The link goes silent: A reads and writes nothing more on it, and notices nothing.
        old.transport.pause_reading()
        await asyncio.sleep(0.5)
        ws2, w2 = await join(b, room, "Aiko", secret)
        assert w2.participant_id == pid and w2.options is not None and w2.options.resumed
        assert pid not in a.rooms[room].held                # A had not noticed the loss
        await until(lambda: not mine(a, room, pid), timeout=3.0, what="A lets the seat go")
        assert mine(b, room, pid)
        entry = redis.hget(K.names_key(room), str(pid))
        assert msgpack.unpackb(entry) == ["Aiko", b.cluster.id]
        assert seat_in_redis(redis, room, secret) is None   # taken once
        assert seat_in_redis(redis, room, secret_of(w2))[0] == [pid, ROLE_SEND, "Aiko",
                                                                 b.cluster.id]
        # The old connection's last words: a close 1000, no ERROR.
        old.transport.resume_reading()
        last: list[Any] = []
        with contextlib.suppress(ConnectionClosed):
            async for data in old:
                last.append(parse_hub(data, 2))            # type: ignore[arg-type]
        assert not any(isinstance(m, ErrorMsg) for m in last), last
        assert old.close_code == 1000 and old.close_reason == "resumed on a newer connection"
        await ws2.send(Point(quantise([-0.5, 0.25])).serialize())
        viewers = [vb] if va is None else [va, vb]
        await until(lambda: all(v.points.get(pid) == quantise([-0.5, 0.25]) for v in viewers),
                    what="B's point for the resumed id on every viewer")
        for hub in (a, b):                                  # the old secret again: nothing
            replay, wr = await join(hub, room, "Aiko", secret)
            assert wr.participant_id != pid and wr.options is not None and not wr.options.resumed
            await replay.close()
        await asyncio.sleep(GRACE + 1.0)                    # whatever A had: nothing leaves
        assert mine(b, room, pid) and not mine(a, room, pid)
        for v in viewers:
            assert pid not in v.leaves and v.joins.count(pid) == 1
        await ws2.close()
        await until(lambda: all(pid in v.leaves for v in viewers), what="a real leave")
        await until(lambda: seat_in_redis(redis, room, secret_of(w2)) is None,
                    what="the leave deletes the seat")
    logged = "\n".join(r.getMessage() + repr(r.args) for r in caplog.records)
    for s in (secret, secret_of(w2)):
        assert s.hex() not in logged and repr(s) not in logged
        assert hashlib.sha256(s).hexdigest() not in logged
    assert not [r for r in caplog.records if r.levelno >= logging.ERROR]


@pytest.mark.parametrize("viewer_on_a", [True, False], ids=["A-shows-a-viewer", "A-shows-none"])
def test_a_lingering_seat_moves_to_another_hub_of_one_redis(
        redis_server: RedisServer, caplog: pytest.LogCaptureFixture, viewer_on_a: bool) -> None:
    with caplog.at_level(logging.DEBUG):
        run(live_resume(redis_server.url, "r", redis_server.client(), viewer_on_a, caplog))


@pytest.mark.parametrize("viewer_on_a", [True, False], ids=["A-shows-a-viewer", "A-shows-none"])
def test_a_lingering_seat_moves_to_another_hub_of_a_redis_cluster(
        redis_cluster: RedisClusterServer, caplog: pytest.LogCaptureFixture,
        viewer_on_a: bool) -> None:
    with caplog.at_level(logging.DEBUG):
        run(live_resume(redis_cluster.url, "live-room", redis_cluster.client(), viewer_on_a,
                        caplog))


class Freezer:
    """A TCP proxy to a hub that the test can freeze: nothing goes either way, nothing closes
    (a phone's link gone silent, the hub none the wiser), until it thaws."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.thawed = asyncio.Event()
        self.thawed.set()
        self.server: asyncio.Server | None = None
        self.url = ""
        self.tasks: list[asyncio.Task[Any]] = []

    async def __aenter__(self) -> Freezer:
        self.server = await asyncio.start_server(self._conn, "127.0.0.1", 0)
        self.url = f"ws://127.0.0.1:{self.server.sockets[0].getsockname()[1]}/"
        return self

    async def __aexit__(self, *exc: object) -> None:
        assert self.server is not None
        self.thawed.set()
        self.server.close()
        for t in self.tasks:
            t.cancel()
        await asyncio.gather(*self.tasks, return_exceptions=True)

    async def _conn(self, cr: asyncio.StreamReader, cw: asyncio.StreamWriter) -> None:
        ur, uw = await asyncio.open_connection("127.0.0.1", self.port)
        self.tasks += [asyncio.create_task(self._pipe(cr, uw)),
                       asyncio.create_task(self._pipe(ur, cw))]

    async def _pipe(self, r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
        with contextlib.suppress(ConnectionError):
            while True:
                await self.thawed.wait()
                data = await r.read(65536)
                await self.thawed.wait()
                if not data:
                    break
                w.write(data)
                await w.drain()
        w.close()


def test_the_python_sender_comes_back_through_hub_b_while_its_frozen_link_lingers_on_a(
        redis_server: RedisServer) -> None:
    """The real client: its link to A freezes (a proxy stops passing bytes, closes nothing);
    it drops the link after ``reconnect_after`` (5 s) and comes back through B with its secret,
    long before A's keepalive would give up on the old connection."""
    from emolink.receiver import Receiver
    from emolink.sender import Sender

    async def main() -> None:
        url = redis_server.url
        async with cluster_hub(url) as a, cluster_hub(url) as b, Watcher(a, "r") as va, \
                Receiver(b.url, "r") as rb, Freezer(a.port) as proxy, \
                Sender([proxy.url, b.url], "r", "Aiko") as s:
            await asyncio.gather(s.wait_connected(), rb.wait_connected())
            pid = s.participant_id
            s.set_point(0.5, -0.5)
            await until(lambda: rb.table.point_of(pid) == va.points.get(pid)
                        == quantise([0.5, -0.5]), what="the point on both hubs")
            proxy.thawed.clear()
            took = await until(lambda: s.resumes == 1 and s.url == b.url, timeout=10.0,
                               what="the resume on hub B")
            assert took < 8.0 and s.participant_id == pid and mine(b, "r", pid)
            await until(lambda: not mine(a, "r", pid), timeout=3.0, what="A lets the seat go")
            assert a.stats.closes[(1000, "resumed on a newer connection")] == 1
            s.set_point(-0.5, 0.5)
            await until(lambda: rb.table.point_of(pid) == va.points.get(pid)
                        == quantise([-0.5, 0.5]), what="B's point on both hubs")
            assert pid not in va.leaves and va.joins.count(pid) == 1
    run(main())
