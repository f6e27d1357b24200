"""Protocol v1 constants: limits, message types, error and close codes, quantisation."""

from __future__ import annotations

import enum
from typing import Any

import numpy as np
from numpy.typing import NDArray

PROTOCOL_VERSION = 1

# Limits (documented in protocol.md).
MAX_CLIENT_MESSAGE_BYTES = 2048     # largest frame a client may send the hub
MAX_HUB_MESSAGE_BYTES = 4 << 20     # largest frame a hub sends (a 5000-person snapshot ~ 0.2 MB)
MAX_NAME_BYTES = 64                 # participant name, UTF-8 bytes
MAX_ROOM_BYTES = 64                 # room name, UTF-8 bytes
MAX_MODEL_ID_BYTES = 64
MAX_TOKEN_BYTES = 1024
RESUME_SECRET_BYTES = 16            # a resume secret (HELLO and WELCOME options)
MAX_TEXT_BYTES = 200                # an ERROR's text, as the hub sends it
MAX_NOTICE_BYTES = 200              # a NOTICE's text (a host's one line, a recorder's name)
MAX_ID = 0xFFFF                     # participant ids are 1..65535
Q_MAX = 254                         # quantised coordinates are 0..254; 127 is 0.0

ROLE_SEND = 1
ROLE_VIEW = 2
ROLES_ALL = ROLE_SEND | ROLE_VIEW
FLAG_FULL = 1                       # FRAME flag: a full snapshot, replace your table
MAX_WINDOW = 1000                   # SUBSCRIBE: participants in a window of the seat order
MAX_SUBSCRIBE_IDS = 300             # SUBSCRIBE: ids in its list
MAX_MEMBERS_PAGE = 200              # MEMBERS: members in one page of the answer
MAX_REGIONS = 16                    # SUMMARY: regions it counts
SUMMARY_GRID = 8                    # SUMMARY: density grid cells per axis over [-1, 1]


class MsgType(enum.IntEnum):
    HELLO = 1
    KICK = 2
    SUBSCRIBE = 3
    MEMBERS_ASK = 4
    NOTICE = 5          # a host's: a one-line notice to the room, or the end of the class
    WELCOME = 16
    FRAME = 17
    MODEL = 18
    STATUS = 19
    ERROR = 20
    RATE = 21
    SUMMARY = 22
    MEMBERS = 23
    HUB_NOTICE = 24     # to every connection of a room: a notice, the end, who records
    ENTERED = 25        # to a viewer that asked: when each participant entered its region


class ErrorCode(enum.IntEnum):
    MALFORMED = 1       # not msgpack, trailing bytes, not binary, fragmented, wrong shape
    UNKNOWN_TYPE = 2    # message type not in this version
    BAD_FIELD = 3       # a field has the wrong type or is out of range
    BAD_STATE = 4       # message not allowed in the connection's state
    VERSION = 5         # protocol version not supported
    TOO_LARGE = 6       # message over the size limit
    RATE = 7            # too many messages (points, pings or invalid messages)
    AUTH = 8            # not allowed
    FULL = 9            # hub or room full
    NOT_SENDER = 10     # a POINT from a connection without the send role
    INTERNAL = 11       # the hub failed; details are in its log only


class CloseCode(enum.IntEnum):
    NORMAL = 1000
    GOING_AWAY = 1001           # hub shutting down
    PROTOCOL_ERROR = 1002       # a refused first message (bad HELLO, or not a HELLO)
    POLICY = 1008               # auth failure, too many invalid messages, floods, kicked
    TOO_BIG = 1009              # frame over MAX_CLIENT_MESSAGE_BYTES
    INTERNAL = 1011
    SERVICE_RESTART = 1012      # the hub is draining or restarting: reconnect now, with jitter
    TRY_AGAIN = 1013            # hub or room full
    STALLED = 4000              # client -> hub: dropping a silent link; not a leave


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
