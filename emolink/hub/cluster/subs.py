"""The rooms a hub shows to viewers: subscribed on their shard, loaded once, fed by messages.

One ``PubSub`` per hub: redis-py's ``PubSub`` on a single server, its ``ClusterPubSub`` on a
cluster (one connection per node that holds a subscribed room, SSUBSCRIBE on the room's shard).
It is closed (``aclose``, which gives its connections back) whenever it is replaced: after any
outage the hub makes a new one and loads every room it shows again.
"""

from __future__ import annotations

import asyncio
import logging

import msgpack
from redis.asyncio.client import PubSub
from redis.asyncio.cluster import ClusterPubSub

from ...errors import WireError
from ...protocol import Frame, check_name, parse_hub
from ..room import Room
from . import keys as K
from .connect import OUTAGE_ERRORS
from .state import BackplaneState, Link

log = logging.getLogger("emolink.hub.cluster")

# A read waits at most this long. A cluster hub reads from two nodes or more (its rooms' and its
# own moved channel's), and redis-py splits a read's wait between them: a long wait on an idle
# node held the room's messages back in bursts (coalesced: 24% of the updates of a busy room
# crossing hubs reached viewers, at 1 s).
READ_TIMEOUT_S = 0.05


class Subscriptions(BackplaneState):
    """Links, the pub/sub reader, and the room-wide counts (mixed into the backplane)."""

    async def link(self, room: Room) -> None:
        """Subscribe to ``room`` and load its state, so a viewer's snapshot has everyone."""
        link = self.links.get(room.name)
        if link is None or link.room is not room:
            link = self.links[room.name] = Link(room)
            if self.room_up(room.name):
                self.spawn(self.load(link))
            else:
                link.buffer = None
                link.ready.set()
        try:
            await asyncio.wait_for(link.ready.wait(), K.LOAD_TIMEOUT_S)
        except TimeoutError:
            log.warning("room=%r: its cluster state did not load in time", room.name)

    def drop_idle_links(self) -> None:
        for name, link in list(self.links.items()):
            room = self.host.rooms.get(name)
            if room is not link.room or not link.room.viewers:
                del self.links[name]
                link.room.drop_remote()
                if self.room_up(name):
                    self.spawn(self._unsubscribe(name))

    async def load(self, link: Link, full: bool = False) -> None:
        room = link.room
        node = self.node_of_room(room.name)
        try:
            await self._subscribe(room.name)
            async with self.gate:
                pipe = self.redis.pipeline(transaction=False)
                pipe.hgetall(K.names_key(room.name))
                pipe.hgetall(K.points_key(room.name))
                names, points = await pipe.execute()
            self.stats.commands += 2
            self._apply_state(room, names, points)
            if full:
                room.delta.full = True
        except OUTAGE_ERRORS as exc:
            self.mark_down(node, exc)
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
            if hub == self.id:
                continue
            try:            # another hub's (an older version's, in a rolling upgrade) rules
                present[int(k)] = (check_name(name), hub)
            except WireError:   # a name this hub refuses would fail every FRAME of the room
                log.warning("room=%r: hub %s holds a name this hub refuses; left out",
                            room.name, hub)
        room.remote_leave([pid for pid in room.remote_ids() if pid not in present])
        for pid, (name, hub) in present.items():
            room.hand_over(pid, name, hub)      # a seat resumed on another hub meanwhile
            room.remote_join(pid, name, hub)
        records, stale = [], []
        for k, v in points.items():
            pid = int(k)
            if pid in present and len(v) == room.dims + 1:
                records.append(pid.to_bytes(2, "big") + v[:-1])
                if v[-1]:
                    stale.append(pid)
        room.remote_points(b"".join(records), tuple(stale))
        room.remote_stale(tuple(stale))

    async def _subscribe(self, room: str) -> None:
        await self._subscribe_to(K.channel(room))

    async def subscribe_moved(self) -> None:
        """This hub's own ``moved`` channel: another hub took a seat of ours with its secret.
        Subscribed whenever the hub is up, whether or not it shows any room."""
        try:
            await self._subscribe_to(K.moved_channel(self.id))
        except OUTAGE_ERRORS as exc:
            self.mark_down(self.hub_node, exc)

    async def _subscribe_to(self, chan: str) -> None:
        # One at a time: a PubSub connects at its first command, and two first commands at
        # once would each connect (the subscription on the one it forgets would be lost).
        async with self._subscribing:
            ps = self.pubsub
            if ps is None:
                ps = self.pubsub = self.redis.pubsub()
            if self.sharded:
                await ps.ssubscribe(chan)
            else:
                await ps.subscribe(chan)
            if self._reader is None or self._reader.done():
                self._reader = self.spawn(self._read(ps))

    async def _unsubscribe(self, room: str) -> None:
        ps = self.pubsub
        if ps is None:
            return
        try:
            if self.sharded:
                await ps.sunsubscribe(K.channel(room))
            else:
                await ps.unsubscribe(K.channel(room))
        except OUTAGE_ERRORS as exc:
            self.mark_down(self.node_of_room(room), exc)

    async def close_pubsub(self) -> None:
        """Close the current PubSub, if any (its connections go back to their pools)."""
        ps, self.pubsub = self.pubsub, None
        if self._reader is not None and self._reader is not asyncio.current_task():
            self._reader.cancel()
            await asyncio.gather(self._reader, return_exceptions=True)
        self._reader = None
        if ps is not None:
            try:
                await ps.aclose()
            except OUTAGE_ERRORS as exc:
                log.debug("closing a lost pubsub: %s", exc)

    async def _read(self, ps: PubSub) -> None:
        sharded_cluster = isinstance(ps, ClusterPubSub) and self.sharded
        try:
            while ps is self.pubsub:
                if not ps.subscribed:
                    await asyncio.sleep(0.05)
                    continue
                if sharded_cluster:
                    assert isinstance(ps, ClusterPubSub)
                    msg = await ps.get_sharded_message(timeout=READ_TIMEOUT_S)
                else:
                    msg = await ps.get_message(timeout=READ_TIMEOUT_S)
                if msg is None:
                    continue
                kind = K.text(msg["type"])
                if kind in ("message", "smessage"):
                    self._on_message(msg["channel"], msg["data"])
                elif kind in ("sunsubscribe", "unsubscribe"):
                    if K.text(msg["channel"]) == K.moved_channel(self.id):
                        self.spawn(self.subscribe_moved())    # its slot moved: follow it
                    else:
                        self._unsubscribed(K.room_of_channel(msg["channel"]))
        except OUTAGE_ERRORS as exc:
            # Every node it reads from failed (a cluster's pubsub shields one node's loss).
            for node in {self.node_of_room(name) for name in self.links} or {self.hub_node}:
                self.mark_down(node, exc)

    def _unsubscribed(self, room: str) -> None:
        """The server dropped our subscription to a room we still show: its slot moved to
        another node (a cluster unsubscribes a moved slot's shard channels). Subscribe again,
        on the new owner, and reload it: messages may have gone by meanwhile."""
        link = self.links.get(room)
        if link is None or link.buffer is not None:
            return                       # we left it ourselves, or it is loading already
        log.info("room=%r: its shard channel moved; subscribing again", room)
        self.spawn(self._relink(link))

    async def _relink(self, link: Link) -> None:
        try:
            # Any command on the room's slot follows MOVED, so the slot map is current.
            await self.redis.exists(K.names_key(link.room.name))
        except OUTAGE_ERRORS as exc:
            self.mark_down(self.node_of_room(link.room.name), exc)
            return
        if self.links.get(link.room.name) is link:
            link.buffer = []
            await self.load(link, full=True)

    def _on_message(self, chan: bytes, data: bytes) -> None:
        self.host.metrics.redis_messages_in.inc()
        if data[:K.HUB_ID_BYTES] == self._idb:
            return
        if K.text(chan) == K.moved_channel(self.id):
            self.on_moved(data)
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
            room.hand_over(pid, name, hub)      # a seat resumed there: no leave, no join
            if not room.remote_join(pid, name, hub):    # resumed there off a lingering seat?
                self.spawn(self.check_owner(room.name, pid))
        room.remote_points(frame.points, frame.stale)
        room.remote_stale(frame.stale)
        room.remote_leave([pid for pid in frame.leaves if pid in room.remote_ids(hub)])

    async def _counts(self) -> None:
        """Room-wide watcher and participant counts, for FRAMEs and STATUS."""
        while True:
            await asyncio.sleep(K.COUNTS_POLL_S)
            rooms = [r for r in self.host.rooms.values() if self.room_up(r.name)]
            if not rooms:
                continue
            cmds = [c for r in rooms for c in (("HGETALL", K.viewers_key(r.name)),
                                               ("HLEN", K.names_key(r.name)))]
            out = await self.send(cmds)
            replies: dict[str, list[object]] = {n: list(v) for n, v in out.items()
                                                if not isinstance(v, BaseException)}
            for room in rooms:
                got = replies.get(self.node_of_room(room.name))
                if got is None or len(got) < 2:
                    continue
                viewers, n = got.pop(0), got.pop(0)
                assert isinstance(viewers, dict) and isinstance(n, int)
                room.remote_viewers = sum(int(v) for h, v in viewers.items()
                                          if K.text(h) != self.id)
                linked = room.name in self.links
                room.unseen_participants = 0 if linked else max(0, n - len(room.participants))
