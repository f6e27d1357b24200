"""A room's state and its frames: pure logic, no I/O (state in, frames out).

The state is the latest point per participant, never a queue of history. Changes since the last
tick collect in one ``Delta``; a tick encodes it once and the same bytes go to every viewer that
was current. A viewer whose connection is backed up keeps its own merged ``Delta`` instead, so
its next frame carries the latest state, not a backlog.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass, field

from ..errors import LimitError, ProtocolError
from ..protocol import (
    FLAG_FULL,
    MAX_ID,
    ROLE_SEND,
    ROLE_VIEW,
    ErrorCode,
    Frame,
    Hello,
    ModelMsg,
    Status,
    Welcome,
)

Key = Hashable

STALE_AFTER_S = 12.0           # a participant silent this long is marked stale
STALE_CHECK_INTERVAL_S = 1.0   # how often the room looks for stale participants
SLOW_CLOSE_S = 10.0            # a viewer blocked this long is closed
MAX_PARTICIPANTS = 5000        # senders in one room


@dataclass
class Delta:
    """What changed: participant ids with a new point, joined, left, or newly stale."""

    points: set[int] = field(default_factory=set)
    joins: set[int] = field(default_factory=set)
    leaves: set[int] = field(default_factory=set)
    stale: set[int] = field(default_factory=set)
    full: bool = False

    def __bool__(self) -> bool:
        return bool(self.full or self.points or self.joins or self.leaves or self.stale)

    def merge(self, other: Delta) -> None:
        self.points |= other.points
        self.joins |= other.joins
        self.leaves |= other.leaves
        self.stale |= other.stale
        self.full = self.full or other.full

    def copy(self) -> Delta:
        d = Delta()
        d.merge(self)
        return d


@dataclass(frozen=True)
class RemoteKey:
    """The key of a participant whose connection is on another hub (a cluster): never equal to
    a local connection, so local and remote participants cannot collide."""

    hub: str


@dataclass
class Participant:
    """A connection with the send role: its id, name and latest quantised point."""

    pid: int
    name: str
    key: Key
    last_seen: float
    record: bytes | None = None     # id (u16 big-endian) + q, ready to join into a FRAME
    stale: bool = False


@dataclass
class Viewer:
    """A connection with the view role; ``pending`` is set while it is behind."""

    key: Key
    pending: Delta | None = None
    blocked_since: float | None = None


@dataclass
class TickOutput:
    """Frames to write (bytes, recipients) and connections to close as stuck."""

    sends: list[tuple[bytes, list[Key]]]
    close: list[Key]


class Room:
    """One room: participants, viewers and the tick that turns changes into frames."""

    def __init__(self, name: str, *, model_id: str, model_data: bytes, dims: int, epoch: int,
                 tick_hz: float, stale_after: float = STALE_AFTER_S,
                 slow_close: float = SLOW_CLOSE_S,
                 max_participants: int = MAX_PARTICIPANTS) -> None:
        self.name = name
        self.model_id = model_id
        self.model_data = model_data
        self.dims = dims
        self.epoch = epoch
        self.tick_hz = tick_hz
        self.stale_after = stale_after
        self.slow_close = slow_close
        self.max_participants = max_participants
        self.participants: dict[int, Participant] = {}
        self.by_key: dict[Key, Participant] = {}
        self.viewers: dict[Key, Viewer] = {}
        self.send_only: set[Key] = set()
        self.delta = Delta()
        self.tick_count = 0
        self._next_id = 1
        self._last_stale_check = float("-inf")
        self._counts_sent: tuple[int, int] = (-1, -1)
        self._snapshot: tuple[tuple[int, int], bytes] | None = None   # (tick, watchers), bytes
        # Cluster only (hub.cluster): what other hubs hold, kept here by the backplane.
        self.remote_viewers = 0          # viewers of this room on other hubs
        self.unseen_participants = 0     # participants elsewhere not held in ``participants``
        self._remote_left: set[int] = set()
        self.joining = 0                 # HELLOs admitted by the cluster, not yet joined

    # -- membership ------------------------------------------------------------------------------

    @property
    def empty(self) -> bool:
        """No local connection is in the room (remote participants do not keep it)."""
        return not self.by_key and not self.viewers and not self.joining

    @property
    def watchers(self) -> int:
        """Viewers of the room, on this hub and (in a cluster) on the others."""
        return len(self.viewers) + self.remote_viewers

    def counts(self) -> tuple[int, int]:
        """(watchers, participants) room-wide, as STATUS reports them."""
        return self.watchers, len(self.participants) + self.unseen_participants

    def join(self, key: Key, hello: Hello, now: float, pid: int | None = None) -> list[bytes]:
        """Admit a connection; return the messages it gets at once (WELCOME, MODEL, snapshot).

        ``pid`` is an id already allocated room-wide (a cluster); without it the room picks one.
        """
        if key in self.by_key or key in self.viewers:
            raise ProtocolError("already joined", ErrorCode.BAD_STATE)
        if not hello.roles & ROLE_SEND:
            pid = 0
        else:
            if pid is None and len(self.participants) >= self.max_participants:
                raise LimitError(f"room holds at most {self.max_participants} senders",
                                 ErrorCode.FULL)
            if pid is None:
                pid = self._allocate_id()
            elif pid in self.participants:      # a stale remote copy of a reused id
                self.remote_leave((pid,))
                self._remote_left.discard(pid)
            p = Participant(pid, hello.name, key, last_seen=now)
            self.participants[pid] = p
            self.by_key[key] = p
            self.delta.joins.add(pid)
        out = [Welcome(epoch=self.epoch, participant_id=pid, model_id=self.model_id,
                       dims=self.dims, tick_hz=self.tick_hz,
                       stale_after=self.stale_after).serialize()]
        if hello.roles & ROLE_VIEW:
            self.viewers[key] = Viewer(key)
            if hello.model_id != self.model_id:
                out.append(ModelMsg(self.model_id, self.model_data).serialize())
            out.append(self.snapshot())
        else:
            self.send_only.add(key)
            out.append(Status(*self.counts()).serialize())
        return out

    def leave(self, key: Key) -> Participant | None:
        """Forget a connection; return its participant record if it was a sender."""
        self.viewers.pop(key, None)
        self.send_only.discard(key)
        p = self.by_key.pop(key, None)
        if p is not None:
            del self.participants[p.pid]
            self.delta.leaves.add(p.pid)
            self.delta.points.discard(p.pid)
            self.delta.joins.discard(p.pid)
        return p

    def kick(self, pid: int) -> Key:
        """The connection of participant ``pid``, for a host to remove (the shell closes it)."""
        p = self.participants.get(pid)
        if p is None:
            raise ProtocolError(f"no participant {pid} in this room", ErrorCode.BAD_FIELD)
        return p.key

    def _allocate_id(self) -> int:
        # Ids grow monotonically so one id never names two people within a frame; after 65535
        # joins they wrap to the lowest free id and every viewer gets a full snapshot.
        if self._next_id <= MAX_ID:
            pid = self._next_id
            self._next_id += 1
            return pid
        pid = next(i for i in range(1, MAX_ID + 1) if i not in self.participants)
        self.delta.full = True
        return pid

    # -- points ----------------------------------------------------------------------------------

    def point(self, key: Key, q: bytes, now: float) -> bool:
        """A sender's latest point; return whether it changed what viewers see."""
        p = self.by_key.get(key)
        if p is None:
            raise ProtocolError("this connection has no send role", ErrorCode.NOT_SENDER)
        if len(q) != self.dims:
            raise ProtocolError(f"this room's points have {self.dims} coordinates",
                                ErrorCode.BAD_FIELD)
        p.last_seen = now
        record = p.pid.to_bytes(2, "big") + q
        if record == p.record and not p.stale:
            return False
        p.record = record
        p.stale = False
        self.delta.points.add(p.pid)
        return True

    # -- ticks -----------------------------------------------------------------------------------

    def check_stale(self, now: float) -> None:
        """Mark participants silent for ``stale_after`` s (at most every 1 s)."""
        if now - self._last_stale_check < STALE_CHECK_INTERVAL_S:
            return
        self._last_stale_check = now
        limit = now - self.stale_after
        for p in self.participants.values():
            if not p.stale and p.last_seen < limit:
                p.stale = True
                self.delta.stale.add(p.pid)

    def encode(self, delta: Delta) -> bytes:
        """A FRAME for ``delta`` from the current state (a full snapshot if ``delta.full``)."""
        if delta.full:
            return self.snapshot()
        ps = self.participants
        joins = tuple((pid, ps[pid].name) for pid in sorted(delta.joins) if pid in ps)
        # Record order carries no meaning, so the hot set of points is not sorted.
        points = b"".join(r for pid in delta.points
                          if pid in ps and (r := ps[pid].record) is not None)
        stale = tuple(pid for pid in sorted(delta.stale) if pid in ps and ps[pid].stale)
        leaves = tuple(pid for pid in sorted(delta.leaves) if pid not in ps)
        return Frame(self.tick_count, 0, points, joins, leaves, stale,
                     self.watchers).serialize()

    def snapshot(self) -> bytes:
        """A full FRAME: every participant, point and stale mark.

        Built at most once per tick and watcher count: a room of thousands costs milliseconds
        to encode, and viewers joining in a loop must not make the hub do it each time. A
        snapshot from earlier in this tick is still right for a new viewer, because every
        change since the last tick is in ``delta``, which that viewer gets at the next tick.
        """
        key = (self.tick_count, self.watchers)
        if self._snapshot is not None and self._snapshot[0] == key:
            return self._snapshot[1]
        ps = sorted(self.participants.values(), key=lambda p: p.pid)
        data = Frame(self.tick_count, FLAG_FULL,
                     b"".join(p.record for p in ps if p.record is not None),
                     tuple((p.pid, p.name) for p in ps), (),
                     tuple(p.pid for p in ps if p.stale), self.watchers).serialize()
        self._snapshot = (key, data)
        return data

    def tick(self, now: float, blocked: Callable[[Key], bool]) -> TickOutput:
        """Turn the changes since the last tick into frames.

        ``blocked(key)`` says whether a viewer's connection is backed up; such a viewer is skipped
        and its changes are coalesced until it drains, or closed after ``slow_close`` seconds.
        """
        self.tick_count += 1
        self.check_stale(now)
        delta, self.delta = self.delta, Delta()
        counts = self.counts()
        counts_changed = counts != self._counts_sent
        self._counts_sent = counts
        shared: bytes | None = self.encode(delta) if delta or counts_changed else None
        in_sync: list[Key] = []
        sends: list[tuple[bytes, list[Key]]] = []
        close: list[Key] = []
        for v in self.viewers.values():
            if blocked(v.key):
                if v.pending is None:
                    v.pending = delta.copy()
                else:
                    v.pending.merge(delta)
                if v.blocked_since is None:
                    v.blocked_since = now
                elif now - v.blocked_since > self.slow_close:
                    close.append(v.key)
            elif v.pending is not None:
                v.pending.merge(delta)
                sends.append((self.encode(v.pending), [v.key]))
                v.pending = None
                v.blocked_since = None
            elif shared is not None:
                in_sync.append(v.key)
        if in_sync and shared is not None:
            sends.append((shared, in_sync))
        if counts_changed and self.send_only:
            sends.append((Status(*counts).serialize(), list(self.send_only)))
        return TickOutput(sends, close)

    # -- remote participants (a cluster's backplane feeds these; pure like the rest) -------------

    def remote_join(self, pid: int, name: str, hub: str) -> bool:
        """Participant ``pid`` joined (or is known) on hub ``hub``; False if ``pid`` is local."""
        p = self.participants.get(pid)
        if p is not None and not isinstance(p.key, RemoteKey):
            return False
        if p is None or p.name != name or p.key != RemoteKey(hub):
            # last_seen = inf: only the owning hub decides that its participant is stale.
            self.participants[pid] = Participant(pid, name, RemoteKey(hub), float("inf"),
                                                 p.record if p is not None else None,
                                                 p.stale if p is not None else False)
            self.delta.joins.add(pid)
            self._remote_left.discard(pid)
        return True

    def remote_points(self, records: bytes) -> None:
        """Point records (id + q, as in a FRAME) of remote participants."""
        size = 2 + self.dims
        ps = self.participants
        for i in range(0, len(records) - size + 1, size):
            r = records[i:i + size]
            pid = int.from_bytes(r[:2], "big")
            p = ps.get(pid)
            if p is not None and isinstance(p.key, RemoteKey) and (r != p.record or p.stale):
                p.record, p.stale = r, False
                self.delta.points.add(pid)

    def remote_stale(self, pids: tuple[int, ...], stale: bool = True) -> None:
        for pid in pids:
            p = self.participants.get(pid)
            if p is not None and isinstance(p.key, RemoteKey) and p.stale != stale:
                p.stale = stale
                if stale:
                    self.delta.stale.add(pid)
                else:
                    self.delta.points.add(pid)

    def remote_leave(self, pids: tuple[int, ...] | list[int]) -> None:
        for pid in pids:
            p = self.participants.get(pid)
            if p is not None and isinstance(p.key, RemoteKey):
                del self.participants[pid]
                self.delta.leaves.add(pid)
                self.delta.points.discard(pid)
                self.delta.joins.discard(pid)
                self._remote_left.add(pid)

    def remote_ids(self, hub: str | None = None) -> list[int]:
        """Ids of remote participants (of one hub, if given)."""
        return [p.pid for p in self.participants.values() if isinstance(p.key, RemoteKey)
                and (hub is None or p.key.hub == hub)]

    def drop_remote(self) -> None:
        """Forget every remote participant without telling viewers (none are left here)."""
        self._snapshot = None           # a change no delta records
        for pid in self.remote_ids():
            del self.participants[pid]
        self._remote_left.clear()

    def local_frame(self, delta: Delta) -> Frame | None:
        """This hub's own part of ``delta`` as a FRAME (for the backplane), or None if empty.

        Call before ``tick`` consumes the delta; it also forgets the remote leaves it skipped.
        """
        ps = self.participants
        remote_left, self._remote_left = self._remote_left, set()
        if not delta:
            return None
        local = [ps[pid] for pid in delta.points if pid in ps
                 and not isinstance(ps[pid].key, RemoteKey)]
        points = b"".join(p.record for p in local if p.record is not None)
        joins = tuple((pid, ps[pid].name) for pid in sorted(delta.joins)
                      if pid in ps and not isinstance(ps[pid].key, RemoteKey))
        leaves = tuple(pid for pid in sorted(delta.leaves)
                       if pid not in ps and pid not in remote_left)
        stale = tuple(pid for pid in sorted(delta.stale) if pid in ps and ps[pid].stale
                      and not isinstance(ps[pid].key, RemoteKey))
        if not (points or joins or leaves or stale):
            return None
        return Frame(self.tick_count, 0, points, joins, leaves, stale, len(self.viewers))

    def local_snapshot(self) -> Frame:
        """Every local participant as a FULL FRAME (a hub resynchronising its own part)."""
        local = sorted((p for p in self.by_key.values()), key=lambda p: p.pid)
        return Frame(self.tick_count, FLAG_FULL,
                     b"".join(p.record for p in local if p.record is not None),
                     tuple((p.pid, p.name) for p in local), (),
                     tuple(p.pid for p in local if p.stale), len(self.viewers))
