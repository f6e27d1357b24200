"""One connection's life on the hub: HELLO, joined, closed (``protocol.TRANSITIONS``).

Everything here runs synchronously on the event loop, called by ``HubConnection`` for each
message in arrival order. The room slot is taken and recorded in one step (``_join``), and every
way out (``close``, ``lost``, an exception anywhere) goes through ``_leave``, which is idempotent:
no path leaves a ghost participant behind.
"""

from __future__ import annotations

import asyncio
import logging
import time
from typing import TYPE_CHECKING

from ..errors import AuthError, ProtocolError, WireError
from ..protocol import (
    CloseCode,
    ConnState,
    ErrorCode,
    ErrorMsg,
    Hello,
    Kick,
    Point,
    next_state,
    parse_client,
)
from .auth import ROLE_HOST, Claims
from .cluster.join import cluster_join
from .config import MAX_BAD_MESSAGES, MAX_EARLY_EVENTS
from .limits import TokenBucket
from .logs import fields

if TYPE_CHECKING:
    from .connection import HubConnection
    from .room import Room
    from .server import Hub

log = logging.getLogger("emolink.hub")

ABNORMAL_CLOSE = 1006   # RFC 6455: never sent; a connection lost without a close frame


def refusal_close_code(exc: WireError) -> int:
    """The close code after a refused first message (protocol.md, "Closing")."""
    if exc.code == ErrorCode.FULL:
        return CloseCode.TRY_AGAIN
    if isinstance(exc, AuthError):
        return CloseCode.POLICY
    return CloseCode.PROTOCOL_ERROR


class Session:
    """A connection's state on the hub; ``run()`` is the handler task's whole body."""

    def __init__(self, hub: Hub, conn: HubConnection) -> None:
        self.hub, self.conn = hub, conn
        self.state = ConnState.CONNECTED
        self.room: Room | None = None
        self.name = ""
        self.pid = 0
        self.token: str | None = None
        self.host = False
        self.bad = 0
        cfg = hub.config
        self.bucket = TokenBucket(cfg.point_rate, cfg.point_burst, limit=cfg.abuse_limit)
        self.done: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        self._timers: list[asyncio.TimerHandle] = []
        self._early: list[bytes] | None = None    # messages held while a cluster admits HELLO
        self._join_task: asyncio.Task[None] | None = None

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        self._timers.append(loop.call_later(self.hub.config.join_deadline, self._deadline))
        try:
            self.conn.attach(self)       # handles messages pipelined before the handshake ended
            await self.done
        finally:
            self.lost()

    # -- called by the connection ----------------------------------------------------------------

    def message(self, data: bytes) -> None:
        try:
            try:
                if self.state is ConnState.CONNECTED:
                    if self._early is not None:
                        self._hold(data)
                    else:
                        self._hello(data)
                elif self.state is ConnState.JOINED:
                    self._joined_message(data)
            except WireError as exc:
                self._refused(exc)
        except Exception:
            log.exception("internal error handling a message (%s)", self.who)
            self.close(CloseCode.INTERNAL, "internal error",
                       ErrorMsg(ErrorCode.INTERNAL, "internal error"))

    def invalid(self, why: str) -> None:
        self._refused(ProtocolError(why, ErrorCode.MALFORMED))

    def flooded(self, why: str) -> None:
        self.hub.stats.errors[ErrorCode.RATE] += 1
        self.close(CloseCode.POLICY, why, ErrorMsg(ErrorCode.RATE, why))

    def lost(self) -> None:
        """The connection is gone (or the handler ended): release everything."""
        if self.state is not ConnState.CLOSED:      # the peer closed, or the link was lost
            code = self.conn.close_code or ABNORMAL_CLOSE
            # A peer picks its own code: 3000-4999 would make a metric label each; one "0".
            self.hub.stats.closes[(code if code < 3000 else 0, "peer")] += 1
        self.state = ConnState.CLOSED
        self._release()

    # -- the hub's own decisions -----------------------------------------------------------------

    def close(self, code: int, reason: str, last: ErrorMsg | None = None) -> None:
        """Leave the room now; ``last`` and the close frame are the connection's last words."""
        if self.state is not ConnState.CLOSED:
            self.hub.stats.closes[(code, reason)] += 1
        self.state = ConnState.CLOSED
        self._release()
        self.conn.condemn(code, reason, last.serialize() if last is not None else None)

    def abort(self) -> None:
        """Drop the connection and whatever is queued for it (a stuck viewer)."""
        if self.state is not ConnState.CLOSED:
            self.hub.stats.closes[(ABNORMAL_CLOSE, "dropped")] += 1
        self.state = ConnState.CLOSED
        self._release()
        self.conn.abort()

    @property
    def joined(self) -> bool:
        return self.state is ConnState.JOINED

    @property
    def who(self) -> str:
        room = self.room.name if self.room is not None else "-"
        name = f" name={self.name!r}" if self.hub.config.log_names else ""
        return f"room={room!r} id={self.pid}{name}"

    # -- internals -------------------------------------------------------------------------------

    def _hello(self, data: bytes) -> None:
        msg = parse_client(data)
        next_state(self.state, msg)
        assert isinstance(msg, Hello)
        hello, claims = self.hub.authorise(self.conn, msg)
        if self.hub.cluster is not None:
            self._early = []
            self._join_task = asyncio.get_running_loop().create_task(
                cluster_join(self, hello, claims))
            return
        self._join(hello, claims)

    def _hold(self, data: bytes) -> None:
        assert self._early is not None
        self._early.append(data)
        if len(self._early) > MAX_EARLY_EVENTS:
            self.flooded("too many messages before WELCOME")

    def _join(self, hello: Hello, claims: Claims | None, pid: int | None = None) -> None:
        room = self.hub.room_for(hello.room)
        try:
            greeting = room.join(self.conn, hello, time.monotonic(), pid)
        except WireError:
            self.hub.release_room(room)
            raise
        # The slot is taken: from here every way out goes through _leave.
        self.room, self.state, self.name = room, ConnState.JOINED, hello.name
        participant = room.by_key.get(self.conn)
        self.pid = participant.pid if participant is not None else 0
        self.host = claims is None or bool(claims.roles & ROLE_HOST)  # open hubs trust all
        if claims is not None:
            self.token = claims.token
            self.hub.claim_token(self)
            delay = max(0.0, claims.expires - time.time())
            self._timers.append(asyncio.get_running_loop().call_later(delay, self._expired))
        log.info("join %s roles=%d", self.who, hello.roles,
                 extra=fields("join", room.name, self.pid, name=self._logged_name))
        for frame in greeting:
            self.conn.write_message(frame)

    def _joined_message(self, data: bytes) -> None:
        room = self.room
        assert room is not None
        m = parse_client(data, room.dims)
        next_state(self.state, m)
        if isinstance(m, Point):
            now = time.monotonic()
            if not self.bucket.take(now) and self.bucket.abusive:
                self.flooded("too many points")
                return
            changed = room.point(self.conn, m.q, now)
            self.hub.stats.points_in += 1
            if changed and self.hub.config.forward_each:
                self.hub.forward(room)
        elif isinstance(m, Kick):
            if not self.host:
                raise AuthError("only a host may remove participants", ErrorCode.AUTH)
            self.hub.kick(room, m.participant_id)

    def _refused(self, exc: WireError) -> None:
        """A refused message: the first message refused closes; later ones are counted, and
        the one over ``MAX_BAD_MESSAGES`` closes with RATE. Nothing is answered after that."""
        if self.state is ConnState.CLOSED:
            return
        self.hub.stats.errors[exc.code] += 1
        error = ErrorMsg(exc.code, str(exc))
        if self.state is ConnState.CONNECTED:
            self.close(refusal_close_code(exc), "refused", error)
            return
        self.bad += 1
        if self.bad > MAX_BAD_MESSAGES:
            self.close(CloseCode.POLICY, "too many invalid messages",
                       ErrorMsg(ErrorCode.RATE, "too many invalid messages"))
        else:
            self.conn.write_message(error.serialize())

    def _deadline(self) -> None:
        if self.state is ConnState.CONNECTED:
            self.close(CloseCode.POLICY, "no HELLO before the join deadline")

    def _expired(self) -> None:
        if self.state is ConnState.JOINED:
            self.close(CloseCode.POLICY, "token expired",
                       ErrorMsg(ErrorCode.AUTH, "token expired"))

    def _release(self) -> None:
        for timer in self._timers:
            timer.cancel()
        self._timers.clear()
        if not self.done.done():
            self.done.set_result(None)
        room, self.room = self.room, None
        if room is None:
            return
        room.leave(self.conn)
        self.hub.release_room(room)
        self.hub.release_token(self)
        name = f" name={self.name!r}" if self.hub.config.log_names else ""
        log.info("leave room=%r id=%d%s", room.name, self.pid, name,
                 extra=fields("leave", room.name, self.pid, name=self._logged_name))

    @property
    def _logged_name(self) -> str | None:
        """The participant's name for the log, at join and leave only (``--log-names off``)."""
        return self.name if self.hub.config.log_names else None
