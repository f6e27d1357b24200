"""Bytes -> messages: ``parse_client`` and ``parse_hub``, the only places bytes become messages,
and the connection's life as a table (h11 style).

Anything they do not accept raises a ``ProtocolError`` whose ``code`` is one of ``ErrorCode``,
never another exception type. Shapes (array lengths, message types) are checked here; field
rules are the message constructors' own.
"""

from __future__ import annotations

import enum
from typing import Any

import msgpack
import numpy as np

from ..errors import ProtocolError
from .constants import (
    MAX_CLIENT_MESSAGE_BYTES,
    MAX_HUB_MESSAGE_BYTES,
    MAX_ID,
    MAX_SUBSCRIBE_IDS,
    Q_MAX,
    ErrorCode,
    MsgType,
    record_dtype,
)
from .fields import check_bin, check_ids, check_int, check_q
from .messages import (
    ClientMessage,
    Entered,
    ErrorMsg,
    Frame,
    Hello,
    HelloOptions,
    HubMessage,
    HubNotice,
    Kick,
    Members,
    MembersAsk,
    ModelMsg,
    Notice,
    Point,
    RateMsg,
    Status,
    Subscribe,
    Summary,
    Welcome,
    WelcomeOptions,
)
from .names import check_name


def _unpack(data: bytes, limit: int) -> Any:
    if not isinstance(data, (bytes, bytearray)):
        raise ProtocolError("messages must be binary frames", ErrorCode.MALFORMED)
    if len(data) > limit:
        raise ProtocolError(f"message of {len(data)} bytes exceeds {limit}", ErrorCode.TOO_LARGE)
    try:
        return msgpack.unpackb(bytes(data), raw=False, strict_map_key=True)
    except Exception:  # msgpack raises several types; every one means "malformed"
        raise ProtocolError("not a single valid msgpack value", ErrorCode.MALFORMED) from None


def _array(v: Any, length: int, what: str) -> list[Any]:
    if not isinstance(v, list) or len(v) != length:
        raise ProtocolError(f"{what} must be an array of {length} elements", ErrorCode.MALFORMED)
    return v


def _array_of(v: Any, lengths: tuple[int, int], what: str) -> list[Any]:
    """An array of either length: a message whose newer form has an optional last element."""
    if not isinstance(v, list) or len(v) not in lengths:
        raise ProtocolError(f"{what} must be an array of {lengths[0]} or {lengths[1]} elements",
                            ErrorCode.MALFORMED)
    return v


def _options(v: list[Any], length: int, what: str) -> dict[str, Any] | None:
    """The optional options map after the first ``length`` elements: string keys only."""
    if len(v) == length:
        return None
    m = v[length]
    if not isinstance(m, dict) or not all(isinstance(k, str) for k in m):
        raise ProtocolError(f"{what} options must be a map with string keys",
                            ErrorCode.BAD_FIELD)
    return m


def _type_of(v: Any) -> int:
    if not isinstance(v, list) or not v:
        raise ProtocolError("a message must be a bin or a non-empty array", ErrorCode.MALFORMED)
    if type(v[0]) is not int or v[0] not in MsgType.__members__.values():
        raise ProtocolError("unknown message type", ErrorCode.UNKNOWN_TYPE)
    return int(v[0])


def parse_client(data: bytes, dims: int | None = None) -> ClientMessage:
    """Bytes from a client -> Hello, Point or Kick. ``dims`` (if known) fixes a point's length."""
    # Fast path for the hub's hot loop: a POINT is exactly "c4 <n> q..." (the constructor checks
    # the coordinates), decided without building msgpack objects.
    if (type(data) is bytes and 4 <= len(data) <= 5 and data[0] == 0xC4
            and data[1] == len(data) - 2 and (dims is None or data[1] == dims)):
        return Point(data[2:])
    v = _unpack(data, MAX_CLIENT_MESSAGE_BYTES)
    if isinstance(v, bytes):
        return Point(check_q(v, dims))
    kind = _type_of(v)
    if kind == MsgType.KICK:
        _, pid = _array(v, 2, "KICK")
        return Kick(pid)
    if kind == MsgType.SUBSCRIBE:
        _, offset, count, ids = _array(v, 4, "SUBSCRIBE")
        if isinstance(ids, list) and len(ids) > MAX_SUBSCRIBE_IDS:    # before reading them
            raise ProtocolError(f"SUBSCRIBE names at most {MAX_SUBSCRIBE_IDS} ids",
                                ErrorCode.TOO_LARGE)
        return Subscribe(offset, count, check_ids(ids, "subscribe"))
    if kind == MsgType.MEMBERS_ASK:
        _, region, offset, count = _array(v, 4, "MEMBERS")
        return MembersAsk(region, offset, count)
    if kind == MsgType.NOTICE:
        _, notice_kind, text = _array(v, 3, "NOTICE")
        return Notice(notice_kind, text)
    if kind != MsgType.HELLO:
        raise ProtocolError("clients send only HELLO, POINT, KICK, SUBSCRIBE, MEMBERS and NOTICE",
                            ErrorCode.UNKNOWN_TYPE)
    _, version, room, name, roles, model_id, token = _array_of(v, (7, 8), "HELLO")[:7]
    options = _options(v, 7, "HELLO")
    return Hello(room=room, name=name, roles=roles, model_id=model_id, token=token,
                 version=version,
                 options=None if options is None else HelloOptions.from_map(options))


def parse_hub(data: bytes, dims: int | None = None) -> HubMessage:
    """Bytes from a hub -> a hub message. ``dims`` is needed to check FRAME points."""
    v = _unpack(data, MAX_HUB_MESSAGE_BYTES)
    kind = _type_of(v)
    if kind == MsgType.WELCOME:
        _, version, epoch, pid, model_id, d, tick_hz, stale_after = \
            _array_of(v, (8, 9), "WELCOME")[:8]
        options = _options(v, 8, "WELCOME")
        return Welcome(epoch=epoch, participant_id=pid, model_id=model_id, dims=d,
                       tick_hz=tick_hz, stale_after=stale_after, version=version,
                       options=None if options is None else WelcomeOptions.from_map(options))
    if kind == MsgType.FRAME:
        _, tick, flags, points, joins, leaves, stale, watchers = _array(v, 8, "FRAME")
        check_bin(points, "FRAME points")
        if dims is not None:
            size = record_dtype(dims).itemsize
            recs = np.frombuffer(points, dtype=np.uint8)
            if len(points) % size or (len(points) and recs.reshape(-1, size)[:, 2:].max() > Q_MAX):
                raise ProtocolError("FRAME points are not whole valid records",
                                    ErrorCode.BAD_FIELD)
        if not isinstance(joins, list) or len(joins) % 2:
            raise ProtocolError("FRAME joins must be id, name pairs", ErrorCode.BAD_FIELD)
        pairs = tuple((check_int(joins[i], "join id", 1, MAX_ID),
                       check_name(joins[i + 1]))
                      for i in range(0, len(joins), 2))
        return Frame(tick=tick, flags=flags, points=points, joins=pairs,
                     leaves=check_ids(leaves, "leave"), stale=check_ids(stale, "stale"),
                     watchers=watchers)
    if kind == MsgType.MODEL:
        _, model_id, weights = _array(v, 3, "MODEL")
        return ModelMsg(model_id, weights)
    if kind == MsgType.STATUS:
        _, watchers, participants = _array(v, 3, "STATUS")
        return Status(watchers, participants)
    if kind == MsgType.ERROR:
        _, code, text = _array(v, 3, "ERROR")
        return ErrorMsg(code, text)
    if kind == MsgType.RATE:
        _, hz = _array(v, 2, "RATE")
        return RateMsg(hz)
    if kind == MsgType.SUMMARY:
        return _summary(v)
    if kind == MsgType.MEMBERS:
        _, region, offset, total, flat = _array(v, 5, "MEMBERS")
        if not isinstance(flat, list) or len(flat) % 2:
            raise ProtocolError("MEMBERS members must be id, name pairs", ErrorCode.BAD_FIELD)
        return Members(region, offset, total,
                       tuple((flat[i], flat[i + 1]) for i in range(0, len(flat), 2)))
    if kind == MsgType.HUB_NOTICE:
        _, notice_kind, text = _array(v, 3, "NOTICE")
        return HubNotice(notice_kind, text)
    if kind == MsgType.ENTERED:
        _, flat = _array(v, 2, "ENTERED")
        if not isinstance(flat, list) or len(flat) % 2:
            raise ProtocolError("ENTERED entries must be id, seconds pairs", ErrorCode.BAD_FIELD)
        return Entered(tuple(zip(flat[::2], flat[1::2], strict=True)))
    raise ProtocolError("hubs do not send HELLO, KICK, SUBSCRIBE or a host's NOTICE",
                        ErrorCode.UNKNOWN_TYPE)


def _summary(v: list[Any]) -> Summary:
    _, tick, participants, quiet, labels, counts, mean, spread, grid = _array(v, 9, "SUMMARY")
    if not isinstance(labels, list) or not isinstance(counts, list):
        raise ProtocolError("SUMMARY labels and counts must be arrays", ErrorCode.BAD_FIELD)
    return Summary(tick, participants, quiet, tuple(labels), tuple(counts), mean, spread, grid)


class ConnState(enum.Enum):
    CONNECTED = "connected"     # websocket open, no HELLO yet
    JOINED = "joined"           # HELLO accepted, WELCOME sent
    CLOSED = "closed"


TRANSITIONS: dict[tuple[ConnState, type], ConnState] = {
    (ConnState.CONNECTED, Hello): ConnState.JOINED,
    (ConnState.JOINED, Point): ConnState.JOINED,
    (ConnState.JOINED, Kick): ConnState.JOINED,
    (ConnState.JOINED, Subscribe): ConnState.JOINED,
    (ConnState.JOINED, MembersAsk): ConnState.JOINED,
    (ConnState.JOINED, Notice): ConnState.JOINED,
}


# What protocol.md calls the messages whose classes are named otherwise.
_WIRE_NAMES = {"MembersAsk": "MEMBERS", "ErrorMsg": "ERROR", "HubNotice": "NOTICE",
               "RateMsg": "RATE", "ModelMsg": "MODEL"}


def wire_name(message: object) -> str:
    """A message's name as protocol.md writes it (``MembersAsk`` -> "MEMBERS")."""
    name = type(message).__name__
    return _WIRE_NAMES.get(name, name.upper())


def next_state(state: ConnState, message: ClientMessage) -> ConnState:
    """The state after ``message``; a message the table lacks raises BAD_STATE."""
    try:
        return TRANSITIONS[(state, type(message))]
    except KeyError:
        raise ProtocolError(f"can't handle {wire_name(message)} in state "
                            f"{state.value}", ErrorCode.BAD_STATE) from None
