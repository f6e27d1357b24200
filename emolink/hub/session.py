"""One connection's life on the hub, as a pure state machine (h11's ``_state.py``, websockets'
sans-I/O protocol): ``receive(event, now) -> actions``. No asyncio, no sockets, no clock.

``TABLE`` below is the whole life, one row per (state, event), grouped by state: the handler
and the state the connection is in after it. A handler that closes the connection leaves it in
CLOSING (``_close``: the close frame is out, the shell lingers) or CLOSED (``_abort``, ``_lost``:
the transport is gone) instead; no handler sets any other state. An event the table lacks in a
live state is our bug (logged, INTERNAL); in CLOSING or CLOSED it costs nothing. A handler may
hand back events of its own (the messages held while a cluster admitted the HELLO, or a single
hub's own admission), and they go through the table in turn.

The shell (``shell.py``) turns bytes into events and carries out the actions: write a message,
close (with a lingering close), abort, start a timer, ask the cluster to admit a HELLO, or hand an
event to another connection (a token's older holder, a kicked one). ``point`` is the one way in
besides ``receive``: the POINT fast path, which does what (JOINED, Received) does for a POINT,
without the event and the msgpack parse (``tests/test_session.py`` feeds both the same streams).

The room slot is taken in one step (``Directory.join`` builds every message first and changes
nothing when it fails), and every way out of JOINED goes through ``_leave``: no path leaves a
ghost participant behind. Errors split as h11's do: a ``WireError`` is the peer's (answered with
its code), a ``LocalError`` or any other exception is ours (INTERNAL, logged with the traceback).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from ..errors import AuthError, LocalError, ProtocolError, WireError
from ..protocol import (
    CLASS_ENDED,
    Q_MAX,
    ROLE_VIEW,
    CloseCode,
    ErrorCode,
    ErrorMsg,
    Hello,
    HubNotice,
    Kick,
    MembersAsk,
    Notice,
    Point,
    Subscribe,
    parse_client,
    wire_name,
)
from .auth import ROLE_HOST, Claims
from .events import (
    Abandon,
    Abort,
    Action,
    Admit,
    AdmitFailed,
    Admitted,
    Broken,
    Close,
    Deadline,
    Ended,
    Event,
    Expired,
    Expiring,
    Failure,
    Forward,
    Fragment,
    Kicked,
    Lost,
    MembersAsked,
    Noticed,
    Notify,
    Overflow,
    PeerClose,
    PingIn,
    Pong,
    PongIn,
    Received,
    Refused,
    Replaced,
    Restart,
    Resumed,
    Send,
    SendShared,
    Shutdown,
    Silent,
    StartTimer,
    Stuck,
    Subscribed,
)
from .limits import REQUEST_ABUSE_LIMIT, SessionLimits, TokenBucket
from .room import Room
from .subscriptions import Want

ABNORMAL_CLOSE = 1006   # RFC 6455: never sent; a connection lost without a close frame
MAX_WAITING = 8         # messages a client may send while the cluster admits its HELLO
EXPIRY_WARNING_S = 300.0   # a token expiring mid-class is warned this long before (NOTICE)


class State(enum.Enum):
    CONNECTED = "connected"     # handshake done, no HELLO yet
    ADMITTING = "admitting"     # HELLO accepted here, the cluster is admitting it room-wide
    JOINED = "joined"           # WELCOME sent
    CLOSING = "closing"         # our close frame is out; the shell lingers (TABLE: what counts)
    CLOSED = "closed"           # the transport is gone


@dataclass(slots=True)
class Joined:
    """What ``Directory.join`` took: the room, the id, and the messages to send at once."""

    room: Room
    pid: int | None                    # None: no send role, no seat
    greeting: list[bytes]
    name: str = ""
    snapshot: tuple[bytes, bytes] | None = None   # a viewer's snapshot: shared body, count
    replaced: int | None = None        # the connection that held this token before
    resumed_from: int | None = None    # the connection this participant was on before
    expires_in: float | None = None    # seconds until the token expires
    notices: list[bytes] = field(default_factory=list)   # NOTICEs after the snapshot


class Directory(Protocol):
    """What a session needs of the hub: admission, membership and the counters."""

    clustered: bool

    def authorise(self, hello: Hello, url_token: str | None) -> tuple[Hello, Claims | None]: ...
    def join(self, conn: int, hello: Hello, claims: Claims | None, now: float,
             pid: int | None, resumed: bool = False) -> Joined: ...
    def leave(self, conn: int, joined: Joined, token: str | None, now: float = 0.0,
              hold: bool = False) -> None: ...
    def target(self, room: Room, pid: int, now: float = 0.0) -> tuple[int, str | None]: ...
    def readmit(self, room: Room, name: str, now: float) -> str: ...
    def end(self, room: Room, now: float) -> list[int]: ...
    def count_error(self, code: int) -> None: ...
    def count_close(self, code: int, reason: str) -> None: ...
    def count_point(self) -> None: ...


def expiry_notice(left_s: float) -> bytes:
    """NOTICE "expiring": the token expires in ``left_s`` seconds (said in whole minutes)."""
    minutes = max(1, math.ceil(left_s / 60 - 1e-9))
    return HubNotice("expiring", f"your link expires in {minutes} minute"
                                 f"{'' if minutes == 1 else 's'}").serialize()


def refusal_close_code(exc: WireError) -> int:
    """The close code after a refused first message (protocol.md, "Closing")."""
    if exc.code == ErrorCode.FULL:
        return CloseCode.TRY_AGAIN
    if isinstance(exc, AuthError) or exc.code == ErrorCode.RATE:
        return CloseCode.POLICY
    return CloseCode.PROTOCOL_ERROR


class Session:
    """One connection's state: ``start``, then ``receive`` for each event (and ``point``, the
    POINT fast path)."""

    def __init__(self, conn: int, directory: Directory, limits: SessionLimits,
                 url_token: str | None = None) -> None:
        self.conn, self.directory, self.limits = conn, directory, limits
        self.url_token = url_token
        self.state = State.CONNECTED
        self.joined: Joined | None = None
        self.sending: Room | None = None     # joined.room while joined with an id (a sender)
        self.hello: Hello | None = None
        self.claims: Claims | None = None
        self.bad = 0
        self.close_code: int | None = None
        self.points = TokenBucket(limits.point_rate, limits.point_burst, limit=limits.abuse_limit)
        self.pings = TokenBucket(limits.ping_rate, limits.ping_burst, limit=0)
        self.pongs = TokenBucket(limits.pong_rate, limits.pong_burst, limit=0)
        self.fragments = TokenBucket(limits.fragment_rate, limits.fragment_burst, limit=0)
        self.requests = TokenBucket(limits.request_rate, limits.request_burst,
                                    limit=REQUEST_ABUSE_LIMIT)
        self.waiting: list[Event] = []        # messages that came while ADMITTING
        self._out: list[Action] = []

    @property
    def room(self) -> Room | None:
        return self.joined.room if self.joined is not None else None

    @property
    def pid(self) -> int | None:
        return self.joined.pid if self.joined is not None else None

    def start(self) -> list[Action]:
        """The actions of a new connection: its join deadline."""
        return [StartTimer(Deadline(), self.limits.join_deadline)]

    def receive(self, event: Event, now: float) -> list[Action]:
        """Handle ``event`` (and the events its handler hands back); return what the shell
        must do, in order."""
        out: list[Action] = []
        self._out = out
        pending = [event]
        while pending:
            e = pending.pop(0)
            row = TABLE.get((self.state, type(e)))
            if row is None:
                if self.state in (State.CLOSING, State.CLOSED):
                    continue                   # a condemned connection costs nothing
                row = Row(Session._unexpected, self.state)
            before = self.state
            try:
                more = row.handler(self, e, now)
                if self.state is before:
                    self.state = row.next
                elif self.state not in (State.CLOSING, State.CLOSED):
                    raise AssertionError(f"{before.name} --{type(e).__name__}--> "
                                         f"{self.state.name} is not in the table")
                if more:
                    pending.extend(more)
            except Exception as exc:     # our bug, never the peer's: INTERNAL, with traceback
                out.append(Failure(exc, f"internal error in state {before.value}"))
                self._close(CloseCode.INTERNAL, "internal error",
                            ErrorMsg(ErrorCode.INTERNAL, "internal error"))
                break
        return out

    def point(self, q: bytes, now: float) -> list[Action]:
        """The fast path of (JOINED, Received) for a POINT (``c4 <dims> q...``): the same
        transition without an event object or a msgpack parse; anything unusual goes the table's
        way (``receive``)."""
        room = self.sending
        if room is None or self.state is not State.JOINED or len(q) != room.dims \
                or max(q) > Q_MAX:
            return self._by_table(q, now)
        allowed = self.points.take(now)
        if not allowed and self.points.abusive:
            return self._by_table(q, now, allowed)
        try:
            changed = room.point(self.conn, q, now)
        except WireError:                   # the table's way answers it (an ERROR, counted)
            return self._by_table(q, now, allowed)
        self.directory.count_point()
        if changed and self.limits.forward_each:
            return [Forward(room)]
        return []

    def _by_table(self, q: bytes, now: float, allowed: bool | None = None) -> list[Action]:
        """The POINT of coordinates ``q`` as the message it came in, the table's way;
        ``allowed``: the point bucket's answer, if the fast path asked it already (a point
        takes from the bucket once, whichever way it goes)."""
        return self.receive(Received(bytes((0xC4, len(q))) + q, allowed), now)

    # -- ways out --------------------------------------------------------------------------------

    def _close(self, code: int, reason: str, last: ErrorMsg | HubNotice | None = None, *,
               now: float = 0.0, hold: bool = False) -> None:
        """Leave the room now; ``last`` and the close frame are the connection's last words.
        ``hold``: the link failed, not the peer's will, so a resumable seat is held."""
        if self.state in (State.CLOSING, State.CLOSED):
            return
        self._leave(now, hold)
        self.directory.count_close(code, reason)
        self.close_code = code
        if last is not None:
            self._out.append(Send(last.serialize()))
        self._out.append(Close(code, reason))
        self.state = State.CLOSING

    def _abort(self, reason: str, now: float = 0.0) -> None:
        if self.state is not State.CLOSED:
            self._leave(now, hold=True)
            if self.state is not State.CLOSING:
                self.directory.count_close(ABNORMAL_CLOSE, reason)
        self._out.append(Abort())
        self.state = State.CLOSED

    def _leave(self, now: float = 0.0, hold: bool = False) -> None:
        """Out of the room; ``hold``: the connection was lost, so a resumable seat is held."""
        joined, self.joined, self.sending = self.joined, None, None
        if joined is not None:
            self.directory.leave(self.conn, joined, self.claims.token if self.claims else None,
                                 now, hold)

    # -- handlers (named in TABLE) ---------------------------------------------------------------

    def _hello(self, event: Received, now: float) -> list[Event] | None:
        try:
            msg = parse_client(event.data)
            if not isinstance(msg, Hello):
                raise ProtocolError(f"can't handle {wire_name(msg)} before HELLO",
                                    ErrorCode.BAD_STATE)
            hello, claims = self.directory.authorise(msg, self.url_token)
        except WireError as exc:
            self._refuse_first(exc)
            return None
        self.hello, self.claims = hello, claims
        if self.directory.clustered:        # the cluster admits it room-wide (Admitted)
            self._out.append(Admit(hello, claims))
            return None
        return [Admitted(None)]             # a single hub admits it at once

    def _join(self, hello: Hello, claims: Claims | None, pid: int | None, now: float,
              resumed: bool = False) -> None:
        try:
            joined = self.directory.join(self.conn, hello, claims, now, pid, resumed)
        except ProtocolError as exc:
            # The HELLO was parsed and checked already: a message the hub built for this
            # join broke the protocol (a WELCOME its configuration cannot carry): ours.
            raise LocalError(f"the hub built a join the protocol refuses: {exc}") from exc
        self.joined = joined
        self.sending = joined.room if joined.pid is not None else None
        self._out.extend(Send(m) for m in joined.greeting)
        if joined.snapshot is not None:
            self._out.append(SendShared(*joined.snapshot))
        if joined.replaced is not None:
            self._out.append(Notify(joined.replaced, Replaced()))
        if joined.resumed_from is not None:
            self._out.append(Notify(joined.resumed_from, Resumed()))
        self._out.extend(Send(n) for n in joined.notices)
        if joined.expires_in is not None:
            self._out.append(StartTimer(Expired(), joined.expires_in))
            if joined.expires_in > EXPIRY_WARNING_S:
                self._out.append(StartTimer(Expiring(), joined.expires_in - EXPIRY_WARNING_S))
            else:
                self._out.append(Send(expiry_notice(joined.expires_in)))

    def _refuse_first(self, exc: WireError) -> None:
        self.directory.count_error(exc.code)
        self._close(refusal_close_code(exc), "refused", ErrorMsg(exc.code, str(exc)))

    def _refused_first(self, event: Refused, now: float) -> None:
        self._refuse_first(ProtocolError(event.why, ErrorCode.MALFORMED))

    def _wait(self, event: Event, now: float) -> None:
        """A message before WELCOME, while the cluster admits the HELLO: kept for after it."""
        self.waiting.append(event)
        if len(self.waiting) > MAX_WAITING:
            self._flooded("too many messages before WELCOME")

    def _admitted(self, event: Admitted, now: float) -> list[Event] | None:
        """Join with the id admitted (None: the room picks one); then the messages that waited,
        which go through the table as JOINED's."""
        assert self.hello is not None
        try:
            self._join(self.hello, self.claims, event.pid, now, event.resumed)
        except WireError as exc:
            if self.directory.clustered:
                self._give_back(event)
            self._refuse_first(exc)
            return None
        waiting, self.waiting = self.waiting, []
        return waiting

    def _admit_failed(self, event: AdmitFailed, now: float) -> None:
        self._refuse_first(event.error)

    def _abandon(self, event: Admitted, now: float) -> None:
        if self.hello is not None:          # admitted after the connection went: give it back
            self._give_back(event)

    def _give_back(self, event: Admitted) -> None:
        """The admitted id is not joined here: the cluster frees it, unless it is a seat still
        on its older connection here (freeing it would take it from that one, room-wide)."""
        assert self.hello is not None
        if event.pid is not None and not event.lingering:
            self._out.append(Abandon(self.hello.room, event.pid))

    def _message(self, event: Received, now: float) -> list[Event] | None:
        joined = self.joined
        assert joined is not None
        room = joined.room
        try:
            m = parse_client(event.data, room.dims)
            if isinstance(m, Point):
                allowed = self.points.take(now) if event.allowed is None else event.allowed
                if not allowed and self.points.abusive:
                    self._flooded("too many points")
                    return None
                changed = room.point(self.conn, m.q, now)
                self.directory.count_point()
                if changed and self.limits.forward_each:
                    self._out.append(Forward(room))
            elif isinstance(m, Kick):
                # A host token only, so never on an open hub: a removed client stays away (the
                # close is final), so anyone there could empty every room for good.
                if self.claims is None or not self.claims.roles & ROLE_HOST:
                    raise AuthError("only a host may remove participants", ErrorCode.AUTH)
                conn, barred = self.directory.target(room, m.participant_id, now)
                self._out.append(Notify(conn, Kicked()))
                if barred is not None:
                    self._to_hosts(room, HubNotice("removed", barred).serialize())
            elif isinstance(m, Notice):
                self._notice(m, room, now)
            elif isinstance(m, Subscribe | MembersAsk):     # a viewer's request: its own row
                if self.hello is None or not self.hello.roles & ROLE_VIEW:
                    raise ProtocolError(f"{wire_name(m)} is for viewers",
                                        ErrorCode.BAD_STATE)
                if not self.requests.take(now):
                    self._over_rate(self.requests, "too many SUBSCRIBE and MEMBERS requests")
                    return None
                return [Subscribed(m) if isinstance(m, Subscribe) else MembersAsked(m)]
            else:
                raise ProtocolError("can't handle HELLO in state joined", ErrorCode.BAD_STATE)
        except WireError as exc:
            self._refuse(exc)
        return None

    def _subscribe(self, event: Subscribed, now: float) -> None:
        assert self.joined is not None
        try:
            self.joined.room.subscribe(self.conn, Want.of(event.msg))
        except WireError as exc:            # not a viewer here (checked before, kept safe)
            self._refuse(exc)

    def _members(self, event: MembersAsked, now: float) -> None:
        assert self.joined is not None
        m = event.msg
        self._out.append(Send(self.joined.room.members(m.region, m.offset, m.count).serialize()))

    def _notice(self, m: Notice, room: Room, now: float) -> None:
        """A host's NOTICE: "end" closes the room's every connection, this one too
        (``Ended``). Only a host token's: an open hub has no host (anyone could end every class
        on it), and the rate is the room's (a notice costs a send to everyone in it)."""
        if self.claims is None:
            raise AuthError("the end of a class and notices need a host's link (a private hub)",
                            ErrorCode.AUTH)
        if not self.claims.roles & ROLE_HOST:
            raise AuthError("only a host may end the class or send it a notice", ErrorCode.AUTH)
        if m.kind == "end":
            self._out.extend(Notify(c, Ended()) for c in self.directory.end(room, now))
        elif m.kind == "readmit":
            name = self.directory.readmit(room, m.text, now)
            self._to_hosts(room, HubNotice("readmitted", name).serialize())
        elif not room.notices.take(now):
            self._over_rate(room.notices, "too many notices: one every 10 seconds")
        else:
            self._to_room(room, HubNotice("notice", m.text).serialize())

    def _to_room(self, room: Room, data: bytes) -> None:
        """The hub's NOTICE ``data`` to every connection of ``room`` (this one's too)."""
        self._out.extend(Notify(c, Noticed(data)) for c in room.connections())

    def _to_hosts(self, room: Room, data: bytes) -> None:
        self._out.extend(Notify(c, Noticed(data)) for c in sorted(room.hosts))

    def _noticed(self, event: Noticed, now: float) -> None:
        self._out.append(Send(event.data))

    def _expiring(self, event: Expiring, now: float) -> None:
        self._out.append(Send(expiry_notice(EXPIRY_WARNING_S)))

    def _refused(self, event: Refused, now: float) -> None:
        self._refuse(ProtocolError(event.why, ErrorCode.MALFORMED))

    def _refuse(self, exc: WireError) -> None:
        """A refused message: counted; the one over ``max_bad`` closes with RATE, and nothing
        is handled or answered after that."""
        self.directory.count_error(exc.code)
        self.bad += 1
        if self.bad > self.limits.max_bad:
            self._close(CloseCode.POLICY, "too many invalid messages",
                        ErrorMsg(ErrorCode.RATE, "too many invalid messages"))
        else:
            self._out.append(Send(ErrorMsg(exc.code, str(exc)).serialize()))

    def _over_rate(self, bucket: TokenBucket, why: str) -> None:
        """A request over its rate: ERROR RATE and not applied, but not an invalid message (a
        teacher scrolling fast is no bad peer); a sustained flood (``bucket.abusive``) closes
        as a point flood does."""
        if bucket.abusive:
            self._flooded(why)
        else:
            self.directory.count_error(ErrorCode.RATE)
            self._out.append(Send(ErrorMsg(ErrorCode.RATE, why).serialize()))

    def _flooded(self, why: str) -> None:
        self.directory.count_error(ErrorCode.RATE)
        self._close(CloseCode.POLICY, why, ErrorMsg(ErrorCode.RATE, why))

    def _ping(self, event: PingIn, now: float) -> None:
        if self.pings.take(now):
            self._out.append(Pong(event.payload))
        else:
            self._flooded("too many pings")

    def _pong(self, event: PongIn, now: float) -> None:
        if not self.pongs.take(now):
            self._flooded("too many pongs")

    def _fragment(self, event: Fragment, now: float) -> None:
        if not self.fragments.take(now):
            self._flooded("too many continuation frames")

    def _broken(self, event: Broken, now: float) -> None:
        self._close(event.code, event.reason)

    def _peer_close(self, event: PeerClose, now: float) -> None:
        """The peer closes: echo its code (RFC 6455 5.5.1); the shell closes once flushed.
        1000 and 1001 are a leave; any other code (4000: the client dropped a silent link)
        holds a resumable seat, as a lost connection does."""
        self._leave(now, hold=event.code not in (CloseCode.NORMAL, CloseCode.GOING_AWAY))
        self.directory.count_close(event.code if event.code < 3000 else 0, "peer")
        self._out.append(Close(event.code if event.code != 1005 else CloseCode.NORMAL, "",
                               peer_closed=True))
        self.state = State.CLOSING

    def _lost(self, event: Lost, now: float) -> None:
        if self.state is not State.CLOSING:
            self._leave(now, hold=True)
            self.directory.count_close(ABNORMAL_CLOSE, "peer")
        self.state = State.CLOSED

    def _overflow(self, event: Overflow, now: float) -> None:
        self._abort("write buffer over its limit", now)

    def _stuck(self, event: Stuck, now: float) -> None:
        """Its close frame goes behind what is queued for it (the shell resets the socket if
        that is not taken within the close timeout)."""
        self._close(CloseCode.STALLED, "stalled: the link acknowledged nothing", now=now,
                    hold=True)

    def _silent(self, event: Silent, now: float) -> None:
        self._close(CloseCode.STALLED, "stalled: no answer to the keepalive ping", now=now,
                    hold=True)

    def _resumed(self, event: Resumed, now: float) -> None:
        self._close(CloseCode.NORMAL, "resumed on a newer connection")

    def _deadline(self, event: Deadline, now: float) -> None:
        self._close(CloseCode.POLICY, "no HELLO before the join deadline")

    def _expired(self, event: Expired, now: float) -> None:
        self._close(CloseCode.POLICY, "token expired", ErrorMsg(ErrorCode.AUTH, "token expired"))

    def _replaced(self, event: Replaced, now: float) -> None:
        self._close(CloseCode.POLICY, "replaced",
                    ErrorMsg(ErrorCode.AUTH, "replaced by a newer connection with this token"))

    def _kicked(self, event: Kicked, now: float) -> None:
        self._close(CloseCode.POLICY, "removed by the host")

    def _ended(self, event: Ended, now: float) -> None:
        self._close(CloseCode.NORMAL, CLASS_ENDED, HubNotice("end", CLASS_ENDED), now=now)

    def _restart(self, event: Restart, now: float) -> None:
        self._close(CloseCode.SERVICE_RESTART, "service restart")

    def _shutdown(self, event: Shutdown, now: float) -> None:
        self._close(CloseCode.GOING_AWAY, "hub shutting down")

    def _ignore(self, event: Event, now: float) -> None:
        pass

    def _unexpected(self, event: Event, now: float) -> None:
        raise AssertionError(f"{type(event).__name__} in state {self.state.name}")


Handler = Callable[[Session, Any, float], "list[Event] | None"]
C, A, J, L, X = (State.CONNECTED, State.ADMITTING, State.JOINED, State.CLOSING, State.CLOSED)


@dataclass(frozen=True, slots=True)
class Row:
    """What an event does in a state: its ``handler``, and ``next``, the state after it, unless
    the handler closes the connection (CLOSING) or drops it (CLOSED)."""

    handler: Handler
    next: State


S = Session
TABLE: dict[tuple[State, type[Event]], Row] = {
    # CONNECTED: the handshake is done; a HELLO is awaited until the join deadline.
    (C, Received): Row(S._hello, A),            # a HELLO; a single hub admits it at once
    (C, Refused): Row(S._refused_first, L),     # not a binary message: refused, closed
    (C, Deadline): Row(S._deadline, L),         # no HELLO in time
    (C, PingIn): Row(S._ping, C),
    (C, PongIn): Row(S._pong, C),
    (C, Fragment): Row(S._fragment, C),
    (C, Silent): Row(S._silent, L),             # the keepalive ping went unanswered
    (C, Broken): Row(S._broken, L),             # a frame broke RFC 6455
    (C, PeerClose): Row(S._peer_close, L),
    (C, Lost): Row(S._lost, X),
    (C, Overflow): Row(S._overflow, X),
    (C, Restart): Row(S._restart, L),           # the hub drains
    (C, Shutdown): Row(S._shutdown, L),
    # ADMITTING: the HELLO is accepted here; the hub (in a cluster, Redis) admits it room-wide.
    (A, Admitted): Row(S._admitted, J),         # joined; the messages that waited follow
    (A, AdmitFailed): Row(S._admit_failed, L),
    (A, Received): Row(S._wait, A),             # a message before WELCOME waits (a few)
    (A, Refused): Row(S._wait, A),
    (A, Deadline): Row(S._ignore, A),           # its HELLO came in time
    (A, PingIn): Row(S._ping, A),
    (A, PongIn): Row(S._pong, A),
    (A, Fragment): Row(S._fragment, A),
    (A, Silent): Row(S._silent, L),
    (A, Broken): Row(S._broken, L),
    (A, PeerClose): Row(S._peer_close, L),
    (A, Lost): Row(S._lost, X),
    (A, Overflow): Row(S._overflow, X),
    (A, Restart): Row(S._restart, L),
    (A, Shutdown): Row(S._shutdown, L),
    # JOINED: WELCOME is out; points, KICK, and the hub's own reasons to close.
    (J, Received): Row(S._message, J),          # POINT or KICK (``point``: the fast path)
    (J, Subscribed): Row(S._subscribe, J),      # a viewer's SUBSCRIBE (from the next tick)
    (J, MembersAsked): Row(S._members, J),      # a viewer's MEMBERS request: its answer
    (J, Refused): Row(S._refused, J),
    (J, Deadline): Row(S._ignore, J),           # joined in time
    (J, Expired): Row(S._expired, L),           # the token expired
    (J, Expiring): Row(S._expiring, J),         # it expires in 5 minutes: a warning
    (J, Replaced): Row(S._replaced, L),         # a newer connection took the token
    (J, Kicked): Row(S._kicked, L),
    (J, Ended): Row(S._ended, L),               # a host ended the class: NOTICE "end", 1000
    (J, Noticed): Row(S._noticed, J),           # a host's notice to the room: sent on
    (J, Resumed): Row(S._resumed, L),           # its seat went on on a newer connection
    (J, Stuck): Row(S._stuck, L),               # a viewer whose link acknowledged nothing
    (J, PingIn): Row(S._ping, J),
    (J, PongIn): Row(S._pong, J),
    (J, Fragment): Row(S._fragment, J),
    (J, Silent): Row(S._silent, L),
    (J, Broken): Row(S._broken, L),
    (J, PeerClose): Row(S._peer_close, L),
    (J, Lost): Row(S._lost, X),
    (J, Overflow): Row(S._overflow, X),
    (J, Restart): Row(S._restart, L),
    (J, Shutdown): Row(S._shutdown, L),
    # CLOSING: our close frame is out; the shell lingers for the peer's. Nothing else counts.
    (L, Admitted): Row(S._abandon, L),          # admitted too late: the id goes back
    (L, Lost): Row(S._lost, X),
    (L, Overflow): Row(S._overflow, X),
    # CLOSED: the transport is gone.
    (X, Admitted): Row(S._abandon, X),
}
del S
