"""Field rules, shared by the message constructors and the parsers: each raises a
``ProtocolError`` with code BAD_FIELD naming the field, and never another exception type."""

from __future__ import annotations

import math
import re
from typing import Any

from ..errors import ProtocolError
from .constants import MAX_ID, Q_MAX, ErrorCode

# C0 controls, DEL and C1 controls: never in a name, room, id or token.
_CONTROL = re.compile("[\x00-\x1f\x7f-\x9f]")


def check_int(v: Any, what: str, lo: int, hi: int) -> int:
    if not isinstance(v, int) or isinstance(v, bool) or not lo <= v <= hi:   # nor is a bool
        raise ProtocolError(f"{what} must be an integer in [{lo}, {hi}]", ErrorCode.BAD_FIELD)
    return v


def check_num(v: Any, what: str, lo: float, hi: float) -> float:
    if type(v) not in (int, float) or not math.isfinite(v) or not lo <= v <= hi:
        raise ProtocolError(f"{what} must be a finite number in [{lo}, {hi}]", ErrorCode.BAD_FIELD)
    return float(v)


def check_text(v: Any, what: str, max_bytes: int, *, empty: bool = False,
               controls: bool = False) -> str:
    """A string of 1 (0 with ``empty``) to ``max_bytes`` bytes of valid UTF-8 (no lone
    surrogates), with no C0/C1 control characters unless ``controls``."""
    if not isinstance(v, str):
        raise ProtocolError(f"{what} must be a string", ErrorCode.BAD_FIELD)
    try:
        n = len(v.encode("utf-8"))
    except UnicodeEncodeError:
        raise ProtocolError(f"{what} must be valid UTF-8", ErrorCode.BAD_FIELD) from None
    if n > max_bytes or (n == 0 and not empty):
        raise ProtocolError(f"{what} must be {0 if empty else 1} to {max_bytes} bytes of UTF-8",
                            ErrorCode.BAD_FIELD)
    if not controls and _CONTROL.search(v):
        raise ProtocolError(f"{what} must not contain control characters", ErrorCode.BAD_FIELD)
    return v


def check_opt_text(v: Any, what: str, max_bytes: int) -> str | None:
    return None if v is None else check_text(v, what, max_bytes)


def check_q(v: Any, dims: int | None = None) -> bytes:
    """A point's quantised coordinates: a bin of 2 or 3 bytes (``dims`` if given), each <= 254."""
    if type(v) is not bytes:
        raise ProtocolError("a point must be a msgpack bin", ErrorCode.BAD_FIELD)
    if len(v) not in (2, 3) or (dims is not None and len(v) != dims):
        want = dims if dims is not None else "2 or 3"
        raise ProtocolError(f"a point must have {want} coordinates", ErrorCode.BAD_FIELD)
    if max(v) > Q_MAX:
        raise ProtocolError(f"quantised coordinates must be 0..{Q_MAX}", ErrorCode.BAD_FIELD)
    return v


def check_ids(v: Any, what: str) -> tuple[int, ...]:
    if not isinstance(v, (list, tuple)):
        raise ProtocolError(f"{what} must be an array", ErrorCode.BAD_FIELD)
    return tuple(check_int(i, f"{what} id", 1, MAX_ID) for i in v)


def check_bin(v: Any, what: str) -> bytes:
    if type(v) is not bytes:
        raise ProtocolError(f"{what} must be a bin", ErrorCode.BAD_FIELD)
    return v
