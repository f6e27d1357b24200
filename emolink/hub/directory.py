"""The hub's rooms and token seats: what sessions join and leave (``session.Directory``).

No I/O but the join and leave log lines. Rooms are made on first join and forgotten when empty;
a token holds one seat on a hub, and a newer connection with it replaces the older one.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import replace

from ..errors import LimitError
from ..model import EmotionModel
from ..protocol import ErrorCode, Hello
from .auth import Claims, admit, verify_token
from .config import HubConfig, HubStats
from .logs import fields
from .room import Room
from .session import Joined

log = logging.getLogger("emolink.hub")


class HubDirectory:
    """Rooms by name and token seats, for every session of one hub."""

    def __init__(self, config: HubConfig, model: EmotionModel, epoch: int, stats: HubStats,
                 on_release: Callable[[Room], None] | None = None) -> None:
        self.config, self.model, self.epoch, self.stats = config, model, epoch, stats
        self.rooms: dict[str, Room] = {}
        self.by_token: dict[str, int] = {}       # token -> the connection holding its seat
        self.clustered = False
        self.on_release = on_release             # a cluster forgets the room's keys

    # -- rooms -----------------------------------------------------------------------------------

    def room_for(self, name: str) -> Room:
        """The room called ``name``, made if new (LimitError FULL over ``max_rooms``)."""
        room = self.rooms.get(name)
        if room is None:
            cfg = self.config
            if len(self.rooms) >= cfg.max_rooms:
                raise LimitError(f"hub holds at most {cfg.max_rooms} rooms", ErrorCode.FULL)
            room = self.rooms[name] = Room(
                name, model_id=self.model.id, model_data=self.model.data, dims=self.model.dims,
                epoch=self.epoch, tick_hz=cfg.tick_hz, stale_after=cfg.stale_after,
                slow_close=cfg.slow_close, max_participants=cfg.max_participants)
        return room

    def release_room(self, room: Room) -> None:
        """Forget ``room`` once nobody is in it."""
        if room.empty and self.rooms.get(room.name) is room:
            if self.on_release is not None:
                self.on_release(room)
            del self.rooms[room.name]

    # -- sessions (session.Directory) ------------------------------------------------------------

    def authorise(self, hello: Hello, url_token: str | None) -> tuple[Hello, Claims | None]:
        """On a private hub, the token decides the room, the name and the roles."""
        if not self.config.secret:
            return hello, None
        claims = verify_token(self.config.secret, hello.token or url_token)
        admit(claims, hello.room, hello.roles)
        return replace(hello, name=claims.name, token=None), claims

    def join(self, conn: int, hello: Hello, claims: Claims | None, now: float,
             pid: int | None) -> Joined:
        room = self.room_for(hello.room)
        try:
            greeting = room.join(conn, hello, now, pid)
        except Exception:
            self.release_room(room)
            raise
        participant = room.by_conn.get(conn)
        joined = Joined(room, participant.pid if participant is not None else 0, greeting,
                        hello.name)
        if claims is not None:
            old = self.by_token.get(claims.token)
            self.by_token[claims.token] = conn
            if old is not None and old != conn:
                joined.replaced = old
                log.info("token reused: replacing connection %d in room=%r", old, room.name,
                         extra=fields("replaced", room.name))
            joined.expires_in = max(0.0, claims.expires - time.time())
        log.info("join %s roles=%d", self._who(joined), hello.roles,
                 extra=fields("join", room.name, joined.pid, name=self._name(joined)))
        return joined

    def leave(self, conn: int, joined: Joined, token: str | None) -> None:
        room = joined.room
        room.leave(conn)
        self.release_room(room)
        if token is not None and self.by_token.get(token) == conn:
            del self.by_token[token]
        log.info("leave %s", self._who(joined),
                 extra=fields("leave", room.name, joined.pid, name=self._name(joined)))

    def target(self, room: Room, pid: int) -> int:
        conn = room.kick(pid)
        log.info("kick room=%r id=%d", room.name, pid, extra=fields("kick", room.name, pid))
        return conn

    def count_error(self, code: int) -> None:
        self.stats.errors[code] += 1

    def count_close(self, code: int, reason: str) -> None:
        self.stats.closes[(code, reason)] += 1

    def count_point(self) -> None:
        self.stats.points_in += 1

    # -- log lines -------------------------------------------------------------------------------

    def _name(self, joined: Joined) -> str | None:
        """The participant's name for the log, at join and leave only (``--log-names off``)."""
        return joined.name if self.config.log_names else None

    def _who(self, joined: Joined) -> str:
        name = f" name={joined.name!r}" if self.config.log_names else ""
        return f"room={joined.room.name!r} id={joined.pid}{name}"
