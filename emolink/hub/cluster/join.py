"""A HELLO accepted by a hub in a cluster: the id comes from Redis, so admission awaits.

The session waits in ADMITTING meanwhile (its messages held, bounded); ``cluster_admit``'s
answer goes back to it as ``Admitted`` or ``AdmitFailed``. A HELLO presenting a resume secret
takes its seat back first: from this hub if its old connection is still up here, else from Redis
(``Resumes.claim``: a seat held on any hub of the room); a secret that gets nothing is a plain
admission. The room is kept while the admission
is under way (``room.joining``), and an admitted id whose connection went first is given back
(the session answers ``Admitted`` with ``Abandon``), unless it was taken off a connection still
up here (``lingering``): that seat stays where it was.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ...protocol import ROLE_VIEW, Hello
from ..events import Admitted

if TYPE_CHECKING:
    from ..directory import HubDirectory
    from .backplane import Backplane


async def cluster_admit(cluster: Backplane, directory: HubDirectory, hello: Hello,
                        address: str | None = None) -> Admitted:
    """Admit ``hello`` (from ``address``: a new room counts against it) room-wide and load the
    room for a viewer: its id (0 for no send role), resumed if its secret took a seat back (on
    this hub or another). WireError if refused, with nothing left taken."""
    room = directory.room_for(hello.room, address)
    room.joining += 1           # the room is not released while this join is under way
    pid = lingering = directory.take_lingering(hello)   # still on its old connection here
    try:
        pid = pid or await cluster.claim(hello)
        resumed = bool(pid)
        if not pid:
            pid = await cluster.admit(hello)
        if hello.roles & ROLE_VIEW:
            await cluster.link(room)
    except BaseException:
        room.joining -= 1
        cluster.abandon(hello.room, 0 if lingering else pid)
        directory.release_room(room)
        raise
    room.joining -= 1           # the session joins at once, in the same step
    return Admitted(pid or None, resumed, lingering=bool(lingering))
