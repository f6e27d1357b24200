"""Who a host removed from a room, and may not come back (protocol.md, KICK): pure, the clock
passed in.

A KICK on a private hub bars the participant's name (``name_key``: case, width and normal form
aside, as *A name that is taken* compares names) from the room, so that a reconnection, a resume
or a reload cannot undo it. A bar goes when a host lets the name back in (NOTICE "readmit"), when
the class ends (NOTICE "end"), or after ``KICK_BAR_S``. Bounded: ``MAX_BARS`` a room (one more
lets the oldest lapse), ``MAX_BARRED_ROOMS`` rooms (a new one lets the room barred longest ago
go); the bars live here and not in the ``Room``, which goes when its last connection does.
"""

from __future__ import annotations

from ..protocol import name_key

KICK_BAR_S = 3 * 3600.0     # longer than a class: the end of the class lifts it sooner
MAX_BARS = 100              # bars a room keeps
MAX_BARRED_ROOMS = 1000     # rooms with bars a hub keeps


class Bars:
    """``bar``, ``barred``, ``lift``, ``names``, ``clear``: by room name, then name key."""

    def __init__(self, hold_s: float = KICK_BAR_S) -> None:
        self.hold_s = hold_s
        self._rooms: dict[str, dict[str, tuple[str, float]]] = {}   # room -> key -> name, until

    def bar(self, room: str, name: str, now: float) -> None:
        """Bar ``name`` from ``room`` for ``hold_s`` seconds from ``now``."""
        bars = self._live(room, now)
        if bars is None:
            if len(self._rooms) >= MAX_BARRED_ROOMS:
                del self._rooms[next(iter(self._rooms))]
            bars = self._rooms[room] = {}
        key = name_key(name)
        bars.pop(key, None)                 # (again: to the end, with a new time)
        bars[key] = (name, now + self.hold_s)
        while len(bars) > MAX_BARS:
            del bars[next(iter(bars))]

    def barred(self, room: str, name: str, now: float) -> bool:
        bars = self._live(room, now)
        return bars is not None and name_key(name) in bars

    def lift(self, room: str, name: str, now: float) -> str | None:
        """Lift the bar on ``name``; the name as it was barred, or None if it was not."""
        bars = self._live(room, now)
        if bars is None:
            return None
        got = bars.pop(name_key(name), None)
        if not bars:
            del self._rooms[room]
        return got[0] if got is not None else None

    def names(self, room: str, now: float) -> list[str]:
        """The names barred from ``room`` now, oldest bar first."""
        bars = self._live(room, now)
        return [name for name, _ in bars.values()] if bars is not None else []

    def clear(self, room: str) -> None:
        self._rooms.pop(room, None)

    def _live(self, room: str, now: float) -> dict[str, tuple[str, float]] | None:
        """The room's bars, those past their time dropped (oldest first: one look each)."""
        bars = self._rooms.get(room)
        if bars is None:
            return None
        while bars and next(iter(bars.values()))[1] <= now:
            del bars[next(iter(bars))]
        if not bars:
            del self._rooms[room]
            return None
        return bars
