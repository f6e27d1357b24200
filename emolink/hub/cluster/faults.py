"""A hub's cluster faults: Redis lost and back, its heartbeat, and reaping hubs that died.

Any connection error marks Redis down (logged once). The hub keeps serving its local
participants, refuses new senders (FULL, try again), and reconnects with jittered exponential
backoff; on return it rewrites its own part of every room, publishes it as FULL frames, and
reloads the rooms it shows to viewers, whose next frame is FULL. A hub that dies is reaped by
the others once its heartbeat key expires (``keys.DEAD_HUB_GONE_S``).

``Faults`` is the part of ``backplane.Backplane`` that does this; it holds no state of its own.
"""

from __future__ import annotations

import asyncio
import logging
import random
from collections.abc import Coroutine
from typing import TYPE_CHECKING, Any

import msgpack
import redis.asyncio as aioredis
from redis.asyncio.client import PubSub
from redis.exceptions import ConnectionError as RedisConnectionError
from redis.exceptions import TimeoutError as RedisTimeoutError

from . import keys as K

if TYPE_CHECKING:
    from ...protocol import Frame
    from ..server import Hub
    from .backplane import BackplaneStats, Link

log = logging.getLogger("emolink.hub.cluster")

OUTAGE_ERRORS = (RedisConnectionError, RedisTimeoutError, OSError)
Command = tuple[Any, ...]


class Faults:
    """Outage, recovery, heartbeat and reaper of one hub's backplane (mixed into it)."""

    hub: Hub
    id: str
    _idb: bytes
    redis: aioredis.Redis
    up: bool
    sharded: bool
    links: dict[str, Link]
    stats: BackplaneStats
    _pubsub: PubSub | None
    _batch: list[Command]
    _queue: asyncio.Queue[list[Command]]
    _viewers_sent: dict[str, int]
    _recovering: bool

    if TYPE_CHECKING:
        def _spawn(self, coro: Coroutine[Any, Any, Any]) -> asyncio.Task[Any]: ...
        async def _execute(self, batch: list[Command]) -> None: ...
        async def _load(self, link: Link, full: bool = False) -> None: ...
        def _publish(self, room: str, data: bytes) -> Command: ...
        def _frame_commands(self, room: str, frame: Frame) -> list[Command]: ...
        def _viewer_commands(self, room: str, count: int) -> list[Command]: ...
        def _leave_commands(self, room: str, pids: list[int], publish: bool = True,
                            hub: str | None = None) -> list[Command]: ...

    def _down(self, exc: BaseException) -> None:
        if not self.up and self._recovering:
            return
        self.up = False
        self.stats.outages += 1
        self.hub.health_problem = "lost its Redis backplane; reconnecting"   # /healthz: 503
        log.warning("redis unavailable (%s): serving local participants only, reconnecting",
                    exc or type(exc).__name__)
        self._batch.clear()
        while not self._queue.empty():
            self._queue.get_nowait()
        self._pubsub = None
        if not self._recovering:
            self._recovering = True
            self._spawn(self._recover())

    async def _recover(self) -> None:
        delay = K.RECONNECT_MIN_S
        try:
            while True:
                await asyncio.sleep(delay * random.uniform(0.5, 1.5))
                try:
                    await self._resync()
                    break
                except OUTAGE_ERRORS:
                    delay = min(delay * 2, K.RECONNECT_MAX_S)
        finally:
            self._recovering = False
        self.hub.health_problem = None
        self.hub.metrics.redis_reconnects.inc()
        log.warning("redis is back: resynchronised %d rooms", len(self.hub.rooms))

    async def _resync(self) -> None:
        """Write this hub's whole part of every room to Redis, then reload what viewers see."""
        info = await self.redis.info("server")
        self.sharded = int(str(info["redis_version"]).split(".")[0]) >= K.SHARDED_PUBSUB_VERSION
        owned = await self.redis.smembers(K.own_key(self.id))
        # From here to ``self.up = True`` nothing is awaited, so no change falls in between.
        batch: list[Command] = [
            ("SET", K.heartbeat_key(self.id), 1, "PX", int(K.HEARTBEAT_TTL_S * 1000)),
            ("SADD", K.HUBS, self.id)]
        local: set[tuple[str, int]] = set()
        self._viewers_sent.clear()
        for room in self.hub.rooms.values():
            ps = list(room.by_conn.values())
            local |= {(room.name, p.pid) for p in ps}
            if ps:
                batch.append(("HSET", K.names_key(room.name),
                              *(x for p in ps for x in (b"%d" % p.pid,
                                                        msgpack.packb([p.name, self.id])))))
                batch.append(("SADD", K.own_key(self.id),
                              *(K.own_member(room.name, p.pid) for p in ps)))
                batch.append(("EVAL", K.RAISE_NEXT_LUA, 1, K.next_key(room.name),
                              max(p.pid for p in ps)))
            batch.append(self._publish(room.name, self._idb + room.local_snapshot().serialize()))
            frame = room.local_snapshot()
            if frame.points or frame.stale:
                batch.extend(c for c in self._frame_commands(room.name, frame)
                             if c[0] == "HSET")
            if room.viewers:
                batch.extend(self._viewer_commands(room.name, len(room.viewers)))
        for member in owned:
            name, pid = K.parse_own_member(member)
            if pid and (name, pid) not in local:
                batch.extend(self._leave_commands(name, [pid]))
            elif not pid and name not in self._viewers_sent:
                batch.extend(self._viewer_commands(name, 0))
        self.up = True
        self._queue.put_nowait(batch)
        self._pubsub = None
        for link in list(self.links.values()):
            link.buffer = []
            link.ready = asyncio.Event()
            self._spawn(self._load(link, full=True))

    async def _heartbeat(self) -> None:
        while True:
            await asyncio.sleep(K.HEARTBEAT_INTERVAL_S)
            if not self.up:
                continue
            try:
                ok = await self.redis.set(K.heartbeat_key(self.id), 1,
                                          px=int(K.HEARTBEAT_TTL_S * 1000), xx=True)
                self.stats.commands += 1
                if not ok:
                    log.warning("this hub's heartbeat had expired: resynchronising")
                    await self._resync()
            except OUTAGE_ERRORS as exc:
                self._down(exc)

    async def _reaper(self) -> None:
        while True:
            await asyncio.sleep(K.REAP_INTERVAL_S)
            if not self.up:
                continue
            try:
                await self._reap()
            except OUTAGE_ERRORS as exc:
                self._down(exc)

    async def _reap(self) -> None:
        others = [K.text(h) for h in await self.redis.smembers(K.HUBS)]
        others = [h for h in others if h != self.id]
        if not others:
            return
        pipe = self.redis.pipeline(transaction=False)
        for h in others:
            pipe.exists(K.heartbeat_key(h))
        alive = await pipe.execute()
        self.stats.commands += 1 + len(others)
        for h, up in zip(others, alive, strict=True):
            if up or not await self.redis.set(f"emolink:reap:{h}", self.id, nx=True,
                                              px=int(K.REAP_LOCK_S * 1000)):
                continue
            n = await self._remove_hub(h)
            log.warning("hub %s stopped answering: its %d participants left their rooms", h, n)

    async def _remove_hub(self, hub: str) -> int:
        """Every participant and viewer count of ``hub`` out of every room, leaves published."""
        by_room: dict[str, list[int]] = {}
        for member in await self.redis.smembers(K.own_key(hub)):
            name, pid = K.parse_own_member(member)
            by_room.setdefault(name, []).append(pid)
        batch: list[Command] = []
        for name, pids in by_room.items():
            real = [p for p in pids if p]
            if real:
                batch.extend(self._leave_commands(name, real, hub=hub))
            batch.append(("HDEL", K.viewers_key(name), hub))
        batch += [("DEL", K.own_key(hub)), ("SREM", K.HUBS, hub), ("DEL", K.heartbeat_key(hub))]
        await self._execute(batch)
        return sum(len([p for p in pids if p]) for pids in by_room.values())
