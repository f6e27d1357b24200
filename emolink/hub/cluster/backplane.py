"""All of one hub's Redis I/O: admission, per-tick publication, subscriptions, faults.

The hub calls in synchronously from its event loop (``before_tick``, ``after_ticks``,
``released``) and awaits ``admit`` and ``link`` while a HELLO is being accepted. Commands of one
tick go to Redis from a single writer task, as one pipeline per node (one for a single server),
in order; at most one message per room per tick is published (this hub's changes as a FRAME,
behind its 16-byte hub id), by SPUBLISH to the room's shard.

Subscriptions are in ``subs``; faults (a node lost and back, heartbeat, reaping dead hubs) in
``faults``. The hub is seen through ``host.ClusterHost`` only.
"""

from __future__ import annotations

import asyncio
import logging
import secrets
import time
from collections.abc import Coroutine
from typing import Any

import msgpack
from redis.exceptions import ConnectionError as RedisConnectionError
from redis.exceptions import TimeoutError as RedisTimeoutError

from ...errors import LimitError
from ...protocol import ROLE_SEND, ErrorCode, Frame, Hello
from ..room import Room
from . import keys as K
from .connect import LEAVE_ERRORS, OUTAGE_ERRORS, UNKNOWN, Command, Shards, open_client
from .faults import Faults
from .host import ClusterHost
from .resume import UNAVAILABLE, Resumes
from .state import BackplaneStats, Batch
from .subs import Subscriptions

log = logging.getLogger("emolink.hub.cluster")

STOP_ROUNDS = 5         # times a task still running at shutdown is cancelled ...
STOP_WAIT_S = 1.0       # ... this long apart


class Backplane(Subscriptions, Faults, Resumes):
    """One hub's membership in a cluster (``emolink hub --redis URL``)."""

    def __init__(self, host: ClusterHost, url: str) -> None:
        self.host = host
        self.id = secrets.token_hex(K.HUB_ID_BYTES // 2)
        self._idb = self.id.encode()
        self.redis, cluster = open_client(url)
        self.shards = Shards(self.redis, cluster)
        # Every node is down until resynced (a cluster's nodes are learnt at connect).
        self.down = {n: time.monotonic() for n in self.shards.nodes() or [UNKNOWN]}
        self.sharded = True
        self.links = {}
        self.stats = BackplaneStats()
        self.pubsub = None
        self.batch = Batch()
        self.queue = asyncio.Queue()
        self.owned = set()
        self.viewers_sent = {}
        self.run_ids = {}
        self._tasks = set()
        self._reader = None
        self._recovering = set()
        self._admit = self.redis.register_script(K.ADMIT_LUA)
        # A class joining at once waits here for a connection: a cluster client's pool does
        # not wait (it raises when full), and a full pool is not an outage.
        self.gate = asyncio.Semaphore(K.CONCURRENT_COMMANDS)
        self._owning: dict[str, asyncio.Future[None]] = {}
        self._subscribing = asyncio.Lock()

    # -- life ------------------------------------------------------------------------------------

    async def start(self) -> None:
        """Join the cluster; if Redis cannot be reached yet, keep trying in the background."""
        for loop in (self._writer, self._heartbeat, self._reaper, self._counts):
            self.spawn(loop())
        await self.connect()

    async def stop(self) -> None:
        """Leave the cluster: this hub's participants leave every room now."""
        try:
            if self.up:
                await asyncio.wait_for(self._drain(), K.REDIS_TIMEOUT_S)
                await asyncio.wait_for(self.remove_hub(self.id), K.REDIS_TIMEOUT_S)
        except LEAVE_ERRORS as exc:
            log.warning("could not leave the cluster cleanly: %s", exc)
        await self._stop_tasks()
        await self.close_pubsub()
        await self.redis.aclose()

    async def _stop_tasks(self) -> None:
        """Cancel every task of ours and wait for each. A cancellation can be lost inside a
        client library (seen once in a few dozen runs: the reaper, cancelled at shutdown, was
        found sleeping in its next round, and the shutdown waited for it forever), so what is
        still running a moment later is cancelled again, a bounded number of times."""
        pending = set(self._tasks)
        for _ in range(STOP_ROUNDS):
            if not pending:
                return
            for t in pending:
                t.cancel()
            _, pending = await asyncio.wait(pending, timeout=STOP_WAIT_S)
        if pending:
            log.error("%d cluster tasks did not stop: %s", len(pending),
                      ", ".join(sorted(t.get_name() for t in pending)))

    def spawn(self, coro: Coroutine[Any, Any, Any]) -> asyncio.Task[Any]:
        task = asyncio.get_running_loop().create_task(
            coro, name=getattr(coro, "__qualname__", None))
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
        full room-wide or its part of Redis is unreachable (the client tries again)."""
        if not hello.roles & ROLE_SEND:
            return 0
        room = hello.room
        node = self.node_of_room(room)
        if node in self.down or self.hub_node in self.down:
            raise LimitError(UNAVAILABLE, ErrorCode.FULL)
        limit = self.host.config.max_participants
        try:
            await self._own(room)
            async with self.gate:
                pid = int(await self._admit(keys=[K.names_key(room), K.next_key(room)],
                                            args=[limit, msgpack.packb([hello.name, self.id])]))
        except OUTAGE_ERRORS as exc:
            self.mark_down(node, exc)
            raise LimitError(UNAVAILABLE, ErrorCode.FULL) from exc
        self.stats.commands += 1
        if pid == 0:
            raise LimitError(f"room holds at most {limit} senders", ErrorCode.FULL)
        if pid < 0:
            raise LimitError("no free participant id in this room", ErrorCode.FULL)
        return pid

    async def _own(self, room: str) -> None:
        """``room`` is in this hub's own set before anything of this hub is written to it (so
        a reaper finds it if this hub dies right after). Sent through the writer, in order."""
        if room in self.owned:
            return
        done = self._owning.get(room)
        if done is None or done.done():     # one request per room, however many join at once
            done = self._owning[room] = asyncio.get_running_loop().create_future()
            done.add_done_callback(lambda _: self._owning.pop(room, None))
            self.queue.put_nowait(Batch(own={room}, done=done))
        await asyncio.wait_for(asyncio.shield(done), K.REDIS_TIMEOUT_S * 2)

    def abandon(self, room: str, pid: int) -> None:
        """An admitted participant never joined (its connection went first): free its id."""
        if pid:
            self.batch.commands.extend(self.leave_commands(room, [pid]))

    # -- ticks (called by the hub, synchronously) ------------------------------------------------

    def before_tick(self, room: Room, now: float) -> None:
        """Take this tick's local changes of ``room`` for Redis, before the tick sends them."""
        room.check_stale(now)
        frame = room.local_frame(room.delta)
        if not self.room_up(room.name):
            return
        if frame is not None:
            self.batch.commands.extend(self.frame_commands(room, frame))
        nv = len(room.viewers)
        if nv != self.viewers_sent.get(room.name, 0):
            self.batch.commands.extend(self.viewer_commands(room.name, nv))
        if room.viewers and room.name not in self.links:
            self.spawn(self.link(room))

    def released(self, room: Room) -> None:
        """``room`` has no local connection left and is forgotten: its last changes go out."""
        self.before_tick(room, time.monotonic())
        if self.room_up(room.name) and self.viewers_sent.get(room.name, 0):
            self.batch.commands.extend(self.viewer_commands(room.name, 0))
        self.batch.disown.add(room.name)

    def after_ticks(self) -> None:
        """Send this tick's commands (the seats' among them); drop links of rooms with no
        viewers."""
        self.take_seat_effects(self.host.seat_effects())
        self.drop_idle_links()
        if not self.batch:
            return
        batch, self.batch = self.batch, Batch()
        if self.queue.qsize() >= K.MAX_QUEUED_BATCHES:
            for node in {self.shards.node_of(K.key_of(c)) for c in batch.commands}:
                self.mark_down(node, RedisTimeoutError("Redis is not keeping up"))
            return
        self.queue.put_nowait(batch)

    def frame_commands(self, room: Room, frame: Frame) -> list[Command]:
        cmds = self.points_commands(room, frame)
        if frame.leaves:
            cmds.extend(self.leave_commands(room.name, list(frame.leaves), publish=False))
        cmds.append(self.publish(room.name, self._idb + frame.serialize()))
        return cmds

    def points_commands(self, room: Room, frame: Frame) -> list[Command]:
        """The points (and stale marks) of ``frame`` into the room's state hash: the FRAME's
        own records, split into fields by Redis (no Python loop per point here)."""
        stale = b"".join(p.record for p in map(room.participants.get, frame.stale)
                         if p is not None and p.record is not None)
        if not frame.points and not stale:
            return []
        return [("EVAL", K.POINTS_LUA, 1, K.points_key(room.name), frame.points, stale,
                 2 + room.dims)]

    def leave_commands(self, room: str, pids: list[int], publish: bool = True) -> list[Command]:
        ids = [b"%d" % pid for pid in pids]     # only seats still this hub's (not resumed)
        cmds: list[Command] = [("EVAL", K.LEAVE_LUA, 2, K.names_key(room), K.points_key(room),
                                self._idb, *ids)]
        if publish:
            leave = Frame(0, 0, b"", (), tuple(sorted(pids)), (), 0).serialize()
            cmds.append(self.publish(room, self._idb + leave))
        cmds.append(forget_if_empty(room))
        return cmds

    def viewer_commands(self, room: str, count: int) -> list[Command]:
        self.viewers_sent[room] = count
        if count:
            self.batch.own.add(room)
            return [("HSET", K.viewers_key(room), self.id, count)]
        self.viewers_sent.pop(room, None)
        return [("HDEL", K.viewers_key(room), self.id), forget_if_empty(room)]

    def publish(self, room: str, data: bytes) -> Command:
        self.stats.published += 1
        self.host.metrics.redis_messages_out.inc()
        return ("SPUBLISH" if self.sharded else "PUBLISH", K.channel(room), data)

    # -- the writer ------------------------------------------------------------------------------

    async def _writer(self) -> None:
        """Every batch queued by now goes as one (``merged``): a hub whose event loop is busy
        (a class joining at once) gets few turns for its writer, and a batch a turn would fall
        behind the ticks that queue one each, until the queue looked like Redis not keeping up."""
        while True:
            batches = [await self.queue.get()]
            while not self.queue.empty() and len(batches) < K.MAX_QUEUED_BATCHES:
                batches.append(self.queue.get_nowait())
            self.stats.rounds += 1
            try:
                await self.execute(merged(batches))
            finally:
                for batch in batches:
                    if batch.done is not None and not batch.done.done():
                        if batch.own <= self.owned:
                            batch.done.set_result(None)
                        else:   # the admission waiting for it is refused (FULL, try again)
                            batch.done.set_exception(
                                RedisConnectionError("own set unavailable"))

    async def execute(self, batch: Batch) -> None:
        """Own-set additions, then the commands (one pipeline per node), then removals; a node
        that fails is marked down, and its commands are dropped (its resync rewrites them)."""
        hub_node = self.hub_node
        add = sorted(r for r in batch.own if r not in self.owned)
        if add and hub_node not in self.down:
            await self.send([("SADD", K.own_key(self.id), *add)])
            if hub_node not in self.down:
                self.owned.update(add)
        # Nothing of this hub goes into a room that its own set could not list.
        unlisted = set(add) - self.owned
        await self.send([c for c in batch.commands
                         if self.shards.node_of(K.key_of(c)) not in self.down
                         and K.room_of_key(K.key_of(c)) not in unlisted])
        # A room is taken out only if it is still gone now, here in the writer's order: an
        # admission since would have made it again (and queued its own addition after this).
        gone = sorted(r for r in batch.disown if r in self.owned and r not in self.host.rooms
                      and r not in self.viewers_sent and self.room_up(r))
        if gone and hub_node not in self.down:
            self.owned.difference_update(gone)
            await self.send([("SREM", K.own_key(self.id), *gone)])

    async def send(self, cmds: list[Command]) -> dict[str, list[Any] | BaseException]:
        """``cmds`` to Redis; count them, mark the nodes that failed down, log refusals."""
        if not cmds:
            return {}
        out = await self.shards.run(cmds)
        for node, res in out.items():
            if isinstance(res, OUTAGE_ERRORS):
                self.mark_down(node, res)
            elif isinstance(res, BaseException):
                log.error("redis refused a command on %s: %s", node, res)
        self.stats.commands += len(cmds)
        self.stats.bytes_out += sum(len(a) if isinstance(a, bytes | str) else 8
                                    for cmd in cmds for a in cmd)
        return out

    async def _drain(self) -> None:
        self.after_ticks()
        while not self.queue.empty():
            await self.execute(self.queue.get_nowait())


def merged(batches: list[Batch]) -> Batch:
    """Batches as one, in order: their commands one after another, every room to own added
    before them and every room to disown taken out after (as for one batch: a removal is
    decided when it is sent, and skips a room admitted again meanwhile)."""
    if len(batches) == 1:
        return batches[0]
    out = Batch()
    for b in batches:
        out.commands.extend(b.commands)
        out.own |= b.own
        out.disown |= b.disown
    return out


def forget_if_empty(room: str) -> Command:
    return ("EVAL", K.FORGET_EMPTY_LUA, 4, *K.room_keys(room))
