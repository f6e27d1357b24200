"""The messages: small frozen dataclasses that validate themselves when built (h11's events).

A value that could not be sent cannot be built: every constructor checks its fields with the
rules in ``fields`` and raises ``ProtocolError`` (BAD_FIELD), so ``dataclasses.replace`` or the
hub's own code can never produce a message the codec would refuse. ``serialize`` is the only
way to bytes, and ``_pack`` the only msgpack call on that side.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import msgpack
import numpy as np
from numpy.typing import NDArray

from ..errors import ProtocolError
from .constants import (
    FLAG_FULL,
    MAX_ID,
    MAX_MEMBERS_PAGE,
    MAX_MODEL_ID_BYTES,
    MAX_NAME_BYTES,
    MAX_NOTICE_BYTES,
    MAX_REGIONS,
    MAX_ROOM_BYTES,
    MAX_SUBSCRIBE_IDS,
    MAX_TEXT_BYTES,
    MAX_TOKEN_BYTES,
    MAX_WINDOW,
    PROTOCOL_VERSION,
    RESUME_SECRET_BYTES,
    ROLES_ALL,
    SUMMARY_GRID,
    ErrorCode,
    MsgType,
    quantise,
    record_dtype,
)
from .fields import (
    check_bin,
    check_ids,
    check_int,
    check_num,
    check_opt_text,
    check_q,
    check_text,
)
from .names import check_name

MAX_ERROR_TEXT_BYTES = 1000         # what a client accepts in an ERROR


def check_version(v: Any) -> int:
    """The protocol version field: an integer, and the one this code speaks (else VERSION)."""
    if check_int(v, "version", 0, 255) != PROTOCOL_VERSION:
        raise ProtocolError(f"protocol version {v} not supported", ErrorCode.VERSION)
    return int(v)


def _pack(value: Any) -> bytes:
    return msgpack.packb(value, use_bin_type=True)  # type: ignore[no-any-return]


def check_secret(v: Any) -> bytes:
    """A resume secret: a bin of exactly ``RESUME_SECRET_BYTES`` (never echoed in an error)."""
    if type(v) is not bytes or len(v) != RESUME_SECRET_BYTES:
        raise ProtocolError(f"resume must be a bin of {RESUME_SECRET_BYTES} bytes",
                            ErrorCode.BAD_FIELD)
    return v


@dataclass(frozen=True)
class HelloOptions:
    """HELLO's optional 8th element, a map with string keys (a hub ignores keys it does not know).

    ``resume_asked``: the map has a ``resume`` key, nil (``resume`` None: give me a secret) or the
    secret of an earlier WELCOME (give me my old participant id back, and a new secret).
    """

    resume: bytes | None = field(default=None, repr=False)   # a secret is never logged
    resume_asked: bool = True
    rate: bool = False       # tell me my frame rate (RATE) when the hub paces my link
    records: bool = False    # a viewer that records the room: the hub tells the room so
    entered: bool = False    # a viewer asks when each participant entered its region (ENTERED)

    def __post_init__(self) -> None:
        if not all(isinstance(b, bool)
                   for b in (self.resume_asked, self.rate, self.records, self.entered)):
            raise ProtocolError("resume_asked, rate, records and entered must be bools",
                                ErrorCode.BAD_FIELD)
        if self.resume is not None:
            check_secret(self.resume)
            if not self.resume_asked:
                raise ProtocolError("a resume secret is sent only with resume_asked",
                                    ErrorCode.BAD_FIELD)

    def __repr__(self) -> str:
        shown = "<secret>" if self.resume is not None else "nil" if self.resume_asked else "-"
        return f"HelloOptions(resume={shown})"

    def to_map(self) -> dict[str, Any]:
        out: dict[str, Any] = {"resume": self.resume} if self.resume_asked else {}
        if self.rate:
            out["rate"] = True
        if self.records:
            out["records"] = True
        if self.entered:
            out["entered"] = True
        return out

    @classmethod
    def from_map(cls, m: dict[str, Any]) -> HelloOptions:
        return cls(resume=m.get("resume"), resume_asked="resume" in m,
                   rate=m.get("rate", False), records=m.get("records", False),
                   entered=m.get("entered", False))


@dataclass(frozen=True)
class WelcomeOptions:
    """WELCOME's optional 9th element, sent only to a HELLO that had options: a map with string
    keys (a client ignores keys it does not know). ``resume``: a new secret that gets this
    participant id back within ``grace`` seconds of losing the connection; ``resumed``: this
    WELCOME gave back the seat the HELLO's secret named (on any hub of a cluster)."""

    resume: bytes | None = field(default=None, repr=False)   # a secret is never logged
    grace: float | None = None
    resumed: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.resumed, bool):
            raise ProtocolError("resumed must be a bool", ErrorCode.BAD_FIELD)
        if self.resume is not None:
            check_secret(self.resume)
        if self.grace is not None:
            check_num(self.grace, "grace", 0.0, 86400.0)

    def __repr__(self) -> str:
        shown = "<secret>" if self.resume is not None else "nil"
        return f"WelcomeOptions(resume={shown}, grace={self.grace}, resumed={self.resumed})"

    def to_map(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        if self.resume is not None:
            out["resume"] = self.resume
        if self.grace is not None:
            out["grace"] = float(self.grace)
        if self.resumed:
            out["resumed"] = True
        return out

    @classmethod
    def from_map(cls, m: dict[str, Any]) -> WelcomeOptions:
        return cls(resume=m.get("resume"), grace=m.get("grace"), resumed=m.get("resumed") is True)


@dataclass(frozen=True)
class Hello:
    """Client -> hub, first message: join ``room`` as ``name`` with ``roles``."""

    room: str
    name: str
    roles: int
    model_id: str | None = None      # the model the client already runs
    token: str | None = field(default=None, repr=False)     # a token is never logged
    version: int = PROTOCOL_VERSION
    options: HelloOptions | None = None     # None: the 7-element HELLO

    def __post_init__(self) -> None:
        check_version(self.version)
        check_text(self.room, "room", MAX_ROOM_BYTES)
        # The name as the hub relays it (NFC; see names.py), so a peer's NFD never travels on.
        object.__setattr__(self, "name", check_name(self.name))
        check_int(self.roles, "roles", 1, ROLES_ALL)
        check_opt_text(self.model_id, "model_id", MAX_MODEL_ID_BYTES)
        check_opt_text(self.token, "token", MAX_TOKEN_BYTES)
        if self.options is not None and not isinstance(self.options, HelloOptions):
            raise ProtocolError("HELLO options must be HelloOptions", ErrorCode.BAD_FIELD)

    def serialize(self) -> bytes:
        fields = [MsgType.HELLO, self.version, self.room, self.name, self.roles,
                  self.model_id, self.token]
        if self.options is not None:
            fields.append(self.options.to_map())
        return _pack(fields)


@dataclass(frozen=True)
class Kick:
    """Client (host role) -> hub: remove participant ``participant_id`` from the room."""

    participant_id: int

    def __post_init__(self) -> None:
        check_int(self.participant_id, "participant id", 1, MAX_ID)

    def serialize(self) -> bytes:
        return _pack([MsgType.KICK, self.participant_id])


NOTICE_ASKS = ("notice", "end", "readmit")     # what a host may send in a NOTICE
# What the hub sends: to the room ("notice", "end", "recorded", "unrecorded"), to one connection
# ("expiring"), to the room's hosts ("removed", "readmitted": a name).
NOTICE_KINDS = ("notice", "end", "recorded", "unrecorded", "expiring", "removed", "readmitted")
NOTICE_NAMED = ("readmit", "removed", "readmitted")     # kinds whose text is a name
NOTICE_EMPTY = ("end", "unrecorded")                   # kinds whose text may be empty
CLASS_ENDED = "the class has ended"  # the hub's NOTICE "end" text, and its close reason
REMOVED = "removed by the host"      # a KICK's close reason; a barred HELLO's ERROR AUTH


def _check_notice(kind: Any, text: Any, kinds: tuple[str, ...]) -> None:
    if kind not in kinds:
        raise ProtocolError(f"NOTICE kind must be one of {', '.join(kinds)}", ErrorCode.BAD_FIELD)
    if kind in NOTICE_NAMED:
        check_name(text)
    else:
        check_text(text, "NOTICE text", MAX_NOTICE_BYTES, empty=kind in NOTICE_EMPTY)


@dataclass(frozen=True)
class Notice:
    """Client (host role) -> hub: ``kind`` "notice", a one-line ``text`` (1..200 bytes, no
    control characters) for everyone in the room; "end" (text empty): the class is over;
    "readmit" (``text`` a name): a participant a KICK removed may join again."""

    kind: str
    text: str = ""

    def __post_init__(self) -> None:
        _check_notice(self.kind, self.text, NOTICE_ASKS)
        if self.kind == "end" and self.text:       # the hub's words end the class, not these
            raise ProtocolError('NOTICE "end" carries no text', ErrorCode.BAD_FIELD)

    def serialize(self) -> bytes:
        return _pack([MsgType.NOTICE, self.kind, self.text])


@dataclass(frozen=True)
class HubNotice:
    """Hub -> every connection of a room: ``kind`` "notice" (a host's ``text``), "end" (text
    "the class has ended"; the close follows), "recorded" (text: the recorder's name),
    "unrecorded" (no recorder any more; text empty); to one connection "expiring" (its token
    expires soon: the text says when); to the room's hosts "removed" and "readmitted" (text: a
    name barred from the room, or no longer)."""

    kind: str
    text: str = ""

    def __post_init__(self) -> None:
        _check_notice(self.kind, self.text, NOTICE_KINDS)

    def serialize(self) -> bytes:
        return _pack([MsgType.HUB_NOTICE, self.kind, self.text])


@dataclass(frozen=True)
class Point:
    """Client -> hub: the sender's latest point, ``q`` = 2 or 3 quantised bytes (0..254)."""

    q: bytes

    def __post_init__(self) -> None:
        check_q(self.q)

    def serialize(self) -> bytes:
        return _pack(self.q)

    @classmethod
    def of(cls, *coords: float) -> Point:
        return cls(quantise(coords))


@dataclass(frozen=True)
class Welcome:
    """Hub -> client, answer to HELLO."""

    epoch: int               # random per hub start (u32)
    participant_id: int      # 0 for a connection without the send role
    model_id: str
    dims: int
    tick_hz: float
    stale_after: float       # seconds of silence before a participant is marked stale
    version: int = PROTOCOL_VERSION
    options: WelcomeOptions | None = None   # None: the 8-element WELCOME

    def __post_init__(self) -> None:
        check_version(self.version)
        check_int(self.epoch, "epoch", 0, 2**32 - 1)
        check_int(self.participant_id, "participant id", 0, MAX_ID)
        check_text(self.model_id, "model_id", MAX_MODEL_ID_BYTES)
        check_int(self.dims, "dims", 2, 3)
        check_num(self.tick_hz, "tick_hz", 0.1, 1000.0)
        check_num(self.stale_after, "stale_after", 0.0, 86400.0)
        if self.options is not None and not isinstance(self.options, WelcomeOptions):
            raise ProtocolError("WELCOME options must be WelcomeOptions", ErrorCode.BAD_FIELD)

    def serialize(self) -> bytes:
        fields = [MsgType.WELCOME, self.version, self.epoch, self.participant_id,
                  self.model_id, self.dims, self.tick_hz, self.stale_after]
        if self.options is not None:
            fields.append(self.options.to_map())
        return _pack(fields)


@dataclass(frozen=True, eq=False)
class Frame:
    """Hub -> viewer, once per tick with what changed (or a full snapshot).

    ``points`` holds records of ``record_dtype(dims)``; apply in order: joins, points, stale,
    leaves. A point also clears its participant's stale mark.
    """

    tick: int
    flags: int
    points: bytes
    joins: tuple[tuple[int, str], ...] = ()
    leaves: tuple[int, ...] = ()
    stale: tuple[int, ...] = ()
    watchers: int = 0

    def __post_init__(self) -> None:
        check_int(self.tick, "tick", 0, 2**63 - 1)
        check_int(self.flags, "flags", 0, 255)
        check_bin(self.points, "FRAME points")
        joins = tuple((check_int(pid, "join id", 1, MAX_ID), check_name(name))
                      for pid, name in self.joins)
        if joins != self.joins:         # a name is relayed in NFC only (names.py)
            object.__setattr__(self, "joins", joins)
        check_ids(self.leaves, "leave")
        check_ids(self.stale, "stale")
        check_int(self.watchers, "watchers", 0, 2**31 - 1)

    @property
    def full(self) -> bool:
        return bool(self.flags & FLAG_FULL)

    def records(self, dims: int) -> NDArray[Any]:
        return np.frombuffer(self.points, dtype=record_dtype(dims))

    def serialize(self) -> bytes:
        joins: list[Any] = []
        for pid, name in self.joins:
            joins += (pid, name)
        return _pack([MsgType.FRAME, self.tick, self.flags, self.points, joins,
                      list(self.leaves), list(self.stale), self.watchers])


@dataclass(frozen=True)
class ModelMsg:
    """Hub -> viewer whose HELLO named another model: the room's weights file."""

    model_id: str
    weights: bytes

    def __post_init__(self) -> None:
        check_text(self.model_id, "model_id", MAX_MODEL_ID_BYTES)
        check_bin(self.weights, "MODEL weights")

    def serialize(self) -> bytes:
        return _pack([MsgType.MODEL, self.model_id, self.weights])


@dataclass(frozen=True)
class Status:
    """Hub -> send-only connection, when the room's counts change."""

    watchers: int
    participants: int

    def __post_init__(self) -> None:
        check_int(self.watchers, "watchers", 0, 2**31 - 1)
        check_int(self.participants, "participants", 0, 2**31 - 1)

    def serialize(self) -> bytes:
        return _pack([MsgType.STATUS, self.watchers, self.participants])


@dataclass(frozen=True)
class RateMsg:
    """Hub -> viewer that asked (HELLO options ``rate``): the frames a second its link gets."""

    frames_per_s: float

    def __post_init__(self) -> None:
        check_num(self.frames_per_s, "frames_per_s", 0.1, 1000.0)

    def serialize(self) -> bytes:
        return _pack([MsgType.RATE, float(self.frames_per_s)])


@dataclass(frozen=True)
class ErrorMsg:
    """Hub -> client: a message was refused (``code`` from ErrorCode). The hub sends at most
    ``MAX_TEXT_BYTES`` of ``text``, cut at a character boundary."""

    code: int
    text: str = field(default="")

    def __post_init__(self) -> None:
        check_int(self.code, "code", 0, 65535)
        check_text(self.text, "text", MAX_ERROR_TEXT_BYTES, empty=True, controls=True)

    def serialize(self) -> bytes:
        text = self.text.encode()[:MAX_TEXT_BYTES].decode("utf-8", "ignore")
        return _pack([MsgType.ERROR, self.code, text])


@dataclass(frozen=True)
class Subscribe:
    """Viewer -> hub: the participants it shows, and so the points it gets: a ``window`` of
    ``count`` seats from ``offset`` in the room's seat order (name order, as the grids seat
    people) and a list of ``ids``; both empty: none (the room's SUMMARY only)."""

    offset: int = 0
    count: int = 0
    ids: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        check_int(self.offset, "offset", 0, MAX_ID)
        check_int(self.count, "count", 0, MAX_WINDOW)
        ids = check_ids(self.ids, "subscribe")
        if len(ids) > MAX_SUBSCRIBE_IDS:
            raise ProtocolError(f"SUBSCRIBE names at most {MAX_SUBSCRIBE_IDS} ids",
                                ErrorCode.TOO_LARGE)
        if ids != self.ids:
            object.__setattr__(self, "ids", ids)

    def serialize(self) -> bytes:
        return _pack([MsgType.SUBSCRIBE, self.offset, self.count, list(self.ids)])


@dataclass(frozen=True)
class MembersAsk:
    """Viewer -> hub: a page of the members of region ``region`` (an index into SUMMARY's
    labels), ``count`` of them from ``offset`` in seat order."""

    region: int
    offset: int = 0
    count: int = MAX_MEMBERS_PAGE

    def __post_init__(self) -> None:
        check_int(self.region, "region", 0, MAX_REGIONS - 1)
        check_int(self.offset, "offset", 0, MAX_ID)
        check_int(self.count, "count", 1, MAX_MEMBERS_PAGE)

    def serialize(self) -> bytes:
        return _pack([MsgType.MEMBERS_ASK, self.region, self.offset, self.count])


MAX_AGE_S = 0xFFFFFFFF      # ENTERED's seconds: a uint32


@dataclass(frozen=True)
class Entered:
    """Hub -> viewer that asked (HELLO option ``entered``), after its snapshot: for each
    participant the hub knows, the whole seconds since it entered the region it is in."""

    entries: tuple[tuple[int, int], ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.entries, tuple):
            raise ProtocolError("ENTERED entries must be a tuple", ErrorCode.BAD_FIELD)
        for entry in self.entries:
            if not (isinstance(entry, tuple) and len(entry) == 2):
                raise ProtocolError("ENTERED entries are (id, seconds)", ErrorCode.BAD_FIELD)
            check_int(entry[0], "entered id", 1, MAX_ID)
            check_int(entry[1], "entered seconds", 0, MAX_AGE_S)

    def serialize(self) -> bytes:
        flat: list[int] = []
        for pid, age in self.entries:
            flat += (pid, age)
        return _pack([MsgType.ENTERED, flat])


@dataclass(frozen=True)
class Members:
    """Hub -> viewer, the answer to a MEMBERS request: of the ``total`` active participants
    in region ``region``, the page from ``offset`` in seat order as (id, name) pairs."""

    region: int
    offset: int
    total: int
    members: tuple[tuple[int, str], ...] = ()

    def __post_init__(self) -> None:
        check_int(self.region, "region", 0, MAX_REGIONS - 1)
        check_int(self.offset, "offset", 0, MAX_ID)
        check_int(self.total, "total", 0, MAX_ID)
        if len(self.members) > MAX_MEMBERS_PAGE:
            raise ProtocolError(f"MEMBERS holds at most {MAX_MEMBERS_PAGE}", ErrorCode.BAD_FIELD)
        members = tuple((check_int(pid, "member id", 1, MAX_ID), check_name(name))
                        for pid, name in self.members)
        if members != self.members:
            object.__setattr__(self, "members", members)

    def serialize(self) -> bytes:
        flat: list[Any] = []
        for pid, name in self.members:
            flat += (pid, name)
        return _pack([MsgType.MEMBERS, self.region, self.offset, self.total, flat])


@dataclass(frozen=True)
class Summary:
    """Hub -> viewer, at most once a second when it changed: the whole room at a glance.

    ``participants`` senders room-wide, ``quiet`` of them stale; ``counts`` the active ones per
    region (``labels``); ``mean`` and ``spread`` (the standard deviation) per axis of the active
    points, quantised as coordinates (``spread``: ``round(sd * 254)``); ``grid`` a
    ``SUMMARY_GRID`` x ``SUMMARY_GRID`` density of the first two axes, row 0 at y = -1, each
    byte the cell's count scaled to the fullest cell's 255 (a cell with anyone is at least 1).
    """

    tick: int
    participants: int
    quiet: int
    labels: tuple[str, ...]
    counts: tuple[int, ...]
    mean: bytes
    spread: bytes
    grid: bytes

    def __post_init__(self) -> None:
        check_int(self.tick, "tick", 0, 2**63 - 1)
        check_int(self.participants, "participants", 0, 2**31 - 1)
        check_int(self.quiet, "quiet", 0, self.participants)
        if not isinstance(self.labels, tuple) or not 1 <= len(self.labels) <= MAX_REGIONS:
            raise ProtocolError(f"SUMMARY has 1 to {MAX_REGIONS} labels", ErrorCode.BAD_FIELD)
        for label in self.labels:
            check_text(label, "label", MAX_NAME_BYTES)
        if not isinstance(self.counts, tuple) or len(self.counts) != len(self.labels):
            raise ProtocolError("SUMMARY has one count per label", ErrorCode.BAD_FIELD)
        for c in self.counts:
            check_int(c, "count", 0, self.participants)
        if sum(self.counts) > self.participants - self.quiet:
            raise ProtocolError("SUMMARY counts more than its active participants",
                                ErrorCode.BAD_FIELD)
        check_q(self.mean)
        check_q(self.spread, len(self.mean))
        check_bin(self.grid, "SUMMARY grid")
        if len(self.grid) != SUMMARY_GRID * SUMMARY_GRID:
            raise ProtocolError(f"SUMMARY grid must be {SUMMARY_GRID * SUMMARY_GRID} bytes",
                                ErrorCode.BAD_FIELD)

    @property
    def active(self) -> int:
        return self.participants - self.quiet

    def density(self) -> NDArray[np.uint8]:
        """The grid as ``(SUMMARY_GRID, SUMMARY_GRID)`` bytes, rows y from -1."""
        return np.frombuffer(self.grid, dtype=np.uint8).reshape(SUMMARY_GRID, SUMMARY_GRID)

    def serialize(self) -> bytes:
        return _pack([MsgType.SUMMARY, self.tick, self.participants, self.quiet,
                      list(self.labels), list(self.counts), self.mean, self.spread, self.grid])


ClientMessage = Hello | Point | Kick | Subscribe | MembersAsk | Notice
HubMessage = (Welcome | Frame | ModelMsg | Status | ErrorMsg | RateMsg | Summary | Members
              | HubNotice | Entered)
