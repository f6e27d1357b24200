"""Whether a room is recorded, as its connections were told: NOTICE "recorded" (the oldest
recorder's name) when a room gains a recorder or its recorder changes, "unrecorded" when its
last one leaves; a recorder that comes and goes between two notices is told too.

The change goes out with a tick, at most once a second a room: a join costs the joiner its
own notice, never a write to every connection of the room (a recorder joining and leaving 30
times a second made a room of 2000 cost the hub a core). Pure: the room's tick asks ``due``.
"""

from __future__ import annotations

import math

from ..protocol import HubNotice

RECORDING_NOTICE_S = 1.0        # a room's recorded / unrecorded notices: at most one a second


class RecordingNotice:
    """What a room's connections were last told about its recording (``told``: the recorder's
    name, or None while unrecorded)."""

    def __init__(self) -> None:
        self.told: str | None = None
        self._at = -math.inf
        self._brief: str | None = None      # a recorder that came (and maybe went) untold

    def joined(self, name: str) -> None:
        """A recorder joined: even if it leaves before a tick tells the room, it is told."""
        if self._brief is None:
            self._brief = name

    def due(self, recorders: dict[int, str], now: float) -> bytes | None:
        """The NOTICE every connection of the room is to get now, if any: who records changed
        since the room was told (``recorders``: connection -> name, oldest first; a recorder
        that came and went untold counts) and the last notice is a second old."""
        if now - self._at < RECORDING_NOTICE_S:
            return None
        want = next(iter(recorders.values()), None)
        if want is None and self.told is None:
            want = self._brief              # a short recording: told, then unrecorded
        self._brief = None
        if want == self.told:
            return None
        self.told, self._at = want, now
        if want is None:
            return HubNotice("unrecorded", "").serialize()
        return HubNotice("recorded", want).serialize()
