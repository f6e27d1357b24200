"""The events a session receives and the actions it returns (``session.py``): frozen values.

Events come from the shell (bytes parsed into messages, timers, the transport's end) or from the
hub (a tick found the viewer stuck, a drain, another connection's decision). Actions are what the
shell carries out; none of them is I/O done here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from ..errors import WireError
from ..protocol import Hello, MembersAsk, Subscribe

if TYPE_CHECKING:
    from .auth import Claims
    from .room import Room


class Event:
    """Base of everything a session receives."""

    __slots__ = ()


@dataclass(frozen=True, slots=True)
class Received(Event):
    """A whole binary message from the peer; ``allowed``: the point bucket's answer when the
    POINT fast path asked it already (``Session.point``), so a point takes once."""

    data: bytes
    allowed: bool | None = None


@dataclass(frozen=True, slots=True)
class Subscribed(Event):
    """A viewer's SUBSCRIBE, parsed (``Session._message`` hands it back to the table)."""

    msg: Subscribe


@dataclass(frozen=True, slots=True)
class MembersAsked(Event):
    """A viewer's MEMBERS request, parsed (handed back to the table as ``Subscribed``)."""

    msg: MembersAsk


@dataclass(frozen=True, slots=True)
class Refused(Event):
    """A message that is not one binary frame (a text frame, a fragmented one): MALFORMED."""

    why: str


@dataclass(frozen=True, slots=True)
class Broken(Event):
    """The peer broke the framing (RFC 6455): close with ``code`` (1002, 1007, 1009)."""

    code: int
    reason: str


@dataclass(frozen=True, slots=True)
class PingIn(Event):
    payload: bytes


@dataclass(frozen=True, slots=True)
class PongIn(Event):
    """A pong from the peer (an answer to our keepalive ping, or unsolicited)."""


@dataclass(frozen=True, slots=True)
class Fragment(Event):
    """A continuation frame of a fragmented message (the message itself is refused once)."""


@dataclass(frozen=True, slots=True)
class PeerClose(Event):
    """The peer's close frame."""

    code: int
    reason: str


@dataclass(frozen=True, slots=True)
class Lost(Event):
    """The transport is gone."""


@dataclass(frozen=True, slots=True)
class Overflow(Event):
    """The bytes queued for the peer passed their bound."""


@dataclass(frozen=True, slots=True)
class Deadline(Event):
    """The join deadline passed."""


@dataclass(frozen=True, slots=True)
class Expired(Event):
    """The connection's token expired."""


@dataclass(frozen=True, slots=True)
class Expiring(Event):
    """The connection's token expires in ``EXPIRY_WARNING_S``: it is warned (NOTICE)."""


@dataclass(frozen=True, slots=True)
class Admitted(Event):
    """The cluster admitted the HELLO room-wide with id ``pid`` (None: no id, as for a viewer,
    or on a single hub, whose room picks one at the join); ``resumed``:
    its resume secret took that participant's seat back; ``lingering``: from a connection still
    up on this hub (if the join fails, the seat stays that connection's: nothing to give back)."""

    pid: int | None
    resumed: bool = False
    lingering: bool = False


@dataclass(frozen=True, slots=True)
class AdmitFailed(Event):
    error: WireError


@dataclass(frozen=True, slots=True)
class Replaced(Event):
    """A newer connection presented this connection's token."""


@dataclass(frozen=True, slots=True)
class Resumed(Event):
    """This connection's participant goes on on a newer connection (a resume secret)."""


@dataclass(frozen=True, slots=True)
class Kicked(Event):
    """A host removed this participant."""


@dataclass(frozen=True, slots=True)
class Ended(Event):
    """A host ended the class: this connection gets NOTICE "end" and the close."""


@dataclass(frozen=True, slots=True)
class Noticed(Event):
    """A host's notice to the room: ``data``, the hub's NOTICE, goes to this connection."""

    data: bytes


@dataclass(frozen=True, slots=True)
class Stuck(Event):
    """A viewer blocked past its patience (the room's tick decided)."""


@dataclass(frozen=True, slots=True)
class Silent(Event):
    """The keepalive ping went unanswered (the hub's sweep decided)."""


@dataclass(frozen=True, slots=True)
class Restart(Event):
    """The hub drains: close with 1012."""


@dataclass(frozen=True, slots=True)
class Shutdown(Event):
    """The hub stops: close with 1001."""


class Action:
    """Base of everything a session asks the shell to do."""

    __slots__ = ()


@dataclass(frozen=True, slots=True)
class Send(Action):
    """Write one binary message."""

    data: bytes


@dataclass(frozen=True, slots=True)
class SendShared(Action):
    """Write one binary message made of ``body`` (a buffer shared with other connections,
    written as it is) and ``tail``."""

    body: bytes
    tail: bytes


@dataclass(frozen=True, slots=True)
class Pong(Action):
    payload: bytes


@dataclass(frozen=True, slots=True)
class Close(Action):
    """Write the close frame, then close well: half-close and linger until the peer's close
    frame or FIN (``peer_closed``: it has closed already, so close once flushed)."""

    code: int
    reason: str
    peer_closed: bool = False


@dataclass(frozen=True, slots=True)
class Abort(Action):
    """Drop the transport and whatever is queued for it."""


@dataclass(frozen=True, slots=True)
class StartTimer(Action):
    """Feed ``event`` back to this session after ``delay`` seconds (until it closes)."""

    event: Event
    delay: float


@dataclass(frozen=True, slots=True)
class Admit(Action):
    """Ask the cluster to admit ``hello`` room-wide; answer with Admitted or AdmitFailed."""

    hello: Hello
    claims: Claims | None


@dataclass(frozen=True, slots=True)
class Abandon(Action):
    """Give a room-wide id back: its connection went before it joined."""

    room: str
    pid: int


@dataclass(frozen=True, slots=True)
class Notify(Action):
    """Hand ``event`` to connection ``conn`` (a token's older holder, a kicked participant)."""

    conn: int
    event: Event


@dataclass(frozen=True, slots=True)
class Forward(Action):
    """Benchmark mode: send the room's changed point to every viewer now."""

    room: Room


@dataclass(frozen=True, slots=True)
class Failure(Action):
    """Our own bug: log ``error`` with its traceback (the peer gets INTERNAL, nothing more)."""

    error: BaseException
    where: str
