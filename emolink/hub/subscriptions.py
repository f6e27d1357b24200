"""Viewers that show part of a room: seat order, subscription groups, their frames and the
room's SUMMARY (protocol.md, *Subscriptions*). Pure: state in, encoded frames out, the clock
passed in; the room owns one ``Subscriptions`` and calls it from its tick.

Viewers with the same subscription (``Want``) form a ``Group``: one FRAME is encoded per group
per tick and shared by its viewers, as the room's FRAME is shared by the viewers that see it
whole. A group knows the members its viewers' tables hold; at a tick its new members come as
joins (with their points and stale marks), those gone as leaves, and only its members' points
and stale marks travel. A viewer new to a group, or one that was held back (blocked or not due),
gets the group's FULL frame, encoded once a tick for all such viewers of the group: what a
behind viewer costs stays bounded by its subscription, not by the room.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from ..protocol import FLAG_FULL, Frame, Members, Subscribe, dequantise
from .summary import SummaryClock, members_page, regions_for, summarise, table


class Seat(Protocol):
    """What a subscription reads of a participant (the room's ``Participant``)."""

    pid: int
    name: str
    record: bytes | None
    stale: bool


class Changes(Protocol):
    """What a subscription reads of a tick's changes (the room's ``Delta``)."""

    points: set[int]
    joins: set[int]
    stale: set[int]
    full: bool
    all_points: bool


@dataclass(frozen=True, slots=True)
class Want:
    """A subscription: a window of the seat order and a set of ids (protocol.md SUBSCRIBE)."""

    offset: int = 0
    count: int = 0
    ids: frozenset[int] = frozenset()

    @classmethod
    def of(cls, msg: Subscribe) -> Want:
        return cls(msg.offset, msg.count, frozenset(msg.ids))


FULL_VIEW_LIMIT = 1000      # participants a room may have for a viewer that never subscribes
                            # to get it whole (``--full-view-limit``); past it, SUMMARY only
NOTHING = Want()            # the summary only (and a viewer past the full-view limit)


def seat_key(name: str, pid: int) -> tuple[str, str, int]:
    """A participant's place in the seat order: its name's case fold, the name, the id."""
    return (name.casefold(), name, pid)


class SeatOrder:
    """The room's participants in seat order (a sorted list: insert and remove are a memmove,
    a window is a slice); ``version`` grows with every change."""

    def __init__(self) -> None:
        self.keys: list[tuple[str, str, int]] = []
        self.version = 0

    def add(self, pid: int, name: str) -> None:
        bisect.insort(self.keys, seat_key(name, pid))
        self.version += 1

    def remove(self, pid: int, name: str) -> None:
        key = seat_key(name, pid)
        i = bisect.bisect_left(self.keys, key)
        if i < len(self.keys) and self.keys[i] == key:
            del self.keys[i]
            self.version += 1

    def window(self, offset: int, count: int) -> list[int]:
        return [k[2] for k in self.keys[offset:offset + count]]

    def ids(self) -> list[int]:
        return [k[2] for k in self.keys]


@dataclass(slots=True)
class Group:
    """The viewers of one ``Want``; ``members`` what their tables hold (after the last tick)."""

    want: Want
    viewers: set[int] = field(default_factory=set)
    members: set[int] = field(default_factory=set)
    version: int = -1               # the seat order's version ``members`` was resolved at
    fresh: set[int] = field(default_factory=set)     # viewers owed the group's FULL frame


class Subscriptions:
    """The subscribed viewers of one room, their groups, and the room's summary."""

    def __init__(self, dims: int) -> None:
        self.dims = dims
        self.order = SeatOrder()
        self.groups: dict[Want, Group] = {}
        self.of: dict[int, Want] = {}           # viewer connection -> its subscription
        self.clock = SummaryClock()
        self.regions = regions_for(dims)
        self.owed: set[int] = set()             # viewers owed the last summary at once
        # The active seats' regions for MEMBERS, made once a tick (``members``'s ``tick``)
        self._regions_at: tuple[tuple[int, int], NDArray[np.intp], list[int], list[str]] | None \
            = None

    def __len__(self) -> int:
        return len(self.of)

    def __contains__(self, conn: int) -> bool:
        return conn in self.of

    def subscribe(self, conn: int, want: Want) -> None:
        """Viewer ``conn`` shows ``want`` from the next tick (its table replaced then)."""
        old = self.of.get(conn)
        if old is not None:
            self._leave_group(conn, old)
        self.of[conn] = want
        group = self.groups.get(want)
        if group is None:
            group = self.groups[want] = Group(want)
        group.viewers.add(conn)
        group.fresh.add(conn)
        if old is None:
            self.owed.add(conn)

    def drop(self, conn: int) -> None:
        want = self.of.pop(conn, None)
        if want is not None:
            self._leave_group(conn, want)
        self.owed.discard(conn)

    def _leave_group(self, conn: int, want: Want) -> None:
        group = self.groups[want]
        group.viewers.discard(conn)
        group.fresh.discard(conn)
        if not group.viewers:
            del self.groups[want]

    def resync(self, conn: int) -> None:
        """Viewer ``conn`` missed frames (held back): its next frame is its group's FULL one."""
        want = self.of.get(conn)
        if want is not None:
            self.groups[want].fresh.add(conn)

    # -- a tick ----------------------------------------------------------------------------------

    def tick(self, tick: int, ps: Mapping[int, Seat], delta: Changes, watchers: int,
             ready: Callable[[int], bool]) -> list[tuple[bytes, list[int]]]:
        """Each group's frame for this tick, encoded once, to its viewers that are ``ready``
        (the others are resynchronised when they are); an empty group frame is not sent (the
        room's heartbeat covers a quiet viewer)."""
        sends: list[tuple[bytes, list[int]]] = []
        quiet = not (delta.full or delta.all_points or delta.points or delta.joins or delta.stale)
        for group in self.groups.values():
            if quiet and not group.fresh and group.version == self.order.version:
                continue        # nothing new for it: a still window costs a tick nothing
            members = self._resolve(group, ps, delta)
            old, group.members = group.members, members
            go = [c for c in group.viewers if c not in group.fresh and ready(c)]
            held = group.viewers - group.fresh - set(go)
            fresh = [c for c in group.fresh if ready(c)]
            group.fresh = held | (group.fresh - set(fresh))
            if go:
                frame = self._frame(tick, ps, members, old, delta, watchers)
                if frame is not None:
                    sends.append((frame, go))
            if fresh:
                sends.append((self._full(tick, ps, members, watchers), fresh))
        return sends

    def _resolve(self, group: Group, ps: Mapping[int, Seat], delta: Changes) -> set[int]:
        """The members of ``group`` now: the window and the listed ids that are in the room,
        worked out again only when the seat order changed (every join, leave and name does)."""
        want = group.want
        if group.version == self.order.version:
            return group.members
        group.version = self.order.version
        members = set(self.order.window(want.offset, want.count)) if want.count else set()
        members.update(pid for pid in want.ids if pid in ps)
        return members

    def _frame(self, tick: int, ps: Mapping[int, Seat], members: set[int], old: set[int],
               delta: Changes, watchers: int) -> bytes | None:
        entered = members - old
        if delta.full or delta.all_points:
            moved: Iterable[int] = members
        else:
            moved = delta.points & members if len(delta.points) < len(members) \
                else {pid for pid in members if pid in delta.points}
        joins = entered | (delta.joins & members)
        points = set(moved) | entered
        stale = {pid for pid in (delta.stale & members) | entered if ps[pid].stale}
        leaves = old - members
        if not (joins or points or stale or leaves):
            return None
        return Frame(tick, 0,
                     b"".join(r for pid in points if (r := ps[pid].record) is not None),
                     tuple((pid, ps[pid].name) for pid in sorted(joins)),
                     tuple(sorted(leaves)), tuple(sorted(stale)), watchers).serialize()

    def _full(self, tick: int, ps: Mapping[int, Seat], members: set[int], watchers: int) -> bytes:
        every = [ps[pid] for pid in sorted(members)]
        return Frame(tick, FLAG_FULL, b"".join(p.record for p in every if p.record is not None),
                     tuple((p.pid, p.name) for p in every), (),
                     tuple(p.pid for p in every if p.stale), watchers).serialize()

    # -- the summary -----------------------------------------------------------------------------

    def summary(self, tick: int, ps: Mapping[int, Seat], now: float,
                participants: int) -> list[tuple[bytes, list[int]]]:
        """The room's SUMMARY to every subscribed viewer when due and changed (encoded once);
        the last one at once to viewers that just subscribed."""
        sends: list[tuple[bytes, list[int]]] = []
        if not self.of:
            return sends
        fresh = self.clock.data is None or bool(self.owed)
        if self.clock.due(now) or self.clock.data is None:
            seats = list(ps.values())
            q = table([p.record for p in seats], self.dims)
            stale = np.fromiter((p.stale for p in seats), dtype=bool, count=len(seats))
            data = self.clock.offer(summarise(tick, q, stale, self.regions, participants), now)
            if data is not None:
                self.owed.clear()
                return [(data, list(self.of))]
        if fresh and self.owed and self.clock.data is not None:
            sends.append((self.clock.data, list(self.owed)))
            self.owed.clear()
        return sends

    def members(self, ps: Mapping[int, Seat], region: int, offset: int, count: int,
                tick: int = -1) -> Members:
        """A page of region ``region``'s active members in seat order (a MEMBERS answer). The
        seats are classified once in tick ``tick`` (each ask cost a pass over the whole room:
        200 viewers asking at their rate held a hub's core); -1: now, not kept."""
        cached, key = self._regions_at, (tick, self.order.version)
        if cached is None or cached[0] != key or tick < 0:
            seats = [ps[pid] for pid in self.order.ids() if pid in ps]
            seats = [p for p in seats if not p.stale]
            q = table([p.record for p in seats], self.dims)
            region_of = self.regions.classify(dequantise(q)) if len(seats) else np.zeros(0, int)
            cached = (key, region_of, [p.pid for p in seats], [p.name for p in seats])
            self._regions_at = cached if tick >= 0 else None
        _, region_of, pids, names = cached
        return members_page(region, region_of, pids, names, offset, count)
