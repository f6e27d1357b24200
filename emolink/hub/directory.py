"""The hub's rooms and token seats: what sessions join and leave (``session.Directory``).

No I/O but the join and leave log lines. In a cluster, what Redis must learn of resume seats is
returned as effects (``SeatKept``, ``SeatSpent``, collected in ``effects``), which the backplane
takes with each tick's commands (``take_effects``); a released room is handed to ``on_release``,
which queues the room's last changes for the same batch. Time comes in: ``now`` (monotonic)
with each call, and the wall clock a token's expiry is read on is given at construction
(``wall``). Rooms are made on first join and forgotten when empty; a token holds one seat
on a hub, and a newer connection with it replaces the older one.

A class link's seats are its names, live or held for a resume (``class_seats``): at most its
``max`` of them, each name once in the room, and a seated name is taken again only with that
seat's resume secret (which moves the seat), never by typing it. Per address (``Addresses``,
the hub's admission): a held seat counts as a connection, and an address in
``rooms_per_address`` rooms opens no other.
"""

from __future__ import annotations

import hashlib
import logging
import secrets
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Protocol

from ..errors import AuthError, LimitError, ProtocolError
from ..model import EmotionModel
from ..protocol import (
    CLASS_ENDED,
    REMOVED,
    ROLE_SEND,
    ROLE_VIEW,
    Entered,
    ErrorCode,
    Hello,
    HubNotice,
    WelcomeOptions,
)
from .auth import ROLE_HOST, SEAT_SEPARATOR, Claims, admit, verify_token
from .bars import Bars
from .config import HubConfig, HubStats
from .limits import SnapshotBudget, TokenBucket
from .logs import fields
from .room import Room
from .session import Joined

log = logging.getLogger("emolink.hub")

TAKEOVER_RATE_HZ = 1.0          # a token may replace its connection once a second ...
TAKEOVER_BURST = 3.0            # ... after a few at once (reconnections, a second tab)
MAX_TAKEOVER_BUCKETS = 10_000
ENDED_FOR_S = 60.0              # after a host ends a class, HELLOs to its room are refused


@dataclass
class Resumable:
    """What a resume secret gets back: participant ``pid`` of ``room``, for the same roles and
    name, while ``until`` (None: its connection is up) has not passed. While held, the seat
    counts against ``address``; ``seat`` is its class-link seat, if it has one."""

    room: str
    pid: int
    roles: int
    name: str
    until: float | None = None
    address: str | None = None
    seat: str | None = None


@dataclass(frozen=True, slots=True)
class SeatKept:
    """Redis is to give ``seat`` back to the secret hashed ``key``, any hub of its room, for
    ``ttl`` seconds (None: a live seat's, whose connection is still up here)."""

    key: bytes
    seat: Resumable
    ttl: float | None = None


@dataclass(frozen=True, slots=True)
class SeatSpent:
    """The secret hashed ``key`` gets nothing back any more, on any hub of ``room``."""

    room: str
    key: bytes


SeatEffect = SeatKept | SeatSpent


class Addresses(Protocol):
    """What the directory needs of the hub's per-address accounting (``admission.Admission``)."""

    def address(self, conn: int) -> str | None: ...
    def hold(self, address: str) -> None: ...
    def unhold(self, address: str) -> None: ...


@dataclass
class Presence:
    """Where each address is: rooms with its live connections or held seats, counted."""

    rooms: dict[str, Counter[str]] = field(default_factory=dict)   # address -> room -> n

    def enter(self, address: str, room: str) -> None:
        self.rooms.setdefault(address, Counter())[room] += 1

    def exit(self, address: str, room: str) -> None:
        rooms = self.rooms.get(address)
        if rooms is None:
            return
        rooms[room] -= 1
        if rooms[room] <= 0:
            del rooms[room]
            if not rooms:
                del self.rooms[address]

    def count(self, address: str) -> int:
        return len(self.rooms.get(address, ()))


def class_of(seat: str) -> str:
    """The class token a class seat (``token\nname``) belongs to."""
    return seat.rsplit(SEAT_SEPARATOR, 1)[0]


# Close reasons the hub gives in its own fixed words, kept as the /metrics ``reason`` label; any
# other text (a frame error's, which may carry numbers a peer chose) is counted under its close
# code's name, so what a peer sends cannot grow the label set (numbers stay in the close frame).
CLOSE_REASONS = frozenset({
    "peer", "refused", "internal error", "too many invalid messages", "too many points",
    "too many pings", "too many messages before WELCOME", "write buffer over its limit",
    "dropped", "resumed on a newer connection", "no HELLO before the join deadline",
    "token expired", "replaced", "removed by the host", "service restart", "hub shutting down",
    CLASS_ENDED, "too many pongs", "too many continuation frames",
    "stalled: the link acknowledged nothing", "stalled: no answer to the keepalive ping",
})
CODE_LABELS = {1002: "protocol error", 1007: "invalid utf-8", 1008: "policy",
               1009: "message too big", 1011: "internal error", 4000: "stalled"}


def close_label(code: int, reason: str) -> str:
    """The ``reason`` label of a close: one of a fixed set, whatever the peer sent."""
    return reason if reason in CLOSE_REASONS else CODE_LABELS.get(code, "other")


def secret_key(secret: bytes) -> bytes:
    """Secrets are kept only as their hash: a dump of the hub's memory holds none."""
    return hashlib.sha256(secret).digest()


class HubDirectory:
    """Rooms by name and token seats, for every session of one hub."""

    def __init__(self, config: HubConfig, model: EmotionModel, epoch: int, stats: HubStats,
                 on_release: Callable[[Room], None] | None = None,
                 wall: Callable[[], float] = time.time) -> None:
        self.config, self.model, self.epoch, self.stats = config, model, epoch, stats
        self.wall = wall                         # unix seconds: what token expiries are read on
        self.rooms: dict[str, Room] = {}
        self.by_token: dict[str, int] = {}       # token -> the connection holding its seat
        self.resumes: dict[bytes, Resumable] = {}     # hashed resume secret -> what it gets back
        self.holding: dict[bytes, None] = {}     # the held ones among them, oldest first
        self.secret_of: dict[int, bytes] = {}    # connection -> its current secret's hash
        self._takeovers: dict[str, TokenBucket] = {}   # token -> its replacements' allowance
        self.snapshots = SnapshotBudget(config.snapshot_budget)
        self.addresses: Addresses | None = None      # the hub's admission (None: no limits)
        self.presence = Presence()
        self.address_of: dict[int, str] = {}         # joined connection -> its address
        self.class_seats: dict[str, set[str]] = {}   # class token -> its seats, live or held
        self.ended: dict[str, float] = {}            # room a host ended -> refused until then
        self.bars = Bars()                           # names a host removed, by room
        self.seat_of: dict[int, str] = {}            # joined connection -> its class seat
        self._takeover_logged = float("-inf")
        self.clustered = False
        self.on_release = on_release             # a cluster forgets the room's keys
        self.on_join: Callable[[int], None] | None = None   # admission: it joined
        # A cluster: a seat goes to Redis when its secret is given (so any hub of the room may
        # give it back, even while its old connection lingers here), again when it is held (for
        # the grace), and out when its secret is spent: effects, for the backplane to take.
        self.effects: list[SeatEffect] = []

    # -- rooms -----------------------------------------------------------------------------------

    def room_for(self, name: str, address: str | None = None) -> Room:
        """The room called ``name``, made if new (LimitError FULL over ``max_rooms``, or when
        ``address`` is in ``rooms_per_address`` rooms already)."""
        room = self.rooms.get(name)
        if room is None:
            cfg = self.config
            if len(self.rooms) >= cfg.max_rooms:
                raise LimitError(f"hub holds at most {cfg.max_rooms} rooms", ErrorCode.FULL)
            if address is not None and self.presence.count(address) >= cfg.rooms_per_address:
                raise LimitError(f"your address is in {cfg.rooms_per_address} rooms already: "
                                 "leave one to open another", ErrorCode.FULL)
            room = self.rooms[name] = Room(
                name, model_id=self.model.id, model_data=self.model.data, dims=self.model.dims,
                epoch=self.epoch, tick_hz=cfg.tick_hz, stale_after=cfg.stale_after,
                slow_close=cfg.slow_close, max_participants=cfg.max_participants,
                full_view_limit=cfg.full_view_limit)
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
        claims = verify_token(self.config.secret, hello.token or url_token, self.wall())
        admit(claims, hello.room, hello.roles)
        claims = claims.for_name(hello.name)        # a class token: the student's own seat
        return replace(hello, name=claims.name, token=None), claims

    def join(self, conn: int, hello: Hello, claims: Claims | None, now: float,
             pid: int | None, resumed: bool = False) -> Joined:
        """Connection ``conn`` joins; ``pid``: the id a cluster admitted, ``resumed``: a seat
        its secret took back (held here, on an older connection here, or on another hub)."""
        self._check_open(conn, hello, claims, now)
        address = self.addresses.address(conn) if self.addresses is not None else None
        room = self.room_for(hello.room, address)
        held = self._peek_secret(hello) if pid is None and not self.clustered else None
        seat = held.pid if held is not None else pid if resumed else None
        if claims is not None and claims.chooses_name:
            self._check_class_seat(room, claims, seat)
        secret, options = self._options(hello)
        if seat is not None and options is not None:
            options = replace(options, resumed=True)    # the client: its seat is back
        old = room.local[seat].conn if seat in room.local else 0
        snapshot = room.viewer_snapshot(room.watchers + 1) if hello.roles & ROLE_VIEW else None
        body = snapshot[0] if snapshot is not None else b""
        try:
            if not self.snapshots.fits(len(body), body, address):
                raise LimitError("the hub is busy sending rooms to viewers; try again",
                                 ErrorCode.FULL)
            if resumed and pid:
                self._forget_secret(hello)
                room.adopt(pid)         # resumed from another hub: its seat is this hub's now
            greeting = room.join(conn, hello, now, seat if seat is not None else pid, options,
                                 snapshot=False)
        except Exception:
            if resumed and pid:     # a seat claimed from another hub: it leaves, here too
                room.adopt(pid)     # (known here as the other hub's until adopted)
                room.drop(pid)
            self.release_room(room)
            raise
        if held is not None:
            self._take_held(hello)
        self._account(conn, room, claims, address, snapshot)
        participant = room.by_conn.get(conn)
        joined = Joined(room, participant.pid if participant is not None else None, greeting,
                        hello.name, snapshot=snapshot, resumed_from=old or None)
        if secret is not None and joined.pid is not None:
            given = self.resumes[key := secret_key(secret)] = Resumable(room.name, joined.pid,
                                                                   hello.roles, hello.name)
            self.secret_of[conn] = key
            if self.clustered:
                self.effects.append(SeatKept(key, given))
        if claims is not None:
            prev = self.by_token.get(claims.token)
            self.by_token[claims.token] = conn
            if prev is not None and prev != conn and prev != old:
                joined.replaced = prev
                if now - self._takeover_logged >= 1.0:      # a log line a second at most
                    self._takeover_logged = now
                    log.info("token reused: replacing connection %d in room=%r", prev,
                             room.name, extra=fields("replaced", room.name))
            joined.expires_in = max(0.0, claims.expires - self.wall())
        self._roles(conn, room, hello, claims, joined, now)
        if self.on_join is not None:
            self.on_join(conn)
        self._log_join("resume" if seat is not None else "join", joined, hello.roles)
        return joined

    def _roles(self, conn: int, room: Room, hello: Hello, claims: Claims | None,
               joined: Joined, now: float) -> None:
        """A host is told who is barred (NOTICE "removed"); a viewer that asks, when each
        participant entered its region (ENTERED); a recorder is one of the room's (the room's
        tick tells everyone), and whoever joins a room told it is recorded is told so too."""
        if claims is not None and claims.roles & ROLE_HOST:
            room.hosts.add(conn)
            joined.notices += [HubNotice("removed", name).serialize()
                               for name in self.bars.names(room.name, now)]
        opts = hello.options
        if (opts is not None and opts.entered and hello.roles & ROLE_VIEW
                and len(room.participants) <= room.full_view_limit):
            joined.notices.append(Entered(room.entered.ages(list(room.participants), now))
                                  .serialize())
        if opts is not None and opts.records and hello.roles & ROLE_VIEW:
            room.recorders[conn] = hello.name
            room.recording.joined(hello.name)
        if room.recording.told is not None:
            joined.notices.append(HubNotice("recorded", room.recording.told).serialize())

    def _log_join(self, what: str, joined: Joined, roles: int) -> None:
        log.info("%s %s roles=%d", what, self._who(joined), roles,
                 extra=fields(what, joined.room.name, joined.pid, name=self._name(joined)))

    def _account(self, conn: int, room: Room, claims: Claims | None, address: str | None,
                 snapshot: tuple[bytes, bytes] | None) -> None:
        """What a joined connection holds: its snapshot, its address's place in the room, and
        a class link's seat."""
        if snapshot is not None:
            self.snapshots.take(conn, snapshot[0], address)
        if address is not None:
            self.presence.enter(address, room.name)
            self.address_of[conn] = address
        if claims is not None and claims.chooses_name:
            self.class_seats.setdefault(class_of(claims.token), set()).add(claims.token)
            self.seat_of[conn] = claims.token

    def take_effects(self) -> list[SeatEffect]:
        """The seat effects since the last call, in order (the backplane's, each tick)."""
        effects, self.effects = self.effects, []
        return effects

    def _check_takeover(self, token: str, conn: int, now: float) -> None:
        """A token may replace its own connection (a reconnection) a few times, then once a
        second: a loop of takeovers is refused RATE before it costs anything."""
        if self.by_token.get(token, conn) == conn:
            return
        bucket = self._takeovers.get(token)
        if bucket is None:
            if len(self._takeovers) >= MAX_TAKEOVER_BUCKETS:
                self._takeovers.clear()        # bounded whatever the tokens: forget old ones
            bucket = self._takeovers[token] = TokenBucket(TAKEOVER_RATE_HZ, TAKEOVER_BURST,
                                                          limit=0)
        if not bucket.take(now):
            raise LimitError("this token is replacing its connection too often",
                             ErrorCode.RATE)

    def _options(self, hello: Hello) -> tuple[bytes | None, WelcomeOptions | None]:
        """A HELLO with options gets WELCOME options; a sender that asked, a new secret."""
        opts = hello.options
        if opts is None:
            return None, None
        if not (opts.resume_asked and hello.roles & ROLE_SEND):
            return None, WelcomeOptions()
        secret = secrets.token_bytes(16)
        return secret, WelcomeOptions(resume=secret, grace=self.config.resume_grace)

    def _peek_secret(self, hello: Hello, lingering: bool = False) -> Resumable | None:
        """The seat a presented secret gets back: same room, roles and name, still in the
        room (with ``lingering``, only one whose connection is still up). A secret works once
        (``_take_held`` spends it); a wrong one is no error (the client joins afresh)."""
        opts = hello.options
        if opts is None or opts.resume is None:
            return None
        held = self.resumes.get(secret_key(opts.resume))
        room = self.rooms.get(hello.room)
        if (held is None or room is None or held.room != hello.room or held.pid not in room.local
                or (held.roles, held.name) != (hello.roles, hello.name)
                or (lingering and held.until is not None)):
            return None
        return held

    def _take_held(self, hello: Hello) -> Resumable | None:
        """Spend the secret ``_peek_secret`` found: the seat goes to the new connection."""
        assert hello.options is not None and hello.options.resume is not None
        held = self.resumes.pop(secret_key(hello.options.resume), None)
        if held is not None:
            self._unhold(held, seat_too=False)
        return held

    def _unhold(self, held: Resumable, seat_too: bool = True) -> None:
        """A held seat is no longer held here: its address's count goes back, and (unless
        the seat goes on, ``seat_too`` False) its class seat is free."""
        if held.address is not None:
            if self.addresses is not None:
                self.addresses.unhold(held.address)
            self.presence.exit(held.address, held.room)
            held.address = None
        if seat_too and held.seat is not None:
            self._free_seat(held.seat)
            held.seat = None

    def _free_seat(self, seat: str) -> None:
        seats = self.class_seats.get(cls := class_of(seat))
        if seats is not None:
            seats.discard(seat)
            if not seats:
                del self.class_seats[cls]

    def _check_class_seat(self, room: Room, claims: Claims, seat: int | None) -> None:
        """A class link's student: the name is no other seat's in the room (its own seat, by
        its resume secret, aside), and the link has a seat free (held seats count)."""
        others = room.holders(claims.name)
        others.discard(seat if seat is not None else 0)
        seats = self.class_seats.get(class_of(claims.token), set())
        why = ("that name is taken: choose another" if others or room.watched_by(claims.name) else
               f"this class link is full ({claims.max_seats} have joined)"
               if claims.token not in seats and len(seats) >= claims.max_seats else "")
        if why:
            self.release_room(room)         # (made for this HELLO, if it was new)
            raise AuthError(why, ErrorCode.AUTH)

    def take_lingering(self, hello: Hello) -> int:
        """In a cluster: the id of the seat ``hello``'s secret names if its connection is still
        up on this hub (the loss not noticed yet, so Redis holds no key for it); else 0. A held
        seat is taken through Redis instead, wherever the HELLO arrives."""
        held = self._peek_secret(hello, lingering=True)
        if held is None:
            return 0
        self._take_held(hello)
        assert hello.options is not None and hello.options.resume is not None
        self._spent(held.room, secret_key(hello.options.resume))   # once: not via Redis either
        return held.pid

    def _spent(self, room: str, key: bytes) -> None:
        if self.clustered:
            self.effects.append(SeatSpent(room, key))

    def _forget_secret(self, hello: Hello) -> None:
        """A secret taken through the cluster: its entry here (if it was held here) is spent."""
        if hello.options is not None and hello.options.resume is not None:
            self._take_held(hello)

    def leave(self, conn: int, joined: Joined, token: str | None, now: float = 0.0,
              hold: bool = False) -> None:
        """Connection ``conn`` is gone. With ``hold`` (it was lost, not closed) a sender with a
        resume secret keeps its seat, stale, for ``resume_grace`` seconds."""
        room = joined.room
        self.snapshots.release(conn)
        key = self.secret_of.pop(conn, None)
        held = self.resumes.get(key) if key is not None else None
        address = self.address_of.pop(conn, None)
        seat = self.seat_of.pop(conn, None)
        if hold and held is not None and key is not None and conn in room.by_conn:
            room.hold(conn)
            held.until = now + self.config.resume_grace
            self.holding.pop(key, None)          # (to the end: it expires last)
            self.holding[key] = None
            held.seat = seat
            if address is not None:          # still there, as a connection of its address
                held.address = address
                if self.addresses is not None:
                    self.addresses.hold(address)
            if self.clustered:
                self.effects.append(SeatKept(key, held, self.config.resume_grace))
            what = "held"
        else:
            if key is not None:
                self.resumes.pop(key, None)
                self._spent(room.name, key)
            if address is not None:
                self.presence.exit(address, room.name)
            if seat is not None and self.by_token.get(seat, conn) == conn:
                self._free_seat(seat)        # (not when a newer connection took the seat)
            room.leave(conn)
            what = "leave"
        self.release_room(room)
        if token is not None and self.by_token.get(token) == conn:
            del self.by_token[token]
        log.info("%s %s", what, self._who(joined),
                 extra=fields(what, room.name, joined.pid, name=self._name(joined)))

    def expire(self, now: float) -> None:
        """Resumable seats whose grace is over leave their rooms. The seats are looked at in the
        order they were held (one grace for all: the order they expire in), up to the first
        still in its grace, so a sweep costs the seats that expire, not every secret given."""
        while self.holding:
            key = next(iter(self.holding))
            held = self.resumes.get(key)
            if held is not None and held.until is not None and held.until >= now:
                return
            del self.holding[key]
            if held is None or held.until is None:
                continue                     # resumed or spent meanwhile
            del self.resumes[key]
            self._unhold(held)
            room = self.rooms.get(held.room)
            if room is not None:
                room.drop(held.pid)
                self.release_room(room)

    def end(self, room: Room, now: float) -> list[int]:
        """A host ended the class: its held seats go at once, HELLOs to the room are refused
        for ``ENDED_FOR_S`` ("the class has ended"); the connections to close (``Ended``)."""
        self.ended = {r: t for r, t in self.ended.items() if t > now}
        self.ended[room.name] = now + ENDED_FOR_S
        self.bars.clear(room.name)
        for key, held in list(self.resumes.items()):
            if held.room == room.name and held.until is not None:
                self._drop_held(key, held, room)
        log.info("end room=%r", room.name, extra=fields("end", room.name))
        return room.connections()

    def _check_ended(self, room: str, now: float) -> None:
        until = self.ended.get(room)
        if until is not None:
            if now < until:
                raise AuthError(CLASS_ENDED, ErrorCode.AUTH)
            del self.ended[room]

    def _check_open(self, conn: int, hello: Hello, claims: Claims | None, now: float) -> None:
        """What may refuse a join before anything is taken: a token replacing its connection
        too often, a class just ended, a name a host removed from the room (a private hub's
        bar: protocol.md KICK)."""
        if claims is not None:
            self._check_takeover(claims.token, conn, now)
        self._check_ended(hello.room, now)
        # A host is never barred: a student who took the teacher's name and was removed
        # barred that name, and the teacher's own reload with it.
        if claims is not None and not claims.roles & ROLE_HOST \
                and self.bars.barred(hello.room, hello.name, now):
            raise AuthError(REMOVED, ErrorCode.AUTH)

    def _drop_held(self, key: bytes, held: Resumable, room: Room) -> None:
        """A held seat goes now (the class ended, or the host removed it): its secret is
        spent here and room-wide, its address's count given back, its participant gone."""
        del self.resumes[key]
        self.holding.pop(key, None)
        self._unhold(held)
        room.drop(held.pid)
        self._spent(room.name, key)

    def target(self, room: Room, pid: int, now: float = 0.0) -> tuple[int, str | None]:
        """The connection a host's KICK of ``pid`` closes, and on a private hub the name now
        barred from the room (protocol.md, KICK); a seat held for its resume secret (no
        connection: 0) goes at once, its secret spent, so it cannot come back with it."""
        conn, name = room.kick(pid)
        barred = name if self.config.secret else None
        if barred is not None:
            self.bars.bar(room.name, barred, now)
        log.info("kick room=%r id=%d", room.name, pid, extra=fields("kick", room.name, pid))
        if not conn:
            for key in list(self.holding):
                held = self.resumes.get(key)
                if held is not None and held.room == room.name and held.pid == pid:
                    self._drop_held(key, held, room)
                    self.release_room(room)
                    break
        return conn, barred

    def readmit(self, room: Room, name: str, now: float) -> str:
        """A host lets ``name`` back in (NOTICE "readmit"): the name as it was barred."""
        lifted = self.bars.lift(room.name, name, now)
        if lifted is None:
            raise ProtocolError("nobody of that name was removed", ErrorCode.BAD_FIELD)
        log.info("readmit room=%r", room.name, extra=fields("readmit", room.name))
        return lifted

    def count_error(self, code: int) -> None:
        self.stats.errors[code] += 1

    def count_close(self, code: int, reason: str) -> None:
        self.stats.closes[(code, close_label(code, reason))] += 1

    def count_point(self) -> None:
        self.stats.points_in += 1

    # -- log lines -------------------------------------------------------------------------------

    def _name(self, joined: Joined) -> str | None:
        """The participant's name for the log, at join and leave only (``--log-names off``)."""
        return joined.name if self.config.log_names else None

    def _who(self, joined: Joined) -> str:
        name = f" name={joined.name!r}" if self.config.log_names else ""
        seat = f" id={joined.pid}" if joined.pid is not None else ""
        return f"room={joined.room.name!r}{seat}{name}"
