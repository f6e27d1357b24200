"""When each participant entered the region of the map it is in (protocol.md, ENTERED): pure
numpy, no I/O, the clock passed in.

An alert's "since" is when its region came to hold its share of the room; a page that starts
watching late (or reloads) cannot know that from the points alone, so the hub keeps, per
participant, the time it entered its current region (the overview's regions, ``summary.py``'s
``regions_for``), and a viewer that asks gets the ages after its snapshot. Kept at the tick from
the tick's changes only: O(points changed), classified in one numpy call; a participant who has
sent no point sits in the neutral region from its join.
"""

from __future__ import annotations

from collections.abc import Mapping

from ..protocol import dequantise
from ..protocol.messages import MAX_AGE_S  # ENTERED carries whole seconds in a uint32
from .seat import Delta, Participant
from .summary import regions_for, table


class RegionClock:
    """``update(participants, delta, now)`` each tick; ``ages(pids, now)`` for ENTERED."""

    def __init__(self, dims: int) -> None:
        self.dims = dims
        self.regions = regions_for(dims)
        self.region: dict[int, int] = {}
        self.since: dict[int, float] = {}

    def update(self, participants: Mapping[int, Participant], delta: Delta, now: float) -> None:
        """The tick's ``delta`` (its points and joins, or everyone for a full or all-points
        one): who moved to another region entered it ``now``; who left is forgotten."""
        for pid in delta.leaves:
            if pid not in participants:
                self.region.pop(pid, None)
                self.since.pop(pid, None)
        pids = participants.keys() if delta.full or delta.all_points \
            else delta.points | delta.joins
        moved = [p for pid in pids if (p := participants.get(pid)) is not None]
        if moved:
            regs = self.regions.classify(dequantise(table([p.record for p in moved],
                                                          self.dims)))
            for p, r in zip(moved, regs.tolist(), strict=True):
                if self.region.get(p.pid) != r:
                    self.region[p.pid] = r
                    self.since[p.pid] = now
        if len(self.since) > 2 * len(participants) + 64:     # leaves no delta named
            for pid in [pid for pid in self.since if pid not in participants]:
                del self.since[pid], self.region[pid]

    def ages(self, pids: list[int], now: float) -> tuple[tuple[int, int], ...]:
        """(id, whole seconds in its region) of each of ``pids`` the clock knows."""
        return tuple((pid, min(MAX_AGE_S, max(0, round(now - self.since[pid]))))
                     for pid in pids if pid in self.since)
