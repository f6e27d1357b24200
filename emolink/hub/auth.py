"""Room tokens: signed (HS256, PyJWT) claims of room, name, role and expiry. Pure: no I/O.

A private hub (``emolink hub --secret S``) admits a connection only with a token it signed:
the token names the room, the participant's name and role, and expires. Identity comes from the
token, never from the HELLO: the name shown to others is the token's, and the HELLO may ask for
no more roles than the token grants.

A *class* token (``role: "class"``, ``max: N``) is one link for a whole class: it grants sending
in its room, each student chooses a name within the HELLO rules (``Claims.for_name``), each
name is its own seat, and at most ``N`` names hold a seat at once, live or held for a resume
(the directory counts them: ``directory.HubDirectory``). A name another seat of the room holds
is refused, and a seated name is taken back only with its seat's resume secret.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import jwt

from ..errors import AuthError, ProtocolError
from ..protocol import (
    MAX_ROOM_BYTES,
    ROLE_SEND,
    ROLE_VIEW,
    ErrorCode,
    check_text,
)
from ..protocol.names import check_name

ALGORITHM = "HS256"
DEFAULT_TTL_S = 3600
MIN_SECRET_BYTES = 32             # what HS256 needs (RFC 7518 3.2)
SECRET_ENV = "EMOLINK_SECRET"
ROLE_HOST = 4                    # may also remove participants (KICK)

ROLES = {"sender": ROLE_SEND, "viewer": ROLE_VIEW, "host": ROLE_SEND | ROLE_VIEW | ROLE_HOST}
CLASS_ROLE = "class"             # one link for a class: students choose their names
MAX_CLASS_SEATS = 5000           # as the hub's --max-participants default
SEAT_SEPARATOR = "\n"            # a class seat is "token\nname" (neither may hold a newline)


@dataclass(frozen=True)
class Claims:
    """What a valid token grants."""

    room: str
    name: str
    roles: int
    expires: float                  # unix time, seconds
    token: str = ""                 # the token itself: one connection per token at a time
    max_seats: int = 0              # a class token: how many names may hold a seat; else 0

    @property
    def chooses_name(self) -> bool:
        return self.max_seats > 0

    def for_name(self, name: str) -> Claims:
        """The claims of a HELLO naming ``name``: a class token's student, with the name and
        a seat of its own (``token``); any other token keeps its own name and seat."""
        if not self.chooses_name:
            return self
        try:
            name = check_name(name)
        except ProtocolError as exc:    # the rule's own words: the join page shows them
            raise AuthError(str(exc), ErrorCode.AUTH) from None
        return replace(self, name=name, token=self.token + SEAT_SEPARATOR + name)


def check_secret(secret: str) -> str:
    if len(secret.encode()) < MIN_SECRET_BYTES:
        raise AuthError(f"the secret must be at least {MIN_SECRET_BYTES} bytes", ErrorCode.AUTH)
    return secret


def mint_token(secret: str, room: str, name: str, role: str, ttl: float = DEFAULT_TTL_S,
               now: float | None = None) -> str:
    """A token for ``name`` in ``room`` with ``role`` (sender, viewer or host)."""
    if role not in ROLES:
        raise AuthError(f"role must be one of {', '.join(ROLES)}", ErrorCode.AUTH)
    try:
        check_text(room, "room", MAX_ROOM_BYTES)
        name = check_name(name)
    except ProtocolError as exc:
        raise AuthError(str(exc), ErrorCode.AUTH) from None
    issued = time.time() if now is None else now
    claims = {"room": room, "name": name, "role": role, "iat": int(issued),
              "exp": int(issued + ttl)}
    return jwt.encode(claims, check_secret(secret), algorithm=ALGORITHM)


def mint_class_token(secret: str, room: str, max_seats: int, ttl: float = DEFAULT_TTL_S,
                     now: float | None = None) -> str:
    """One token for a class in ``room``: each holder chooses a name; ``max_seats`` at once."""
    if not 1 <= max_seats <= MAX_CLASS_SEATS:
        raise AuthError(f"a class token admits 1 to {MAX_CLASS_SEATS} students",
                        ErrorCode.AUTH)
    try:
        check_text(room, "room", MAX_ROOM_BYTES)
    except ProtocolError as exc:
        raise AuthError(str(exc), ErrorCode.AUTH) from None
    issued = time.time() if now is None else now
    claims = {"room": room, "name": "", "role": CLASS_ROLE, "max": int(max_seats),
              "iat": int(issued), "exp": int(issued + ttl)}
    return jwt.encode(claims, check_secret(secret), algorithm=ALGORITHM)


def verify_token(secret: str, token: str | None, now: float | None = None) -> Claims:
    """Claims of a valid token unexpired at ``now`` (unix seconds; None: the wall clock);
    AuthError with a fixed, safe text otherwise. The time is ours to give: PyJWT checks the
    signature and the claims' presence, and this function checks the times against ``now``."""
    if not token:
        raise AuthError("this hub needs a token", ErrorCode.AUTH)
    try:
        options = {"require": ["exp", "room", "name", "role"], "verify_exp": False,
                   "verify_nbf": False, "verify_iat": False}
        data = jwt.decode(token, secret, algorithms=[ALGORITHM], options=options)  # type: ignore[arg-type]
    except jwt.PyJWTError:
        # Never echo why: the detail could help forge one.
        raise AuthError("invalid token", ErrorCode.AUTH) from None
    now = time.time() if now is None else now
    exp, nbf = data.get("exp"), data.get("nbf", float("-inf"))
    if not isinstance(exp, int | float) or not isinstance(nbf, int | float) \
            or isinstance(exp, bool) or now < nbf:
        raise AuthError("invalid token", ErrorCode.AUTH)
    if now >= exp:                          # (PyJWT's rule: expired at exp itself)
        raise AuthError("token expired", ErrorCode.AUTH)
    room, name, role = data.get("room"), data.get("name"), data.get("role")
    if role == CLASS_ROLE:
        return _class_claims(data, token)
    try:
        # Exactly the HELLO rules (names.py: NFC, bytes, no controls, nothing invisible): a
        # name the hub could not send in
        # a FRAME is never admitted, however validly it was signed.
        room = check_text(room, "room", MAX_ROOM_BYTES)
        name = check_name(name)
    except ProtocolError:
        raise AuthError("invalid token: its room or name breaks the protocol's rules",
                        ErrorCode.AUTH) from None
    if not isinstance(role, str) or role not in ROLES or type(data["exp"]) not in (int, float):
        raise AuthError("invalid token", ErrorCode.AUTH)
    return Claims(room=room, name=name, roles=ROLES[role], expires=float(data["exp"]),
                  token=token)


def _class_claims(data: dict[str, object], token: str) -> Claims:
    """The claims of a verified class token (its name is chosen later, ``for_name``)."""
    room, seats = data.get("room"), data.get("max")
    try:
        room = check_text(room, "room", MAX_ROOM_BYTES)
    except ProtocolError:
        raise AuthError("invalid token: its room breaks the protocol's rules",
                        ErrorCode.AUTH) from None
    if type(seats) is not int or not 1 <= seats <= MAX_CLASS_SEATS or data.get("name") != "" \
            or type(data["exp"]) not in (int, float):
        raise AuthError("invalid token", ErrorCode.AUTH)
    return Claims(room=room, name="", roles=ROLE_SEND, expires=float(data["exp"]),  # type: ignore[arg-type]
                  token=token, max_seats=seats)


def admit(claims: Claims, room: str, roles: int) -> None:
    """Refuse a HELLO asking for another room or for roles the token does not grant."""
    if claims.room != room:
        raise AuthError("token is for another room", ErrorCode.AUTH)
    if roles & ~claims.roles:
        raise AuthError("role not allowed by the token", ErrorCode.AUTH)
