"""What a room holds of each sender, and what changed since the last tick: pure data."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Delta:
    """What changed: participant ids with a new point, joined, left, or newly stale."""

    points: set[int] = field(default_factory=set)
    joins: set[int] = field(default_factory=set)
    leaves: set[int] = field(default_factory=set)
    stale: set[int] = field(default_factory=set)
    full: bool = False
    all_points: bool = False      # every participant's point (``points`` then stays empty)

    def __bool__(self) -> bool:
        return bool(self.full or self.all_points or self.points or self.joins or self.leaves
                    or self.stale)

    def members(self) -> int:
        """Ids in its joins, leaves and stale marks."""
        return len(self.joins) + len(self.leaves) + len(self.stale)

    def merge(self, other: Delta) -> None:
        """``other`` (later) into this one. An id that left here and joins in ``other`` is a
        new participant on a reused id: a join of a known id only renames it on the wire, so
        the merged delta becomes a snapshot (only a viewer that was behind pays for it)."""
        if other.joins and self.leaves and not other.joins.isdisjoint(self.leaves):
            self.full = True
        self.all_points = self.all_points or other.all_points
        if not self.all_points:
            self.points |= other.points
        self.joins |= other.joins
        self.leaves |= other.leaves
        self.stale |= other.stale
        self.full = self.full or other.full

    def copy(self) -> Delta:
        d = Delta()
        d.merge(self)
        return d


@dataclass(slots=True)
class Participant:
    """A sender: its id, name and latest quantised point. ``conn`` is its connection on this hub;
    a remote participant (its connection is on hub ``hub`` of a cluster) has ``conn`` 0."""

    pid: int
    name: str
    conn: int
    last_seen: float
    record: bytes | None = None     # id (u16 big-endian) + q, ready to join into a FRAME
    stale: bool = False
    hub: str | None = None          # None: local
    head: bytes = b""               # the record's id part, made once (a point is ~40k a second)

    def __post_init__(self) -> None:
        self.head = self.pid.to_bytes(2, "big")


__all__ = ("Delta", "Participant")
