"""Resume on any hub of a room: seats in Redis, taken once (mixed into the backplane).

A hub that gives a sender a secret writes ``emolink:{R}:resume:<sha256>`` at once (the room's
slot; the secret's hash, never the secret), expiring after ``LIVE_SEAT_TTL_S``; it writes it
again with an expiry of the grace when it holds the lost sender's seat, and deletes it when the
secret is spent (a leave, a resume on this hub). A hub given the secret in a HELLO takes the
seat with ``CLAIM_LUA`` (one script, O(1) whatever the secret): the key goes, the participant's
names entry moves to the taking hub, and that hub publishes the id as its own in the room and
tells the old holder on its ``moved`` channel (which every hub subscribes to, whether or not it
shows the room). The old holder checks the names entry and lets the seat go (``let_go``):
held, it is handed over; still on a lingering connection, that connection is handed over and
closed with 1000 "resumed on a newer connection", with no leave either way. A holder that
missed the notice (an outage) finds the moved entry at its resync, or hears the room's join.
"""

from __future__ import annotations

import hashlib
import logging
from typing import Any

import msgpack

from ...errors import LimitError
from ...protocol import ROLE_SEND, ErrorCode, Frame, Hello
from ..directory import Resumable, SeatEffect, SeatKept
from ..events import Resumed
from . import keys as K
from .connect import OUTAGE_ERRORS, Command
from .state import BackplaneState

log = logging.getLogger("emolink.hub.cluster")

UNAVAILABLE = "the hub's cluster is unavailable for this room; try again"


def seat_command(hub: str, digest: bytes, seat: Resumable, ttl: float) -> Command:
    """The write of ``seat``'s resume key (the secret hashed ``digest``), held by hub ``hub``
    for ``ttl`` seconds."""
    entry = msgpack.packb([seat.pid, seat.roles, seat.name, hub])
    return ("SET", K.resume_key(seat.room, digest), entry, "PX", max(1, int(ttl * 1000)))


class Resumes(BackplaneState):
    """Resumable seats written to Redis, and secrets presented here taken from it."""

    _claim: Any = None              # the registered CLAIM_LUA script, made at first use

    def take_seat_effects(self, effects: list[SeatEffect]) -> None:
        """The directory's seat effects, as this tick's commands, in order."""
        for e in effects:
            if isinstance(e, SeatKept):
                if e.ttl is None:
                    self.write_seat(e.key, e.seat)
                else:
                    self.hold_seat(e.key, e.seat, e.ttl)
            else:
                self.forget_seat(e.room, e.key)

    def write_seat(self, digest: bytes, seat: Resumable) -> None:
        """A secret hashed ``digest`` was given for ``seat``: any hub of its room may give the
        seat back to it from now on, while its connection is still up here too."""
        self.hold_seat(digest, seat, K.LIVE_SEAT_TTL_S)

    def hold_seat(self, digest: bytes, seat: Resumable, grace: float) -> None:
        """``seat`` is held for ``grace`` s: any hub of its room may give it back to the secret
        hashed ``digest``. Sent with this tick's commands (one pipeline, after this hub's own
        set lists the room): a class joining or lost at once is one write, not hundreds of
        queued ones (a queue that long means Redis is not keeping up)."""
        self.batch.commands.append(seat_command(self.id, digest, seat, grace))

    def forget_seat(self, room: str, digest: bytes) -> None:
        """The secret hashed ``digest`` is spent here: no hub gives its seat back any more."""
        self.batch.commands.append(("DEL", K.resume_key(room, digest)))

    async def claim(self, hello: Hello) -> int:
        """The id of the seat ``hello``'s secret holds in its room (same roles and name), now
        this hub's; 0 for no secret, or one that gets nothing (the HELLO joins afresh).
        LimitError FULL when the room's part of Redis is unreachable (the client tries again)."""
        opts = hello.options
        if opts is None or opts.resume is None or not hello.roles & ROLE_SEND:
            return 0
        room = hello.room
        node = self.node_of_room(room)
        if node in self.down or self.hub_node in self.down:
            raise LimitError(UNAVAILABLE, ErrorCode.FULL)
        if self._claim is None:
            self._claim = self.redis.register_script(K.CLAIM_LUA)
        digest = hashlib.sha256(opts.resume).digest()
        try:
            await self._own(room)
            async with self.gate:
                got = await self._claim(
                    keys=[K.resume_key(room, digest), K.names_key(room)],
                    args=[hello.roles, hello.name, msgpack.packb([hello.name, self.id])])
        except OUTAGE_ERRORS as exc:
            self.mark_down(node, exc)
            raise LimitError(UNAVAILABLE, ErrorCode.FULL) from exc
        self.stats.commands += 1
        if not isinstance(got, list):
            return 0
        pid, holder = int(got[0]), K.text(got[1])
        # Every hub of the room: this id is this hub's now (no leave, no join) ...
        moved = Frame(0, 0, b"", ((pid, hello.name),), (), (), 0).serialize()
        self.batch.commands.append(self.publish(room, self._idb + moved))
        if holder != self.id:   # ... and its old holder, whether or not it shows the room
            self.batch.commands.append(self._tell(holder, room, pid))
        return pid

    def _tell(self, holder: str, room: str, pid: int) -> Command:
        self.stats.published += 1
        self.host.metrics.redis_messages_out.inc()
        note = self._idb + msgpack.packb([room, pid])
        return ("SPUBLISH" if self.sharded else "PUBLISH", K.moved_channel(holder), note)

    def on_moved(self, data: bytes) -> None:
        """Another hub says it took a seat of ours: see for ourselves, then let it go."""
        try:
            room, pid = msgpack.unpackb(data[K.HUB_ID_BYTES:])
            room, pid = str(room), int(pid)
        except (ValueError, TypeError, msgpack.UnpackException):
            log.warning("unreadable seat-moved notice on this hub's channel")
            return
        self.spawn(self.check_owner(room, pid))

    async def check_owner(self, room: str, pid: int) -> None:
        """Whether ``pid``, a seat of ours in ``room``, is another hub's in Redis now (its
        secret was taken there); if so, it is let go. One HGET."""
        r = self.host.rooms.get(room)
        if r is None or pid not in r.local or not self.room_up(room):
            return
        try:
            async with self.gate:
                entry = await self.redis.hget(K.names_key(room), str(pid))
        except OUTAGE_ERRORS as exc:
            self.mark_down(self.node_of_room(room), exc)
            return          # the resync looks again
        self.stats.commands += 1
        if entry is None:
            return          # it left Redis (its hub was reaped): nothing to hand over
        name, hub = msgpack.unpackb(entry)
        if hub != self.id:
            self.let_go(room, pid, name, hub)
        else:
            log.error("room=%r: id %d is local here and another hub said it is its own",
                      room, pid)

    def let_go(self, room: str, pid: int, name: str, hub: str) -> None:
        """Seat ``pid`` of ``room`` was resumed on hub ``hub``: it is that hub's now, with no
        leave, and a lingering connection of it here is closed as on one hub (1000)."""
        r = self.host.rooms.get(room)
        p = r.local.get(pid) if r is not None else None
        if r is None or p is None:
            return
        conn = p.conn
        if r.hand_over(pid, name, hub, live=True):
            log.info("room=%r id=%d: resumed on hub %s", room, pid, hub)
            if conn:
                self.host.notify(conn, Resumed())

    async def _own(self, room: str) -> None:
        raise NotImplementedError
