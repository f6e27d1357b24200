"""The emolink wire protocol, version 1: a pure codec (no I/O). protocol.md is its spec.

Every websocket message is one binary frame holding one msgpack value:

* a client's POINT is a bare msgpack ``bin`` of ``dims`` bytes (quantised coordinates);
* every other message is a msgpack array whose first element is the message type.

``parse_client`` and ``parse_hub`` are the only places bytes become messages; anything they do
not accept raises a ``ProtocolError`` whose ``code`` is one of ``ErrorCode`` — never another
exception type. ``serialize`` is the only way back.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any

import msgpack
import numpy as np
from numpy.typing import NDArray

from .errors import ProtocolError

PROTOCOL_VERSION = 1

# Limits (documented in protocol.md).
MAX_CLIENT_MESSAGE_BYTES = 2048     # largest frame a client may send the hub
MAX_HUB_MESSAGE_BYTES = 4 << 20     # largest frame a hub sends (a 5000-person snapshot ~ 0.2 MB)
MAX_NAME_BYTES = 64                 # participant name, UTF-8
MAX_ROOM_BYTES = 64                 # room name, UTF-8
MAX_TOKEN_BYTES = 1024
MAX_TEXT_BYTES = 200                # an ERROR's text
MAX_ID = 0xFFFF                     # participant ids are 1..65535
Q_MAX = 254                         # quantised coordinates are 0..254; 127 is 0.0

ROLE_SEND = 1
ROLE_VIEW = 2
ROLES_ALL = ROLE_SEND | ROLE_VIEW
FLAG_FULL = 1                       # FRAME flag: a full snapshot, replace your table


class MsgType(enum.IntEnum):
    HELLO = 1
    KICK = 2
    WELCOME = 16
    FRAME = 17
    MODEL = 18
    STATUS = 19
    ERROR = 20


class ErrorCode(enum.IntEnum):
    MALFORMED = 1       # not msgpack, trailing bytes, not binary, wrong shape
    UNKNOWN_TYPE = 2    # message type not in this version
    BAD_FIELD = 3       # a field has the wrong type or is out of range
    BAD_STATE = 4       # message not allowed in the connection's state
    VERSION = 5         # protocol version not supported
    TOO_LARGE = 6       # message over the size limit
    RATE = 7            # too many messages
    AUTH = 8            # not allowed
    FULL = 9            # hub or room full
    NOT_SENDER = 10     # a POINT from a connection without the send role
    INTERNAL = 11       # the hub failed; details are in its log only


class CloseCode(enum.IntEnum):
    NORMAL = 1000
    GOING_AWAY = 1001           # hub shutting down
    PROTOCOL_ERROR = 1002       # a bad HELLO, or a message before HELLO
    POLICY = 1008               # too many bad messages, or auth failure
    TOO_BIG = 1009              # frame over MAX_CLIENT_MESSAGE_BYTES
    INTERNAL = 1011
    TRY_AGAIN = 1013            # hub or room full


def quantise(values: NDArray[np.floating] | list[float] | tuple[float, ...]) -> bytes:
    """Coordinates in [-1, 1] (clamped) -> bytes ``q = round((v + 1) * 127)``, 0..254."""
    arr = np.asarray(values, dtype=np.float64)
    if not np.isfinite(arr).all():
        raise ValueError("coordinates must be finite")
    return np.rint((np.clip(arr, -1.0, 1.0) + 1.0) * 127.0).astype(np.uint8).tobytes()


def dequantise(q: bytes | NDArray[np.uint8]) -> NDArray[np.float32]:
    """Quantised bytes (or a uint8 array) -> float32 coordinates ``v = q / 127 - 1``."""
    arr = np.frombuffer(q, dtype=np.uint8) if isinstance(q, bytes) else q
    return (arr.astype(np.float32) / np.float32(127.0) - np.float32(1.0))


def ws_frame_overhead(payload_len: int, masked: bool) -> int:
    """Bytes a websocket frame adds to a payload (RFC 6455): header, length, 4-byte mask."""
    length = 0 if payload_len < 126 else 2 if payload_len < 65536 else 8
    return 2 + length + (4 if masked else 0)


def record_dtype(dims: int) -> np.dtype[Any]:
    """One participant in a FRAME's points: id (u16, big-endian) then ``dims`` u8 coordinates."""
    return np.dtype([("id", ">u2"), ("q", "u1", (dims,))])


# -- messages ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Hello:
    """Client -> hub, first message: join ``room`` as ``name`` with ``roles``."""

    room: str
    name: str
    roles: int
    model_id: str | None = None      # the model the client already runs
    token: str | None = None
    version: int = PROTOCOL_VERSION

    def serialize(self) -> bytes:
        return _pack([MsgType.HELLO, self.version, self.room, self.name, self.roles,
                      self.model_id, self.token])


@dataclass(frozen=True)
class Kick:
    """Client (host role) -> hub: remove participant ``participant_id`` from the room."""

    participant_id: int

    def serialize(self) -> bytes:
        return _pack([MsgType.KICK, self.participant_id])


@dataclass(frozen=True)
class Point:
    """Client -> hub: the sender's latest point, ``q`` = ``dims`` quantised bytes."""

    q: bytes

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

    def serialize(self) -> bytes:
        return _pack([MsgType.WELCOME, self.version, self.epoch, self.participant_id,
                      self.model_id, self.dims, self.tick_hz, self.stale_after])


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

    def serialize(self) -> bytes:
        return _pack([MsgType.MODEL, self.model_id, self.weights])


@dataclass(frozen=True)
class Status:
    """Hub -> send-only connection, when the room's counts change."""

    watchers: int
    participants: int

    def serialize(self) -> bytes:
        return _pack([MsgType.STATUS, self.watchers, self.participants])


@dataclass(frozen=True)
class ErrorMsg:
    """Hub -> client: a message was refused (``code`` from ErrorCode)."""

    code: int
    text: str = field(default="")

    def serialize(self) -> bytes:
        return _pack([MsgType.ERROR, self.code, self.text[:MAX_TEXT_BYTES]])


ClientMessage = Hello | Point | Kick
HubMessage = Welcome | Frame | ModelMsg | Status | ErrorMsg


# -- the one place msgpack is called ------------------------------------------------------------


def _pack(value: Any) -> bytes:
    return msgpack.packb(value, use_bin_type=True)  # type: ignore[no-any-return]


def _unpack(data: bytes, limit: int) -> Any:
    if not isinstance(data, (bytes, bytearray)):
        raise ProtocolError("messages must be binary frames", ErrorCode.MALFORMED)
    if len(data) > limit:
        raise ProtocolError(f"message of {len(data)} bytes exceeds {limit}", ErrorCode.TOO_LARGE)
    try:
        return msgpack.unpackb(bytes(data), raw=False, strict_map_key=True)
    except Exception:  # msgpack raises several types; every one means "malformed"
        raise ProtocolError("not a single valid msgpack value", ErrorCode.MALFORMED) from None


# -- field checks ---------------------------------------------------------------------------------


def _int(v: Any, what: str, lo: int, hi: int) -> int:
    if type(v) is not int or not lo <= v <= hi:       # bool is not an int here
        raise ProtocolError(f"{what} must be an integer in [{lo}, {hi}]", ErrorCode.BAD_FIELD)
    return v


def _num(v: Any, what: str, lo: float, hi: float) -> float:
    if type(v) not in (int, float) or not math.isfinite(v) or not lo <= v <= hi:
        raise ProtocolError(f"{what} must be a finite number in [{lo}, {hi}]", ErrorCode.BAD_FIELD)
    return float(v)


def _text(v: Any, what: str, max_bytes: int, *, empty: bool = False) -> str:
    if not isinstance(v, str):
        raise ProtocolError(f"{what} must be a string", ErrorCode.BAD_FIELD)
    if len(v.encode()) > max_bytes or (not v and not empty):
        raise ProtocolError(f"{what} must be 1 to {max_bytes} bytes of UTF-8", ErrorCode.BAD_FIELD)
    if any(ord(c) < 32 or ord(c) == 127 for c in v):
        raise ProtocolError(f"{what} must not contain control characters", ErrorCode.BAD_FIELD)
    return v


def _opt_text(v: Any, what: str, max_bytes: int) -> str | None:
    return None if v is None else _text(v, what, max_bytes)


def _q(v: Any, dims: int | None) -> bytes:
    if not isinstance(v, bytes):
        raise ProtocolError("a point must be a msgpack bin", ErrorCode.BAD_FIELD)
    if len(v) not in (2, 3) or (dims is not None and len(v) != dims):
        want = dims if dims is not None else "2 or 3"
        raise ProtocolError(f"a point must have {want} coordinates", ErrorCode.BAD_FIELD)
    if max(v) > Q_MAX:
        raise ProtocolError(f"quantised coordinates must be 0..{Q_MAX}", ErrorCode.BAD_FIELD)
    return v


def _array(v: Any, length: int, what: str) -> list[Any]:
    if not isinstance(v, list) or len(v) != length:
        raise ProtocolError(f"{what} must be an array of {length} elements", ErrorCode.MALFORMED)
    return v


def _type_of(v: Any) -> int:
    if not isinstance(v, list) or not v:
        raise ProtocolError("a message must be a bin or a non-empty array", ErrorCode.MALFORMED)
    if type(v[0]) is not int or v[0] not in MsgType.__members__.values():
        raise ProtocolError("unknown message type", ErrorCode.UNKNOWN_TYPE)
    return int(v[0])


def _ids(v: Any, what: str) -> tuple[int, ...]:
    if not isinstance(v, list):
        raise ProtocolError(f"{what} must be an array", ErrorCode.BAD_FIELD)
    return tuple(_int(i, f"{what} id", 1, MAX_ID) for i in v)


# -- parsing ------------------------------------------------------------------------------------


def parse_client(data: bytes, dims: int | None = None) -> ClientMessage:
    """Bytes from a client -> Hello or Point. ``dims`` (if known) fixes a point's length."""
    # Fast path for the hub's hot loop: a valid POINT is exactly "c4 <dims> q..." (what the full
    # parse below would accept, decided without building msgpack objects).
    if (type(data) is bytes and 4 <= len(data) <= 5 and data[0] == 0xC4
            and data[1] == len(data) - 2 and (dims is None or data[1] == dims)
            and max(data[2:]) <= Q_MAX):
        return Point(data[2:])
    v = _unpack(data, MAX_CLIENT_MESSAGE_BYTES)
    if isinstance(v, bytes):
        return Point(_q(v, dims))
    kind = _type_of(v)
    if kind == MsgType.KICK:
        _, pid = _array(v, 2, "KICK")
        return Kick(_int(pid, "participant id", 1, MAX_ID))
    if kind != MsgType.HELLO:
        raise ProtocolError("clients send only HELLO, POINT and KICK", ErrorCode.UNKNOWN_TYPE)
    _, version, room, name, roles, model_id, token = _array(v, 7, "HELLO")
    version = _int(version, "version", 0, 255)
    if version != PROTOCOL_VERSION:
        raise ProtocolError(f"protocol version {version} not supported", ErrorCode.VERSION)
    return Hello(room=_text(room, "room", MAX_ROOM_BYTES),
                 name=_text(name, "name", MAX_NAME_BYTES),
                 roles=_int(roles, "roles", 1, ROLES_ALL),
                 model_id=_opt_text(model_id, "model_id", 64),
                 token=_opt_text(token, "token", MAX_TOKEN_BYTES))


def parse_hub(data: bytes, dims: int | None = None) -> HubMessage:
    """Bytes from a hub -> a hub message. ``dims`` is needed to check FRAME points."""
    v = _unpack(data, MAX_HUB_MESSAGE_BYTES)
    kind = _type_of(v)
    if kind == MsgType.WELCOME:
        _, version, epoch, pid, model_id, d, tick_hz, stale_after = _array(v, 8, "WELCOME")
        if _int(version, "version", 0, 255) != PROTOCOL_VERSION:
            raise ProtocolError(f"protocol version {version} not supported", ErrorCode.VERSION)
        return Welcome(epoch=_int(epoch, "epoch", 0, 2**32 - 1),
                       participant_id=_int(pid, "participant id", 0, MAX_ID),
                       model_id=_text(model_id, "model_id", 64),
                       dims=_int(d, "dims", 2, 3),
                       tick_hz=_num(tick_hz, "tick_hz", 0.1, 1000.0),
                       stale_after=_num(stale_after, "stale_after", 0.0, 86400.0))
    if kind == MsgType.FRAME:
        _, tick, flags, points, joins, leaves, stale, watchers = _array(v, 8, "FRAME")
        if not isinstance(points, bytes):
            raise ProtocolError("FRAME points must be a bin", ErrorCode.BAD_FIELD)
        if dims is not None:
            size = record_dtype(dims).itemsize
            recs = np.frombuffer(points, dtype=np.uint8)
            if len(points) % size or (len(points) and recs.reshape(-1, size)[:, 2:].max() > Q_MAX):
                raise ProtocolError("FRAME points are not whole valid records",
                                    ErrorCode.BAD_FIELD)
        if not isinstance(joins, list) or len(joins) % 2:
            raise ProtocolError("FRAME joins must be id, name pairs", ErrorCode.BAD_FIELD)
        pairs = tuple((_int(joins[i], "join id", 1, MAX_ID),
                       _text(joins[i + 1], "name", MAX_NAME_BYTES))
                      for i in range(0, len(joins), 2))
        return Frame(tick=_int(tick, "tick", 0, 2**63 - 1), flags=_int(flags, "flags", 0, 255),
                     points=points, joins=pairs, leaves=_ids(leaves, "leave"),
                     stale=_ids(stale, "stale"),
                     watchers=_int(watchers, "watchers", 0, 2**31 - 1))
    if kind == MsgType.MODEL:
        _, model_id, weights = _array(v, 3, "MODEL")
        if not isinstance(weights, bytes):
            raise ProtocolError("MODEL weights must be a bin", ErrorCode.BAD_FIELD)
        return ModelMsg(_text(model_id, "model_id", 64), weights)
    if kind == MsgType.STATUS:
        _, watchers, participants = _array(v, 3, "STATUS")
        return Status(_int(watchers, "watchers", 0, 2**31 - 1),
                      _int(participants, "participants", 0, 2**31 - 1))
    if kind == MsgType.ERROR:
        _, code, text = _array(v, 3, "ERROR")
        return ErrorMsg(_int(code, "code", 0, 65535), _text(text, "text", 1000, empty=True))
    raise ProtocolError("hubs do not send HELLO or KICK", ErrorCode.UNKNOWN_TYPE)


# -- the connection's life, as a table (h11 style) ------------------------------------------------


class ConnState(enum.Enum):
    CONNECTED = "connected"     # websocket open, no HELLO yet
    JOINED = "joined"           # HELLO accepted, WELCOME sent
    CLOSED = "closed"


TRANSITIONS: dict[tuple[ConnState, type], ConnState] = {
    (ConnState.CONNECTED, Hello): ConnState.JOINED,
    (ConnState.JOINED, Point): ConnState.JOINED,
    (ConnState.JOINED, Kick): ConnState.JOINED,
}


def next_state(state: ConnState, message: ClientMessage) -> ConnState:
    """The state after ``message``; a message the table lacks raises BAD_STATE."""
    try:
        return TRANSITIONS[(state, type(message))]
    except KeyError:
        raise ProtocolError(f"can't handle {type(message).__name__.upper()} in state "
                            f"{state.value}", ErrorCode.BAD_STATE) from None
