"""Resume on any hub of a room: held seats in Redis, taken once (mixed into the backplane).

A hub that holds a lost sender's seat writes ``emolink:{R}:resume:<sha256>`` (the room's slot;
the secret's hash, never the secret) with an expiry of the grace. A hub given the secret in a
HELLO takes the seat with ``CLAIM_LUA`` (one script, O(1) whatever the secret): the key goes,
the participant's names entry moves to the taking hub, and that hub publishes the id as its
own. The hub that held it, if it shows the room, hands the participant over without a leave
(``Room.hand_over``); if it does not, its grace ends quietly (``LEAVE_LUA`` leaves the moved
seat alone, and other hubs ignore a leave from a hub that no longer holds the id).
"""

from __future__ import annotations

import hashlib
from typing import Any

import msgpack

from ...errors import LimitError
from ...protocol import ROLE_SEND, ErrorCode, Frame, Hello
from ..directory import Held
from . import keys as K
from .connect import OUTAGE_ERRORS
from .state import BackplaneState, Batch

UNAVAILABLE = "the hub's cluster is unavailable for this room; try again"


class Resumes(BackplaneState):
    """Held seats written to Redis, and secrets presented here taken from it."""

    _claim: Any = None              # the registered CLAIM_LUA script, made at first use

    def hold_seat(self, digest: bytes, seat: Held, grace: float) -> None:
        """``seat`` is held for ``grace`` s: any hub of its room may give it back to the secret
        hashed ``digest``. Sent at once, through the writer (in order, after this hub's own
        set lists the room)."""
        entry = msgpack.packb([seat.pid, seat.roles, seat.name, self.id])
        cmd = ("SET", K.resume_key(seat.room, digest), entry, "PX", max(1, int(grace * 1000)))
        self.queue.put_nowait(Batch(commands=[cmd]))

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
                pid = int(await self._claim(
                    keys=[K.resume_key(room, digest), K.names_key(room)],
                    args=[hello.roles, hello.name, msgpack.packb([hello.name, self.id])]))
        except OUTAGE_ERRORS as exc:
            self.mark_down(node, exc)
            raise LimitError(UNAVAILABLE, ErrorCode.FULL) from exc
        self.stats.commands += 1
        if pid:         # every hub of the room: this id is this hub's now (no leave, no join)
            moved = Frame(0, 0, b"", ((pid, hello.name),), (), (), 0).serialize()
            self.batch.commands.append(self.publish(room, self._idb + moved))
        return pid

    async def _own(self, room: str) -> None:
        raise NotImplementedError
