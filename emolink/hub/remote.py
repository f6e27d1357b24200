"""The remote half of a room: the senders other hubs of a cluster hold, as this hub's room keeps
them. The backplane (``hub/cluster``) feeds it what other hubs publish; it stays pure like the rest
of the room (no I/O): it changes the room's tables and its ``Delta``, and viewers hear of it on
the next tick like any local change.

``Room`` is ``RemoteHalf`` plus the local half (``room.py``); this class names only what of the
room it reads and writes.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

from ..protocol import Frame
from .seat import Delta, Participant


class RemoteHalf:
    """A room's participants on other hubs: ``remote`` (pid -> participant, ``hub`` set)."""

    dims: int
    delta: Delta
    participants: dict[int, Participant]   # every participant, local and remote
    local: dict[int, Participant]
    remote: dict[int, Participant]
    held: set[int]
    viewers: Mapping[int, object]         # only counted here
    _remote_left: set[int]                 # remote leaves this hub must not publish as its own
    _snapshot: tuple[int, bytes] | None

    if TYPE_CHECKING:                      # the local half's, in room.py
        def _named(self, p: Participant) -> None: ...
        def _unnamed(self, p: Participant) -> None: ...
        def detach(self, conn: int) -> None: ...
        def build(self, delta: Delta, local_only: bool = False,
                  watchers: int | None = None) -> Frame: ...


    def remote_join(self, pid: int, name: str, hub: str) -> bool:
        """Participant ``pid`` joined (or is known) on hub ``hub``; False if ``pid`` is local."""
        if pid in self.local:
            return False
        p = self.remote.get(pid)
        if p is None or p.name != name or p.hub != hub:
            if p is not None:
                self._unnamed(p)
            # last_seen = inf: only the owning hub decides that its participant is stale.
            self.remote[pid] = self.participants[pid] = q = Participant(
                pid, name, 0, float("inf"), p.record if p is not None else None,
                p.stale if p is not None else False, hub=hub)
            self._named(q)
            self.delta.joins.add(pid)
            self._remote_left.discard(pid)
        return True

    def remote_points(self, records: bytes, stale: tuple[int, ...] = ()) -> None:
        """Point records (id + q, as in a FRAME) of remote participants. One the same message
        marks ``stale`` (a hub's whole part, resent after an outage, carries every point) stays
        stale: its point is news only if it changed, not fresh again with the point it had."""
        size = 2 + self.dims
        remote = self.remote
        marked = set(stale)
        for i in range(0, len(records) - size + 1, size):
            r = records[i:i + size]
            pid = int.from_bytes(r[:2], "big")
            p = remote.get(pid)
            if p is None:
                continue
            if pid in marked:
                if r != p.record:
                    p.record = r
                    self.delta.points.add(pid)
            elif r != p.record or p.stale:
                p.record, p.stale = r, False
                self.delta.points.add(pid)

    def remote_stale(self, pids: tuple[int, ...], stale: bool = True) -> None:
        for pid in pids:
            p = self.remote.get(pid)
            if p is not None and p.stale != stale:
                p.stale = stale
                if stale:
                    self.delta.stale.add(pid)
                else:
                    self.delta.points.add(pid)

    def remote_leave(self, pids: tuple[int, ...] | list[int]) -> None:
        for pid in pids:
            if (p := self.remote.pop(pid, None)) is not None:
                del self.participants[pid]
                self._unnamed(p)
                self.delta.leaves.add(pid)
                self.delta.points.discard(pid)
                self.delta.joins.discard(pid)
                self._remote_left.add(pid)

    def hand_over(self, pid: int, name: str, hub: str, live: bool = False) -> bool:
        """Hub ``hub`` says ``pid`` is its own: the seat was resumed there. A seat held here
        (with ``live``, one still on its connection here, which is detached), or one known on
        another hub, becomes ``hub``'s as it is (viewers see no leave and no join); False when
        there is no such seat."""
        p = self.local.get(pid)
        if p is not None:
            if p.name != name or (p.conn and not live) or (not p.conn and pid not in self.held):
                return False
            if p.conn:
                self.detach(p.conn)
            self.held.discard(pid)
            del self.local[pid]
        else:
            p = self.remote.get(pid)
            if p is None or p.name != name or p.hub == hub:
                return False
        p.hub, p.last_seen = hub, float("inf")
        self.remote[pid] = p
        return True

    def adopt(self, pid: int) -> None:
        """The seat of remote participant ``pid`` was resumed on this hub: it is held here, for
        the connection that joins next (``join`` with ``pid``), with no leave and no join."""
        p = self.remote.pop(pid, None)
        if p is not None:
            p.hub, p.conn = None, 0
            self.local[pid] = p
            self.held.add(pid)
            self._remote_left.discard(pid)

    def remote_ids(self, hub: str | None = None) -> list[int]:
        """Ids of remote participants (of one hub, if given)."""
        return [p.pid for p in self.remote.values() if hub is None or p.hub == hub]

    def drop_remote(self) -> None:
        """Forget every remote participant without telling viewers (none are left here)."""
        self._snapshot = None           # a change no delta records
        for pid, p in self.remote.items():
            del self.participants[pid]
            self._unnamed(p)
        self.remote.clear()
        self._remote_left.clear()

    def local_frame(self, delta: Delta) -> Frame | None:
        """This hub's own part of ``delta`` as a FRAME (for the backplane), or None if empty.

        Call before ``tick`` consumes the delta; it also forgets the remote leaves it skipped.
        """
        remote_left, self._remote_left = self._remote_left, set()
        if not delta:
            return None
        part = Delta(delta.points, delta.joins, delta.leaves - remote_left, delta.stale)
        frame = self.build(part, local_only=True, watchers=len(self.viewers))
        if not (frame.points or frame.joins or frame.leaves or frame.stale):
            return None
        return frame

    def local_snapshot(self) -> Frame:
        """Every local participant as a FULL FRAME (a hub resynchronising its own part)."""
        full = Delta()
        full.full = True
        return self.build(full, local_only=True, watchers=len(self.viewers))


__all__ = ("RemoteHalf",)
