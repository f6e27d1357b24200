"""All of one hub's Redis I/O: admission, per-tick publication, subscriptions, faults.

The hub calls in synchronously from its event loop (``before_tick``, ``after_ticks``,
``released``) and awaits ``admit`` and ``link`` while a HELLO is being accepted. Commands of one
tick go to Redis as one pipeline, in order, from a single writer task; at most one message per
room per tick is published (this hub's changes as a FRAME, behind its 16-byte hub id).

Fault handling (Redis down, resynchronisation, heartbeat, reaping dead hubs) is in ``faults``.
"""

from __future__ import annotations

import asyncio
import logging
import secrets
import time
from collections.abc import Coroutine
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import msgpack
import redis.asyncio as aioredis
from redis.asyncio.client import PubSub
from redis.asyncio.retry import Retry
from redis.backoff import NoBackoff
from redis.exceptions import RedisError, ResponseError
from redis.exceptions import TimeoutError as RedisTimeoutError

from ...errors import LimitError, WireError
from ...protocol import ROLE_SEND, ErrorCode, Frame, Hello, parse_hub
from ..room import Room
from . import keys as K
from .faults import OUTAGE_ERRORS, Command, Faults

if TYPE_CHECKING:
    from ..server import Hub

log = logging.getLogger("emolink.hub.cluster")



@dataclass
class Link:
    """A room this hub shows to viewers: subscribed, and loaded from Redis once."""

    room: Room
    ready: asyncio.Event = field(default_factory=asyncio.Event)
    buffer: list[bytes] | None = field(default_factory=list)   # messages while loading


@dataclass
class BackplaneStats:
    """Counters since start: commands and bytes sent to Redis, messages published."""

    commands: int = 0
    bytes_out: int = 0
    published: int = 0
    outages: int = 0


class Backplane(Faults):
    """One hub's membership in a cluster (``emolink hub --redis URL``)."""

    def __init__(self, hub: Hub, url: str) -> None:
        self.hub = hub
        self.id = secrets.token_hex(K.HUB_ID_BYTES // 2)
        self._idb = self.id.encode()
        # A bounded pool: a class joining at once waits for a connection instead of opening one
        # per HELLO; our own backoff (not redis-py's retries) decides when to try again.
        pool = aioredis.BlockingConnectionPool.from_url(
            url, max_connections=K.REDIS_POOL_CONNECTIONS, timeout=K.REDIS_TIMEOUT_S,
            socket_timeout=K.REDIS_TIMEOUT_S, socket_connect_timeout=K.REDIS_TIMEOUT_S,
            retry=Retry(NoBackoff(), 0))
        self.redis = aioredis.Redis(connection_pool=pool)
        self.up = False
        self.sharded = True
        self.links: dict[str, Link] = {}
        self.stats = BackplaneStats()
        self._pubsub: PubSub | None = None
        self._batch: list[Command] = []
        self._queue: asyncio.Queue[list[Command]] = asyncio.Queue()
        self._viewers_sent: dict[str, int] = {}
        self._tasks: set[asyncio.Task[Any]] = set()
        self._reader: asyncio.Task[None] | None = None
        self._recovering = False
        self._admit = self.redis.register_script(K.ADMIT_LUA)

    # -- life ------------------------------------------------------------------------------------

    async def start(self) -> None:
        """Join the cluster; if Redis cannot be reached yet, keep trying in the background."""
        for loop in (self._writer, self._heartbeat, self._reaper, self._counts):
            self._spawn(loop())
        try:
            await self._resync()
        except OUTAGE_ERRORS as exc:
            self._down(exc)

    async def stop(self) -> None:
        """Leave the cluster: this hub's participants leave every room now."""
        try:
            if self.up:
                await asyncio.wait_for(self._drain(), K.REDIS_TIMEOUT_S)
                await asyncio.wait_for(self._remove_hub(self.id), K.REDIS_TIMEOUT_S)
        except (*OUTAGE_ERRORS, RedisError, TimeoutError) as exc:
            log.warning("could not leave the cluster cleanly: %s", exc)
        for t in list(self._tasks):
            t.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        if self._pubsub is not None:
            await self._pubsub.aclose()
        await self.redis.aclose()

    def _spawn(self, coro: Coroutine[Any, Any, Any]) -> asyncio.Task[Any]:
        task = asyncio.get_running_loop().create_task(coro)
        self._tasks.add(task)
        task.add_done_callback(self._done)
        return task

    def _done(self, task: asyncio.Task[Any]) -> None:
        self._tasks.discard(task)
        if not task.cancelled() and task.exception() is not None:
            log.error("cluster task failed", exc_info=task.exception())

    # -- admission (awaited by a session while its HELLO is accepted) ----------------------------

    async def admit(self, hello: Hello) -> int:
        """A participant id unique room-wide (0 for a viewer); LimitError FULL when the room is
        full room-wide or Redis is unreachable (the client tries again)."""
        if not hello.roles & ROLE_SEND:
            return 0
        if not self.up:
            raise LimitError("the hub's cluster is unavailable; try again", ErrorCode.FULL)
        room = hello.room
        limit = self.hub.config.max_participants
        try:
            pid = int(await self._admit(
                keys=[K.names_key(room), K.next_key(room), K.own_key(self.id)],
                args=[limit, msgpack.packb([hello.name, self.id]), room]))
        except OUTAGE_ERRORS as exc:
            self._down(exc)
            raise LimitError("the hub's cluster is unavailable; try again",
                             ErrorCode.FULL) from exc
        self.stats.commands += 1
        if pid == 0:
            raise LimitError(f"room holds at most {limit} senders", ErrorCode.FULL)
        if pid < 0:
            raise LimitError("no free participant id in this room", ErrorCode.FULL)
        return pid

    def abandon(self, room: str, pid: int) -> None:
        """An admitted participant never joined (its connection went first): free its id."""
        if pid:
            self._batch.extend(self._leave_commands(room, [pid]))

    async def link(self, room: Room) -> None:
        """Subscribe to ``room`` and load its state, so a viewer's snapshot has everyone."""
        link = self.links.get(room.name)
        if link is None or link.room is not room:
            link = self.links[room.name] = Link(room)
            if self.up:
                self._spawn(self._load(link))
            else:
                link.buffer = None
                link.ready.set()
        try:
            await asyncio.wait_for(link.ready.wait(), K.LOAD_TIMEOUT_S)
        except TimeoutError:
            log.warning("room=%r: its cluster state did not load in time", room.name)

    async def _load(self, link: Link, full: bool = False) -> None:
        room = link.room
        try:
            await self._subscribe(room.name)
            pipe = self.redis.pipeline(transaction=False)
            pipe.hgetall(K.names_key(room.name))
            pipe.hgetall(K.points_key(room.name))
            names, points = await pipe.execute()
            self.stats.commands += 2
            self._apply_state(room, names, points)
            if full:
                room.delta.full = True
        except OUTAGE_ERRORS as exc:
            self._down(exc)
        finally:
            buffered, link.buffer = link.buffer or [], None
            for data in buffered:
                self._apply(room, data)
            link.ready.set()

    def _apply_state(self, room: Room, names: dict[bytes, bytes],
                     points: dict[bytes, bytes]) -> None:
        present: dict[int, tuple[str, str]] = {}
        for k, v in names.items():
            name, hub = msgpack.unpackb(v)
            if hub != self.id:
                present[int(k)] = (name, hub)
        room.remote_leave([pid for pid in room.remote_ids() if pid not in present])
        for pid, (name, hub) in present.items():
            room.remote_join(pid, name, hub)
        records, stale = [], []
        for k, v in points.items():
            pid = int(k)
            if pid in present and len(v) == room.dims + 1:
                records.append(pid.to_bytes(2, "big") + v[:-1])
                if v[-1]:
                    stale.append(pid)
        room.remote_points(b"".join(records))
        room.remote_stale(tuple(stale))

    # -- ticks (called by the hub, synchronously) ------------------------------------------------

    def before_tick(self, room: Room, now: float) -> None:
        """Take this tick's local changes of ``room`` for Redis, before the tick sends them."""
        room.check_stale(now)
        frame = room.local_frame(room.delta)
        if not self.up:
            return
        if frame is not None:
            self._batch.extend(self._frame_commands(room.name, frame))
        nv = len(room.viewers)
        if nv != self._viewers_sent.get(room.name, 0):
            self._batch.extend(self._viewer_commands(room.name, nv))
        if room.viewers and room.name not in self.links:
            self._spawn(self.link(room))

    def released(self, room: Room) -> None:
        """``room`` has no local connection left and is forgotten: its last changes go out."""
        self.before_tick(room, time.monotonic())
        if self.up and self._viewers_sent.get(room.name, 0):
            self._batch.extend(self._viewer_commands(room.name, 0))

    def after_ticks(self) -> None:
        """Send this tick's commands as one pipeline; drop links of rooms with no viewers."""
        for name, link in list(self.links.items()):
            room = self.hub.rooms.get(name)
            if room is not link.room or not link.room.viewers:
                del self.links[name]
                link.room.drop_remote()
                if self.up:
                    self._spawn(self._unsubscribe(name))
        if not self._batch:
            return
        batch, self._batch = self._batch, []
        if self._queue.qsize() >= K.MAX_QUEUED_BATCHES:
            self._down(RedisTimeoutError("Redis is not keeping up"))
            return
        self._queue.put_nowait(batch)

    def _frame_commands(self, room: str, frame: Frame) -> list[Command]:
        cmds: list[Command] = []
        size = 2 + self.hub.model.dims
        mapping: list[bytes] = []
        for i in range(0, len(frame.points), size):
            r = frame.points[i:i + size]
            mapping += [b"%d" % int.from_bytes(r[:2], "big"), r[2:] + b"\0"]
        rooms = self.hub.rooms.get(room)
        if rooms is not None:
            for pid in frame.stale:
                p = rooms.participants.get(pid)
                if p is not None and p.record is not None:
                    mapping += [b"%d" % pid, p.record[2:] + b"\1"]
        if mapping:
            cmds.append(("HSET", K.points_key(room), *mapping))
        if frame.leaves:
            cmds.extend(self._leave_commands(room, list(frame.leaves), publish=False))
        cmds.append(self._publish(room, self._idb + frame.serialize()))
        return cmds

    def _leave_commands(self, room: str, pids: list[int], publish: bool = True,
                        hub: str | None = None) -> list[Command]:
        hub = hub or self.id
        ids = [b"%d" % pid for pid in pids]
        cmds: list[Command] = [("HDEL", K.names_key(room), *ids),
                               ("HDEL", K.points_key(room), *ids),
                               ("SREM", K.own_key(hub), *(K.own_member(room, p) for p in pids))]
        if publish:
            leave = Frame(0, 0, b"", (), tuple(sorted(pids)), (), 0).serialize()
            cmds.append(self._publish(room, hub.encode() + leave))
        cmds.append(self._forget_if_empty(room))
        return cmds

    @staticmethod
    def _forget_if_empty(room: str) -> Command:
        return ("EVAL", K.FORGET_EMPTY_LUA, 4, K.names_key(room), K.viewers_key(room),
                K.next_key(room), K.points_key(room))

    def _viewer_commands(self, room: str, count: int) -> list[Command]:
        self._viewers_sent[room] = count
        if count:
            return [("HSET", K.viewers_key(room), self.id, count),
                    ("SADD", K.own_key(self.id), K.own_member(room, 0))]
        self._viewers_sent.pop(room, None)
        return [("HDEL", K.viewers_key(room), self.id),
                ("SREM", K.own_key(self.id), K.own_member(room, 0)), self._forget_if_empty(room)]

    def _publish(self, room: str, data: bytes) -> Command:
        self.stats.published += 1
        self.hub.metrics.redis_messages_out.inc()
        return ("SPUBLISH" if self.sharded else "PUBLISH", K.channel(room), data)

    async def _writer(self) -> None:
        while True:
            batch = await self._queue.get()
            if not self.up:
                continue
            try:
                await self._execute(batch)
            except OUTAGE_ERRORS as exc:
                self._down(exc)
            except ResponseError as exc:
                log.error("redis refused a command: %s", exc)

    async def _execute(self, batch: list[Command]) -> None:
        pipe = self.redis.pipeline(transaction=False)
        for cmd in batch:
            pipe.execute_command(*cmd)
        await pipe.execute()
        self.stats.commands += len(batch)
        self.stats.bytes_out += sum(len(a) if isinstance(a, bytes | str) else 8
                                    for cmd in batch for a in cmd)

    async def _drain(self) -> None:
        self.after_ticks()
        while not self._queue.empty():
            await self._execute(self._queue.get_nowait())

    # -- subscriptions ---------------------------------------------------------------------------

    async def _subscribe(self, room: str) -> None:
        ps = self._pubsub
        if ps is None:
            ps = self._pubsub = self.redis.pubsub(ignore_subscribe_messages=True)
        if self.sharded:
            await ps.ssubscribe(K.channel(room))
        else:
            await ps.subscribe(K.channel(room))
        if self._reader is None or self._reader.done():
            self._reader = self._spawn(self._read(ps))

    async def _unsubscribe(self, room: str) -> None:
        ps = self._pubsub
        if ps is None:
            return
        try:
            if self.sharded:
                await ps.sunsubscribe(K.channel(room))
            else:
                await ps.unsubscribe(K.channel(room))
        except OUTAGE_ERRORS as exc:
            self._down(exc)

    async def _read(self, ps: PubSub) -> None:
        try:
            while ps is self._pubsub:
                if not ps.subscribed:
                    await asyncio.sleep(0.05)
                    continue
                msg = await ps.get_message(ignore_subscribe_messages=True, timeout=1.0)
                if msg is not None and msg["type"] in ("message", "smessage"):
                    self._on_message(msg["channel"], msg["data"])
        except OUTAGE_ERRORS as exc:
            self._down(exc)

    def _on_message(self, chan: bytes, data: bytes) -> None:
        self.hub.metrics.redis_messages_in.inc()
        if data[:K.HUB_ID_BYTES] == self._idb:
            return
        link = self.links.get(K.room_of_channel(chan))
        if link is None:
            return
        if link.buffer is not None:
            link.buffer.append(data)
        else:
            self._apply(link.room, data)

    def _apply(self, room: Room, data: bytes) -> None:
        """Another hub's tick (or a reaper's leaves) into ``room``."""
        hub = data[:K.HUB_ID_BYTES].decode(errors="replace")
        try:
            frame = parse_hub(data[K.HUB_ID_BYTES:], room.dims)
        except WireError as exc:
            log.warning("room=%r: unreadable message from hub %s: %s", room.name, hub, exc)
            return
        if not isinstance(frame, Frame):
            return
        if frame.full:      # that hub's whole part of the room: whoever is missing left
            keep = {pid for pid, _ in frame.joins}
            room.remote_leave([pid for pid in room.remote_ids(hub) if pid not in keep])
        for pid, name in frame.joins:
            if not room.remote_join(pid, name, hub):
                log.error("room=%r: id %d is local here and on hub %s", room.name, pid, hub)
        room.remote_points(frame.points)
        room.remote_stale(frame.stale)
        room.remote_leave([pid for pid in frame.leaves if pid in room.remote_ids(hub)])

    async def _counts(self) -> None:
        """Room-wide watcher and participant counts, for FRAMEs and STATUS."""
        while True:
            await asyncio.sleep(K.COUNTS_POLL_S)
            rooms = list(self.hub.rooms.values())
            if not self.up or not rooms:
                continue
            try:
                pipe = self.redis.pipeline(transaction=False)
                for room in rooms:
                    pipe.hgetall(K.viewers_key(room.name))
                    pipe.hlen(K.names_key(room.name))
                res = await pipe.execute()
                self.stats.commands += 2 * len(rooms)
            except OUTAGE_ERRORS as exc:
                self._down(exc)
                continue
            for i, room in enumerate(rooms):
                viewers, n = res[2 * i], res[2 * i + 1]
                room.remote_viewers = sum(int(v) for h, v in viewers.items()
                                          if K.text(h) != self.id)
                linked = room.name in self.links
                room.unseen_participants = 0 if linked else max(0, n - len(room.participants))
