"""A HELLO accepted by a hub in a cluster: the id comes from Redis, so joining awaits.

Messages the client sends meanwhile wait in the session's short bounded list and are handled,
in order, once it has joined. Every way out frees what was taken: an admitted id whose
connection went first is given back to the room.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

from ...errors import WireError
from ...protocol import ROLE_VIEW, CloseCode, ConnState, ErrorCode, ErrorMsg, Hello

if TYPE_CHECKING:
    from ..auth import Claims
    from ..session import Session

log = logging.getLogger("emolink.hub")


async def cluster_join(session: Session, hello: Hello, claims: Claims | None) -> None:
    """Admit ``hello`` room-wide, load the room for a viewer, then join as a local hub would."""
    hub = session.hub
    cluster = hub.cluster
    assert cluster is not None
    pid = 0
    room = None
    try:
        room = hub.room_for(hello.room)
        room.joining += 1           # the room is not released while this join is under way
        try:
            pid = await cluster.admit(hello)
            if hello.roles & ROLE_VIEW:
                await cluster.link(room)
        finally:
            room.joining -= 1
        if session.state is not ConnState.CONNECTED:
            cluster.abandon(hello.room, pid)
            hub.release_room(room)
            return
        session._join(hello, claims, pid or None)
    except WireError as exc:
        cluster.abandon(hello.room, pid)
        if room is not None:
            hub.release_room(room)
        session._early = None
        session._refused(exc)
        return
    except Exception:
        log.exception("internal error joining through the cluster (%s)", session.who)
        cluster.abandon(hello.room, pid)
        session.close(CloseCode.INTERNAL, "internal error",
                      ErrorMsg(ErrorCode.INTERNAL, "internal error"))
        return
    early, session._early = session._early or [], None
    for data in early:
        if not session.joined:
            break
        session.message(data)
