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
