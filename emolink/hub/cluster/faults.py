"""A hub's cluster faults: a Redis node lost and back, the heartbeat, reaping hubs that died.

Each node is a fault domain (the one server, or each primary of a Redis Cluster). An error
from a node marks it down (logged once): rooms whose slot it serves are served locally only
(new senders refused FULL, so clients retry), rooms on the other nodes go on, and /healthz says
which node is lost and how many rooms it holds. The hub reconnects with jittered exponential
backoff; when the node answers again (or the heartbeat sees it restarted: a new ``run_id``),
the hub rewrites its own part of every room on it, publishes those as FULL frames, and makes a
new PubSub and reloads every room it shows to viewers, whose next frame is FULL.

A hub that dies is reaped by the others once its heartbeat key expires (``heartbeat_ttl``): the
first to claim it removes its participants and viewer counts from every room in its own set.
"""

from __future__ import annotations

import asyncio
import logging
import random
import time
from collections.abc import Iterable

import msgpack
from redis.asyncio.cluster import RedisCluster

from ...protocol import FLAG_FULL, Frame
from ..options import ConfigError
from ..room import Participant, Room
from . import keys as K
from .connect import OUTAGE_ERRORS, SINGLE, Command
from .resume import seat_command
from .state import BackplaneState, Batch

log = logging.getLogger("emolink.hub.cluster")


class Faults(BackplaneState):
    """Outage, recovery, heartbeat and reaper of one hub's backplane (mixed into it)."""

    def mark_down(self, node: str, exc: BaseException) -> None:
        if node not in self.down:
            self.down[node] = time.monotonic()
            self.stats.outages += 1
            log.warning("%s unavailable (%s): its rooms are served on this hub only; "
                        "reconnecting", _label(node), f"{type(exc).__name__}: {exc}")
        self._say_health()
        if node not in self._recovering:
            self._recovering.add(node)
            self.spawn(self._recover(node))

    def _say_health(self) -> None:
        if not self.down:
            self.host.health_problem = None
            return
        nodes = sorted(self.down)
        rooms = sum(1 for r in self.host.rooms if self.node_of_room(r) in self.down)
        what = ("lost its Redis backplane" if nodes == [SINGLE]
                else f"lost Redis node {', '.join(nodes)}")
        plural = "" if rooms == 1 else "s"
        self.host.health_problem = (f"{what} ({rooms} room{plural} served on this hub only); "
                                    "reconnecting")   # /healthz: 503 with this

    async def connect(self) -> None:
        """First contact: learn the servers, then resync every node (in the background for
        the ones not answering yet)."""
        try:
            await self._learn_nodes()
        except OUTAGE_ERRORS as exc:
            for node in list(self.down):
                self.mark_down(node, exc)
            return
        for node in list(self.down):
            try:
                await self.resync(node)
            except OUTAGE_ERRORS as exc:
                self.mark_down(node, exc)

    async def _learn_nodes(self) -> None:
        """Ask a cluster for its nodes (a single server has one); each is down until resynced.
        Raises OUTAGE_ERRORS when no seed answers."""
        if isinstance(self.redis, RedisCluster):
            await self.redis.initialize()
        now = time.monotonic()
        self.down = {n: self.down.get(n, now) for n in self.shards.nodes()}

    async def _recover(self, node: str) -> None:
        delay = K.RECONNECT_MIN_S
        try:
            while True:
                await asyncio.sleep(delay * random.uniform(0.5, 1.5))
                try:
                    if node not in self.shards.nodes():
                        # Never reached, or its slots moved away for good: rewrite everything.
                        await self._learn_nodes()
                        self.down.pop(node, None)
                        for other in list(self.down):
                            await self.resync(other)
                    else:
                        await self.resync(node)
                    break
                except OUTAGE_ERRORS:
                    delay = min(delay * 2, K.RECONNECT_MAX_S)
                except ConfigError as exc:      # it came back as something else: say so
                    log.error("%s", exc)
                    delay = K.RECONNECT_MAX_S
        finally:
            self._recovering.discard(node)
        self.host.metrics.redis_reconnects.inc()
        log.warning("%s is back: resynchronised its rooms", _label(node))

    async def resync(self, node: str) -> None:
        """Write this hub's whole part of every room on ``node``, then reload what viewers
        see. Raises OUTAGE_ERRORS if ``node`` does not answer."""
        info = await self.shards.server_info(node)
        if node == SINGLE and info.get("redis_mode") == "cluster":
            raise ConfigError("redis: that server is a Redis Cluster node; give its nodes "
                              "as redis+cluster://HOST:PORT[,HOST:PORT...]")
        self.sharded = int(str(info["redis_version"]).split(".")[0]) >= K.SHARDED_PUBSUB_VERSION
        run_id = str(info.get("run_id", ""))
        hub_keys = node == self.hub_node
        register: list[Command] = []
        if hub_keys:
            register.append(("SET", K.heartbeat_key(self.id), 1, "PX",
                             int(self.host.config.heartbeat_ttl * 1000)))
        if node == self.shards.node_of(K.HUBS):
            register.append(("SADD", K.HUBS, self.id))
        for res in (await self.shards.run(register)).values():
            if isinstance(res, BaseException):
                raise res
        if hub_keys:
            owned = {K.text(m) for m in await self.redis.smembers(K.own_key(self.id))}
            self.owned = owned | self.owned
        rooms = [r for r in self.host.rooms.values() if self.node_of_room(r.name) == node]
        gone = [r for r in self.owned if r not in self.host.rooms
                and self.node_of_room(r) == node]
        # What of ours is on the node now, to take out whatever left during the outage.
        pipe = self.redis.pipeline(transaction=False)
        for name in [r.name for r in rooms] + gone:
            pipe.hgetall(K.names_key(name))
        names = await pipe.execute()
        # From here to marking the node up nothing is awaited, so no change falls in between.
        batch = Batch()
        if hub_keys:                # the own set may be empty now: list every room again
            batch.own |= set(self.host.rooms) | self.owned
            self.owned = set()
        for room, held in zip(rooms, names[:len(rooms)], strict=True):
            self._let_moved_go(room, held)      # resumed elsewhere meanwhile: not ours now
        # Seats held here for a lost connection are still ours: they stay, written back.
        mine = [self._stale_ids(held, room.local.values()) for room, held in
                zip(rooms, names[:len(rooms)], strict=True)]
        for room, stale in zip(rooms, mine, strict=True):
            if stale:
                batch.commands += self.leave_commands(room.name, stale)
            batch.commands += self._rewrite(room)
        batch.commands += self._rewrite_seats({r.name for r in rooms})
        for name, held in zip(gone, names[len(rooms):], strict=True):
            stale = self._stale_ids(held, ())
            if stale:
                batch.commands += self.leave_commands(name, stale)
            batch.commands += self.viewer_commands(name, 0)
            batch.disown.add(name)
        self.down.pop(node, None)
        self.run_ids[node] = run_id
        self.queue.put_nowait(batch)
        self._say_health()
        await self._reload_links()

    def _let_moved_go(self, room: Room, held: dict[bytes, bytes]) -> None:
        """Seats of ours that the names hash gives to another hub: their secrets were taken
        there (a notice we missed), so they are let go before our part is rewritten."""
        for k, v in held.items():
            name, hub = msgpack.unpackb(v)
            if hub != self.id and int(k) in room.local:
                self.let_go(room.name, int(k), name, hub)

    def _stale_ids(self, held: dict[bytes, bytes], local: Iterable[Participant]) -> list[int]:
        """Ids this hub holds in a room's names hash that are not connected here any more."""
        here = {p.pid for p in local}
        return [int(k) for k, v in held.items()
                if msgpack.unpackb(v)[1] == self.id and int(k) not in here]

    def _rewrite_seats(self, rooms: set[str]) -> list[Command]:
        """The resume keys of this hub's seats in ``rooms`` (a node that restarted empty lost
        them): a live seat's for its long expiry, a held one's for what is left of its grace."""
        now = time.monotonic()
        cmds: list[Command] = []
        for digest, seat in self.host.resume_seats.items():
            if seat.room not in rooms or (seat.until is not None and seat.until <= now):
                continue
            ttl = K.LIVE_SEAT_TTL_S if seat.until is None else seat.until - now
            cmds.append(seat_command(self.id, digest, seat, ttl))
        return cmds

    def _rewrite(self, room: Room) -> list[Command]:
        """This hub's whole part of ``room``: names (held seats too), points, counter, viewers,
        a FULL frame."""
        cmds: list[Command] = []
        ps = list(room.local.values())
        if ps:
            cmds.append(("HSET", K.names_key(room.name),
                         *(x for p in ps for x in (b"%d" % p.pid,
                                                   msgpack.packb([p.name, self.id])))))
            cmds.append(("EVAL", K.RAISE_NEXT_LUA, 1, K.next_key(room.name),
                         max(p.pid for p in ps)))
        snapshot = room.local_snapshot()
        cmds.append(self.publish(room.name, self._idb + snapshot.serialize()))
        cmds += self.points_commands(room, snapshot)
        self.viewers_sent.pop(room.name, None)
        if room.viewers:
            cmds += self.viewer_commands(room.name, len(room.viewers))
        return cmds

    async def _reload_links(self) -> None:
        """A new PubSub (the old one closed), this hub's ``moved`` channel subscribed, and
        every shown room loaded again, FULL."""
        await self.close_pubsub()
        if self.hub_node not in self.down:
            await self.subscribe_moved()
        for link in list(self.links.values()):
            if self.room_up(link.room.name):
                link.buffer = []
                link.ready = asyncio.Event()
                self.spawn(self.load(link, full=True))

    async def _heartbeat(self) -> None:
        while True:
            await asyncio.sleep(self.host.config.heartbeat_ttl / K.HEARTBEAT_PER_TTL)
            node = self.hub_node
            if node not in self.down:
                try:
                    ok = await self.redis.set(K.heartbeat_key(self.id), 1, xx=True,
                                              px=int(self.host.config.heartbeat_ttl * 1000))
                    self.stats.commands += 1
                    if not ok:
                        log.warning("this hub's heartbeat had expired: resynchronising")
                        await self.resync(node)
                except OUTAGE_ERRORS as exc:
                    self.mark_down(node, exc)
            await self._check_restarts()

    async def _check_restarts(self) -> None:
        """A node that restarted between two commands lost our state without an error: its
        ``run_id`` says so."""
        for node in self.shards.nodes():
            if node in self.down:
                continue
            try:
                run_id = str((await self.shards.server_info(node)).get("run_id", ""))
            except OUTAGE_ERRORS as exc:
                self.mark_down(node, exc)
                continue
            if self.run_ids.get(node, run_id) != run_id:
                self.mark_down(node, ConnectionError("it restarted"))
            self.run_ids.setdefault(node, run_id)

    async def _reaper(self) -> None:
        while True:
            await asyncio.sleep(self.host.config.reap_interval)
            if self.shards.node_of(K.HUBS) in self.down:
                continue
            try:
                await self._reap()
            except OUTAGE_ERRORS as exc:
                self.mark_down(self.shards.node_of(K.HUBS), exc)

    async def _reap(self) -> None:
        others = [K.text(h) for h in await self.redis.smembers(K.HUBS)]
        others = [h for h in others if h != self.id]
        if not others:
            return
        out = await self.send([("EXISTS", K.heartbeat_key(h)) for h in others])
        alive: dict[str, bool] = {}
        for h in others:        # replies per node, in order; a node that failed: unknown
            res = out.get(self.shards.node_of(K.heartbeat_key(h)))
            alive[h] = not isinstance(res, list) or bool(res.pop(0))
        for h in others:
            if alive[h] or not await self.redis.set(f"emolink:reap:{h}", self.id, nx=True,
                                                    px=int(K.REAP_LOCK_S * 1000)):
                continue
            n = await self.remove_hub(h)
            if n < 0:           # a node did not answer: another hub (or we) will try again
                await self.redis.delete(f"emolink:reap:{h}")
                continue
            log.warning("hub %s stopped answering: its %d participants left their rooms", h, n)

    async def remove_hub(self, hub: str) -> int:
        """Every participant and viewer count of ``hub`` out of every room in its own set,
        FULL-and-empty frames published for it; then its own keys. How many participants left,
        or -1 if a node did not answer (nothing of the hub's own keys is removed then)."""
        rooms = sorted(K.text(m) for m in await self.redis.smembers(K.own_key(hub)))
        empty = Frame(0, FLAG_FULL, b"", (), (), (), 0).serialize()
        cmds: list[Command] = []
        for name in rooms:
            cmds.append(("EVAL", K.DROP_HUB_LUA, 4, *K.room_keys(name), hub))
            cmds.append(self.publish(name, hub.encode() + empty))
        out = await self.send(cmds)
        if any(isinstance(v, BaseException) for v in out.values()):
            return -1
        await self.send([("DEL", K.own_key(hub)), ("SREM", K.HUBS, hub),
                         ("DEL", K.heartbeat_key(hub))])
        return sum(int(v) for res in out.values() if isinstance(res, list)
                   for v in res[0::2])


def _label(node: str) -> str:
    return "redis" if node == SINGLE else f"redis node {node}"
