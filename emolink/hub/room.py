"""A room's state and its frames: pure logic, no I/O (state in, frames out).

The state is the latest point per participant, never a queue of history. Changes since the last
tick collect in one ``Delta``; a tick encodes it once and the same bytes go to every viewer that
was current. A viewer whose connection is backed up keeps its own merged ``Delta`` instead, so
its next frame carries the latest state, not a backlog.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import msgpack

from ..errors import LimitError, ProtocolError
from ..protocol import (
    FLAG_FULL,
    MAX_ID,
    ROLE_SEND,
    ROLE_VIEW,
    ErrorCode,
    ErrorMsg,
    Frame,
    Hello,
    Members,
    ModelMsg,
    Status,
    Welcome,
    WelcomeOptions,
)
from ..protocol.names import name_key
from .entered import RegionClock
from .limits import NOTICE_BURST, NOTICE_RATE_HZ, REQUEST_ABUSE_LIMIT, TokenBucket
from .recording import RecordingNotice
from .remote import RemoteHalf
from .seat import Delta, Participant
from .subscriptions import FULL_VIEW_LIMIT, NOTHING, Subscriptions, Want

STALE_AFTER_S = 12.0           # a participant silent this long is marked stale
STALE_CHECK_INTERVAL_S = 1.0   # how often the room looks for stale participants
SLOW_CLOSE_S = 10.0            # a viewer blocked this long, its link not moving, is closed
HEARTBEAT_S = 1.0              # every connection hears something at least this often
PENDING_MAX = 64               # ids a behind viewer's pending sets hold before they are summed up
FULL_VIEW_BACK_S = 5.0         # a room over the full-view limit is sent whole again no sooner
FULL_VIEW_MARGIN = 0.05        # ... and only this share under the limit (a room at it flaps)
MAX_PARTICIPANTS = 5000        # senders in one room


@dataclass(slots=True)
class Viewer:
    """A connection with the view role; ``pending`` is set while it is behind (blocked, or
    not due: a viewer on a slow link gets a frame every ``interval`` seconds, not every tick).
    A tick with nothing new looks only at viewers behind and at the share whose heartbeat may
    come due (``Room._beats``), not at every viewer."""

    conn: int
    pending: Delta | None = None
    blocked_since: float | None = None
    last_sent: float = float("-inf")
    interval: float = 0.0
    next_due: float = float("-inf")
    name_key: str = ""                  # its HELLO's name: a teacher's grid holds its name too


@dataclass
class TickOutput:
    """Frames to write (bytes, recipients) and connections to close as stuck."""

    sends: list[tuple[bytes, list[int]]]
    close: list[int]


class Room(RemoteHalf):
    """One room: participants (local by connection, remote by hub), viewers and the tick that
    turns changes into frames. Connections are named by the shell's connection ids."""

    def __init__(self, name: str, *, model_id: str, model_data: bytes, dims: int, epoch: int,
                 tick_hz: float, stale_after: float = STALE_AFTER_S,
                 slow_close: float = SLOW_CLOSE_S,
                 max_participants: int = MAX_PARTICIPANTS,
                 full_view_limit: int = FULL_VIEW_LIMIT) -> None:
        self.name, self.model_id, self.model_data = name, model_id, model_data
        self.dims, self.epoch, self.tick_hz = dims, epoch, tick_hz
        self.stale_after, self.slow_close = stale_after, slow_close
        self.max_participants = max_participants
        # Viewers that show part of the room (SUBSCRIBE), and those the room is too big for.
        self.full_view_limit = full_view_limit
        self.subs = Subscriptions(dims)
        self._summary_only: set[int] = set()   # never subscribed; the room is over the limit
        self._told_full: set[int] = set()      # viewers told so (an ERROR FULL once)
        self._empty_joiners: set[int] = set()  # joined past the limit since the last tick
        self._over_at = float("-inf")          # the last tick the room was over the limit
        self.local: dict[int, Participant] = {}        # pid -> a sender on this hub
        self.remote: dict[int, Participant] = {}       # pid -> a sender on another hub
        self.by_conn: dict[int, Participant] = {}      # connection id -> local sender
        self.held: set[int] = set()                    # local senders whose connection was lost
        self.participants: dict[int, Participant] = {}  # pid -> either: the two maps' union
        self.viewers: dict[int, Viewer] = {}
        self.send_only: set[int] = set()
        # What an idle tick looks at (not every connection): viewers behind (``pending`` set),
        # and heartbeats by slots of time one tick long, each connection in one slot, so that
        # heartbeats are spread over the second: a viewer's slot comes every half a second (it
        # gets its empty FRAME if it would hear nothing for a second otherwise), a send-only
        # client's every second (its STATUS). A viewer gone leaves them at once
        # (``_unwatch``), a send-only client's entry lazily.
        ticks = max(1, round(tick_hz * HEARTBEAT_S))
        self._behind: dict[int, Viewer] = {}
        self._beats: list[dict[int, Viewer]] = [{} for _ in range(max(1, ticks // 2))]
        self._statuses: list[set[int]] = [set() for _ in range(ticks)]
        self._status_of: dict[int, int] = {}        # send-only connection -> its slot
        self._enrolled = 0
        self._slot_at: int | None = None            # the slot of time of the last tick
        self.delta = Delta()
        # A notice goes to everyone in the room: the room's hosts share one allowance.
        self.notices = TokenBucket(NOTICE_RATE_HZ, NOTICE_BURST, limit=REQUEST_ABUSE_LIMIT)
        self.hosts: set[int] = set()             # connections with a host token (the bars)
        self.entered = RegionClock(dims)         # when each entered its region (ENTERED)
        self.recorders: dict[int, str] = {}      # connection -> name: viewers that record
        self.recording = RecordingNotice()       # what the room was told of them
        self.tick_count = 0
        self._next_id = 1
        # Ids given back, oldest first, with the tick they were freed in: one is reused (after
        # the 65535th join) only once a tick has sent its leave, so no frame names two people.
        self._freed: dict[int, int] = {}
        self._names: dict[str, set[int]] = {}          # name_key -> ids holding that name
        self._watching: dict[str, int] = {}            # name_key -> viewers with that name
        self._last_stale_check = float("-inf")
        self._counts_sent: tuple[int, int] = (-1, -1)
        self._snapshot: tuple[int, bytes] | None = None   # (tick, bytes)
        # Cluster only (hub.cluster): what other hubs hold, kept here by the backplane.
        self.remote_viewers = 0          # viewers of this room on other hubs
        self.unseen_participants = 0     # participants elsewhere not held in ``remote``
        self._remote_left: set[int] = set()
        self.joining = 0                 # HELLOs admitted by the cluster, not yet joined

    # -- membership ------------------------------------------------------------------------------

    @property
    def empty(self) -> bool:
        """No local connection is in the room (remote participants do not keep it)."""
        return (not self.by_conn and not self.viewers and not self.send_only
                and not self.joining and not self.held)

    def connections(self) -> list[int]:
        """Every local connection of the room, senders, viewers and send-only, in order."""
        return sorted(set(self.by_conn) | set(self.viewers) | self.send_only)

    @property
    def watchers(self) -> int:
        """Viewers of the room, on this hub and (in a cluster) on the others."""
        return len(self.viewers) + self.remote_viewers

    def counts(self) -> tuple[int, int]:
        """(watchers, participants) room-wide, as STATUS reports them."""
        return (self.watchers,
                len(self.local) + len(self.remote) + self.unseen_participants)

    def welcome(self, pid: int, options: WelcomeOptions | None = None) -> bytes:
        return Welcome(epoch=self.epoch, participant_id=pid, model_id=self.model_id,
                       dims=self.dims, tick_hz=self.tick_hz, stale_after=self.stale_after,
                       options=options).serialize()

    def join(self, conn: int, hello: Hello, now: float, pid: int | None = None,
             options: WelcomeOptions | None = None, snapshot: bool = True) -> list[bytes]:
        """Admit a connection; return the messages it gets at once (WELCOME, MODEL, snapshot;
        the snapshot left out with ``snapshot=False``: the caller sends ``snapshot_parts``).

        ``pid`` is an id already allocated room-wide (a cluster); without it the room picks one.
        Every message is built before anything changes, so a join that fails leaves nothing.
        """
        if conn in self.by_conn or conn in self.viewers or conn in self.send_only:
            raise ProtocolError("already joined", ErrorCode.BAD_STATE)
        if pid is not None and pid in self.local:
            return self._resume(conn, hello, now, pid, options, snapshot)
        sender = bool(hello.roles & ROLE_SEND)
        allocated = sender and pid is None
        if not sender:
            pid = 0
        elif pid is None:
            if len(self.local) + len(self.remote) >= self.max_participants:
                raise LimitError(f"room holds at most {self.max_participants} senders",
                                 ErrorCode.FULL)
            pid = self._free_id()
        assert pid is not None
        out = self._greeting(hello, pid, options)
        # -- nothing has changed yet; from here nothing raises --
        if sender:
            if pid in self.remote:      # a stale remote copy of a reused id
                self.remote_leave((pid,))
                self._remote_left.discard(pid)
            if allocated:
                self._take_id(pid)
            p = Participant(pid, hello.name, conn, last_seen=now)
            self.local[pid] = self.by_conn[conn] = self.participants[pid] = p
            self._named(p)
            self.delta.joins.add(pid)
        return self._attach(conn, hello, now, snapshot, out)

    def _greeting(self, hello: Hello, pid: int, options: WelcomeOptions | None) -> list[bytes]:
        """WELCOME, and MODEL for a viewer whose HELLO named another model."""
        out = [self.welcome(pid, options)]
        if hello.roles & ROLE_VIEW and hello.model_id != self.model_id:
            out.append(ModelMsg(self.model_id, self.model_data).serialize())
        return out

    def _attach(self, conn: int, hello: Hello, now: float, snapshot: bool,
                out: list[bytes]) -> list[bytes]:
        """Connection ``conn`` as a viewer (its snapshot, if ``snapshot``) or a send-only
        client (STATUS); ``out`` with what it gets."""
        if hello.roles & ROLE_VIEW:
            if snapshot:
                out.append(b"".join(self.viewer_snapshot(self.watchers + 1)))
            key = name_key(hello.name)
            self.viewers[conn] = Viewer(conn, last_sent=now, name_key=key)
            self._watching[key] = self._watching.get(key, 0) + 1
            if len(self.participants) > self.full_view_limit:
                self._empty_joiners.add(conn)   # its snapshot is empty (``viewer_snapshot``)
        else:
            self.send_only.add(conn)
            out.append(Status(*self.counts()).serialize())
        self._enrol(conn)
        return out

    def _enrol(self, conn: int) -> None:
        """Give connection ``conn`` its heartbeat slot (in turn: spread evenly)."""
        self._enrolled += 1
        v = self.viewers.get(conn)
        if v is not None:
            self._beats[self._enrolled % len(self._beats)][conn] = v
        elif conn not in self._status_of:
            slot = self._status_of[conn] = self._enrolled % len(self._statuses)
            self._statuses[slot].add(conn)

    def _resume(self, conn: int, hello: Hello, now: float, pid: int,
                options: WelcomeOptions | None, snapshot: bool) -> list[bytes]:
        """Participant ``pid`` (held since its connection was lost, or still on an older one)
        goes on on connection ``conn``: viewers see no leave and no join."""
        p = self.local[pid]
        out = self._greeting(hello, pid, options)
        if p.conn:
            self.detach(p.conn)
        self.held.discard(pid)
        p.conn, p.last_seen = conn, now
        self.by_conn[conn] = p
        return self._attach(conn, hello, now, snapshot, out)

    def detach(self, conn: int) -> None:
        """Forget connection ``conn`` but not its participant (a resume moved it)."""
        self._unsubscribe(conn)
        self.hosts.discard(conn)
        self.recorders.pop(conn, None)
        self._unwatch(self.viewers.pop(conn, None))
        self.send_only.discard(conn)
        p = self.by_conn.pop(conn, None)
        if p is not None:
            p.conn = 0

    def hold(self, conn: int) -> int:
        """Connection ``conn`` was lost: keep its participant, stale, for a resume; its id."""
        p = self.by_conn.get(conn)
        self.detach(conn)
        if p is None:
            return 0
        self.held.add(p.pid)
        if not p.stale:
            p.stale = True
            self.delta.stale.add(p.pid)
        return p.pid

    def drop(self, pid: int) -> None:
        """A held participant's grace is over: it leaves."""
        p = self.local.get(pid)
        if p is None or pid not in self.held or p.conn:
            return
        self.held.discard(pid)
        del self.local[pid], self.participants[pid]
        self._gone(p)

    def leave(self, conn: int) -> Participant | None:
        """Forget a connection; return its participant record if it was a sender."""
        self._unsubscribe(conn)
        self.hosts.discard(conn)
        self.recorders.pop(conn, None)
        self._unwatch(self.viewers.pop(conn, None))
        self.send_only.discard(conn)
        p = self.by_conn.pop(conn, None)
        if p is not None:
            del self.local[p.pid], self.participants[p.pid]
            self._gone(p)
        return p

    def _gone(self, p: Participant) -> None:
        """Local participant ``p`` left: viewers hear it, its name and its id are free."""
        pid = p.pid
        self.delta.leaves.add(pid)
        self.delta.points.discard(pid)
        self.delta.joins.discard(pid)
        self._unnamed(p)
        self._freed.pop(pid, None)
        self._freed[pid] = self.tick_count

    # -- names -----------------------------------------------------------------------------------

    def _named(self, p: Participant) -> None:
        self._names.setdefault(name_key(p.name), set()).add(p.pid)
        self.subs.order.add(p.pid, p.name)

    def _unnamed(self, p: Participant) -> None:
        self.subs.order.remove(p.pid, p.name)
        key = name_key(p.name)
        pids = self._names.get(key)
        if pids is not None:
            pids.discard(p.pid)
            if not pids:
                del self._names[key]

    def _unwatch(self, v: Viewer | None) -> None:
        """A viewer gone: its name, its heartbeat slot and its place behind go with it (a room
        whose every tick had news kept them all: an idle tick was their only sweep)."""
        if v is not None:
            for wheel in self._beats:
                wheel.pop(v.conn, None)
            self._told_full.discard(v.conn)
            self._empty_joiners.discard(v.conn)
            self._behind.pop(v.conn, None)
            n = self._watching.get(v.name_key, 0) - 1
            if n > 0:
                self._watching[v.name_key] = n
            else:
                self._watching.pop(v.name_key, None)

    def watched_by(self, name: str) -> bool:
        """Whether a viewer here joined under a name that reads as ``name`` (a teacher's grid
        is a viewer: its name is taken on a class link too)."""
        return name_key(name) in self._watching

    def holders(self, name: str) -> set[int]:
        """Ids of the participants (local, held or remote) whose name reads as ``name``
        (``protocol.name_key``: case, width and normal form aside)."""
        return set(self._names.get(name_key(name), ()))

    def kick(self, pid: int) -> tuple[int, str]:
        """The connection and name of participant ``pid``, for a host to remove (the shell
        closes it; the name is barred)."""
        p = self.local.get(pid)
        if p is None:
            where = "on another hub" if pid in self.remote else "in this room"
            raise ProtocolError(f"no participant {pid} {where}", ErrorCode.BAD_FIELD)
        return p.conn, p.name

    def _free_id(self) -> int:
        """The id a new sender gets: the next unused one, and after 65535 joins the id freed
        longest ago whose leave a tick has sent (O(1): no scan of the id space)."""
        if self._next_id <= MAX_ID:
            return self._next_id
        freed = self._freed
        while freed:
            pid, tick = next(iter(freed.items()))
            if pid not in self.participants:
                if tick >= self.tick_count:     # its leave has not gone out yet: nor the rest
                    break
                return pid
            del freed[pid]                   # taken meanwhile (a cluster's id): not free
        raise LimitError("room has no free participant id; try again", ErrorCode.FULL)

    def _take_id(self, pid: int) -> None:
        if pid == self._next_id:
            self._next_id += 1
        self._freed.pop(pid, None)

    # -- points ----------------------------------------------------------------------------------

    def point(self, conn: int, q: bytes, now: float) -> bool:
        """A sender's latest point; return whether it changed what viewers see."""
        p = self.by_conn.get(conn)
        if p is None:
            raise ProtocolError("this connection has no send role", ErrorCode.NOT_SENDER)
        if len(q) != self.dims:
            raise ProtocolError(f"this room's points have {self.dims} coordinates",
                                ErrorCode.BAD_FIELD)
        p.last_seen = now
        record = p.head + q
        if record == p.record and not p.stale:
            return False
        p.record = record
        p.stale = False
        self.delta.points.add(p.pid)
        return True

    # -- frames ----------------------------------------------------------------------------------

    def check_stale(self, now: float) -> None:
        """Mark local participants silent for ``stale_after`` s (at most every 1 s); remote ones
        are marked by the hub that holds them."""
        if now - self._last_stale_check < STALE_CHECK_INTERVAL_S:
            return
        self._last_stale_check = now
        limit = now - self.stale_after
        for p in self.local.values():
            if not p.stale and p.last_seen < limit:
                p.stale = True
                self.delta.stale.add(p.pid)

    def build(self, delta: Delta, local_only: bool = False, watchers: int | None = None) -> Frame:
        """The one FRAME builder: ``delta`` from the current state (every participant if
        ``delta.full``), of everyone or of this hub's participants only."""
        ps: Mapping[int, Participant] = self.local if local_only else self.participants
        watchers = self.watchers if watchers is None else watchers
        if delta.full:
            every = sorted(ps.values(), key=lambda p: p.pid)
            return Frame(self.tick_count, FLAG_FULL,
                         b"".join(p.record for p in every if p.record is not None),
                         tuple((p.pid, p.name) for p in every), (),
                         tuple(p.pid for p in every if p.stale), watchers)
        joins = tuple((pid, ps[pid].name) for pid in sorted(delta.joins) if pid in ps)
        # Record order carries no meaning, so the hot set of points is not sorted.
        if delta.all_points:     # (a stale point only with its stale mark: points clear it)
            points = b"".join(r for p in ps.values() if (r := p.record) is not None
                              and (not p.stale or p.pid in delta.stale))
        else:
            points = b"".join(r for pid in delta.points
                              if pid in ps and (r := ps[pid].record) is not None)
        stale = tuple(pid for pid in sorted(delta.stale) if pid in ps and ps[pid].stale)
        gone = self.remote if local_only else {}
        leaves = tuple(pid for pid in sorted(delta.leaves)
                       if pid not in ps and pid not in gone)
        return Frame(self.tick_count, 0, points, joins, leaves, stale, watchers)

    def encode(self, delta: Delta) -> bytes:
        """A FRAME for ``delta`` as bytes (a full snapshot if ``delta.full``)."""
        if delta.full:
            return self.snapshot()
        return self.build(delta).serialize()

    def snapshot(self, watchers: int | None = None) -> bytes:
        """A full FRAME: every participant, point and stale mark (``snapshot_parts`` joined)."""
        return b"".join(self.snapshot_parts(watchers))

    def snapshot_parts(self, watchers: int | None = None) -> tuple[bytes, bytes]:
        """A full FRAME as two parts: the body, shared by every viewer that joins in this tick
        (one buffer, not a copy each), and the watcher count, its last field.

        Encoded at most once per tick: a room of thousands costs milliseconds to encode, and
        viewers joining in a loop must not make the hub do it each time. A snapshot from earlier
        in this tick is still right for a new viewer, because every change since the last tick
        is in ``delta``, which that viewer gets at the next tick.
        """
        if self._snapshot is None or self._snapshot[0] != self.tick_count:
            full = Delta()
            full.full = True
            data = self.build(full, watchers=0).serialize()
            self._snapshot = (self.tick_count, data[:-1])   # watchers 0 packs as one byte
        count = self.watchers if watchers is None else watchers
        return self._snapshot[1], bytes(msgpack.packb(count))

    def tick(self, now: float, blocked: Callable[[int], bool],
             moving: Callable[[int], bool] = lambda conn: False) -> TickOutput:
        """Turn the changes since the last tick into frames.

        ``blocked(conn)`` says whether a viewer's connection is backed up; such a viewer, and one
        whose next frame is not due yet, is skipped and its changes are coalesced. A viewer
        blocked for ``slow_close`` seconds is closed unless ``moving(conn)`` (its link still
        makes progress: slow is not dead). Anyone who would hear nothing for ``HEARTBEAT_S``
        otherwise gets a frame anyway (an empty FRAME, or STATUS), in its own slot of the
        second. A tick with nothing new looks only at viewers behind and at those of its slot:
        an idle viewer costs a tick nothing.
        """
        self.tick_count += 1
        self.check_stale(now)
        delta, self.delta = self.delta, Delta()
        self.entered.update(self.participants, delta, now)
        counts = self.counts()
        counts_changed = counts != self._counts_sent
        self._counts_sent = counts
        sends: list[tuple[bytes, list[int]]] = []
        close: list[int] = []
        self._full_view(sends, now)         # first: a viewer now past the limit gets no points
        whole = len(self.viewers) > len(self.subs)     # any viewer sees the whole room
        shared: bytes | None = self.encode(delta) if (delta or counts_changed) and whole \
            else None
        slots = self._slots(now)
        if shared is not None:              # every viewer gets it, or is behind
            in_sync = self._tick_all(now, delta, blocked, moving, sends, close)
            if in_sync:
                sends.append((shared, in_sync))
        else:                               # only viewers behind, and heartbeats due
            beats = self._tick_idle(now, slots, blocked, moving, sends, close)
            if beats:
                sends.append((self.build(Delta()).serialize(), beats))
        # STATUS once a second with the counts as they are: at most that often (viewers churning
        # through a big room must not make every sender hear each change) and at least that
        # often (the heartbeat), each send-only client in its own slot of the second.
        self._tick_subscribed(now, delta, blocked, moving, sends, close)
        status = self._status_due(slots)
        if status:
            sends.append((Status(*counts).serialize(), status))
        told = self.recording.due(self.recorders, now)
        if told is not None:
            sends.append((told, self.connections()))
        return TickOutput(sends, close)

    def _tick_all(self, now: float, delta: Delta, blocked: Callable[[int], bool],
                  moving: Callable[[int], bool], sends: list[tuple[bytes, list[int]]],
                  close: list[int]) -> list[int]:
        """A tick with a shared frame: every viewer is looked at; the viewers it goes to."""
        in_sync: list[int] = []
        beats: list[int] = []               # subscribed viewers quiet for half a second
        subscribed = self.subs.of
        for v in self.viewers.values():
            if v.conn in subscribed:        # its group's frame (``_tick_subscribed``)
                if (v.pending is None and v.last_sent < now - HEARTBEAT_S / 2
                        and now >= v.next_due and not blocked(v.conn)):
                    beats.append(v.conn)
                    self._sent(v, now)
                continue
            if now < v.next_due or blocked(v.conn):
                self._held_back(v, delta, now, moving, close)
                continue
            v.blocked_since = None
            if v.pending is not None:
                v.pending.merge(delta)
                sends.append((self.encode(v.pending), [v.conn]))
                v.pending = None
                self._behind.pop(v.conn, None)
            else:
                in_sync.append(v.conn)
            self._sent(v, now)
        if beats:
            sends.append((self.build(Delta()).serialize(), beats))
        return in_sync

    def _tick_idle(self, now: float, slots: range, blocked: Callable[[int], bool],
                   moving: Callable[[int], bool], sends: list[tuple[bytes, list[int]]],
                   close: list[int]) -> list[int]:
        """A tick with nothing new: viewers behind get what they missed once they may, and the
        viewers of this tick's heartbeat slots that would otherwise hear nothing for a second
        are returned for an empty FRAME. No other viewer is looked at."""
        empty = Delta()
        viewers = self.viewers
        for conn, v in list(self._behind.items()):
            if viewers.get(conn) is not v or v.pending is None:
                del self._behind[conn]
            elif now < v.next_due or blocked(conn):
                self._held_back(v, empty, now, moving, close)
            else:
                v.blocked_since = None
                sends.append((self.encode(v.pending), [conn]))
                v.pending = None
                del self._behind[conn]
                self._sent(v, now)
        beats: list[int] = []
        period = len(self._beats)
        for k in slots:
            # Sent to since this, it hears something again within a second at the slot's next
            # turn (half a second on, in the slots' own time: a late tick changes nothing).
            quiet_since = (k + period) / self.tick_hz - HEARTBEAT_S
            wheel = self._beats[k % period]
            for conn, v in list(wheel.items()):
                if viewers.get(conn) is not v:
                    del wheel[conn]
                elif v.pending is None and v.last_sent < quiet_since:
                    if now < v.next_due or blocked(conn):
                        self._held_back(v, empty, now, moving, close)
                    else:
                        v.blocked_since = None
                        beats.append(conn)
                        self._sent(v, now)
        return beats

    def _held_back(self, v: Viewer, delta: Delta, now: float, moving: Callable[[int], bool],
                   close: list[int]) -> None:
        """``v`` may not be sent to now (blocked, or not due): it is behind; closed once blocked
        past its patience with its link not moving."""
        self._hold(v, delta, now, v.next_due <= now)
        self._behind[v.conn] = v
        if (v.blocked_since is not None and now - v.blocked_since > self.slow_close
                and not moving(v.conn)):
            close.append(v.conn)

    def _sent(self, v: Viewer, now: float) -> None:
        v.last_sent = now
        if v.interval:
            v.next_due = now + v.interval - 0.5 / self.tick_hz

    def _slots(self, now: float) -> range:
        """The slots of time (one tick long) since the last tick's, this one's included: a
        late tick visits the slots it skipped."""
        at = int(now * self.tick_hz)
        last, self._slot_at = self._slot_at, at
        if last is None:
            return range(at, at + 1)
        return range(max(last + 1, at - len(self._statuses) + 1), at + 1)

    def _status_due(self, slots: range) -> list[int]:
        """The send-only clients whose STATUS slot is among ``slots``."""
        due: list[int] = []
        for k in slots:
            slot = self._statuses[k % len(self._statuses)]
            for conn in list(slot):
                if conn in self.send_only:
                    due.append(conn)
                else:
                    slot.discard(conn)
                    self._status_of.pop(conn, None)
        return due

    @staticmethod
    def _hold(v: Viewer, delta: Delta, now: float, blocked: bool) -> None:
        """Coalesce ``delta`` into what ``v`` missed. Past ``PENDING_MAX`` points that becomes
        "every point when it drains" (no names: the size a slow link can carry), past as many
        joins, leaves and stale marks "a snapshot": what a viewer that never reads holds stays
        small, however big the room (the snapshot itself is encoded once a tick and shared)."""
        pending = v.pending
        if pending is None:
            pending = v.pending = Delta()
        if not pending.full:
            pending.merge(delta)
            if len(pending.points) > PENDING_MAX:     # then: every point, no names (cheap)
                pending.points, pending.all_points = set(), True
            if pending.members() > PENDING_MAX:      # many joins or leaves: a snapshot
                v.pending = Delta(full=True)
        if blocked and v.blocked_since is None:
            v.blocked_since = now

    def pace(self, conn: int, hz: float) -> bool:
        """Send viewer ``conn`` at most ``hz`` frames a second (its link's rate); whether that
        changed its rate."""
        v = self.viewers.get(conn)
        if v is None:
            return False
        interval = 0.0 if hz >= self.tick_hz else 1.0 / hz
        changed, v.interval = interval != v.interval, interval
        return changed

    # -- subscriptions (protocol.md, *Subscriptions*; the groups are ``subscriptions.py``'s) ------

    def subscribe(self, conn: int, want: Want) -> None:
        """Viewer ``conn`` shows ``want`` from the next tick (its group's FULL frame first)."""
        v = self.viewers.get(conn)
        if v is None:
            raise ProtocolError("SUBSCRIBE and MEMBERS are for viewers", ErrorCode.BAD_STATE)
        first = conn in self._summary_only      # its own first SUBSCRIBE (the hub made one)
        self._summary_only.discard(conn)
        v.pending = None                # what it missed of the whole room matters no more
        self._behind.pop(conn, None)
        self.subs.subscribe(conn, want)
        if first:                       # protocol.md: the SUMMARY at once after the first
            self.subs.owed.add(conn)

    def members(self, region: int, offset: int, count: int) -> Members:
        """A MEMBERS answer: a page of region ``region``'s active members in seat order."""
        return self.subs.members(self.participants, region, offset, count, self.tick_count)

    def _unsubscribe(self, conn: int) -> None:
        self.subs.drop(conn)
        self._summary_only.discard(conn)

    def viewer_snapshot(self, watchers: int | None = None) -> tuple[bytes, bytes]:
        """A joining viewer's snapshot (``snapshot_parts``); past the full-view limit an empty
        FULL frame: it sees participants once it subscribes."""
        if len(self.participants) <= self.full_view_limit:
            return self.snapshot_parts(watchers)
        data = Frame(self.tick_count, FLAG_FULL, b"", (), (), (), 0).serialize()
        count = self.watchers if watchers is None else watchers
        return data[:-1], bytes(msgpack.packb(count))

    def _tick_subscribed(self, now: float, delta: Delta, blocked: Callable[[int], bool],
                         moving: Callable[[int], bool], sends: list[tuple[bytes, list[int]]],
                         close: list[int]) -> None:
        """Each subscription group's frame (encoded once, to its viewers
        that may be sent to: the others get the group's FULL frame when they may); SUMMARY."""
        if not self.subs:
            return
        viewers = self.viewers

        def ready(conn: int) -> bool:
            v = viewers[conn]
            if now < v.next_due or blocked(conn):
                if v.blocked_since is None and v.next_due <= now:
                    v.blocked_since = now
                if (v.blocked_since is not None and now - v.blocked_since > self.slow_close
                        and not moving(conn)):
                    close.append(conn)
                return False
            v.blocked_since = None
            return True

        out = self.subs.tick(self.tick_count, self.participants, delta, self.watchers, ready)
        out += self.subs.summary(self.tick_count, self.participants, now, self.counts()[1])
        for _, conns in out:                # sent to (a viewer with nothing new is not: its
            for conn in conns:              # heartbeat comes due as for any viewer)
                self._sent(viewers[conn], now)
        sends += out

    def _full_view(self, sends: list[tuple[bytes, list[int]]], now: float) -> None:
        """Past ``full_view_limit`` participants a viewer that never subscribed gets an ERROR
        saying why (once) and the SUMMARY only. The whole room again, as a snapshot its link
        takes when it may, once the room is ``FULL_VIEW_MARGIN`` under the limit and has not
        been over it for ``FULL_VIEW_BACK_S``: a room at its limit with one sender coming and
        going sent every such viewer a snapshot at each dip (and a slow one overflowed)."""
        limit = self.full_view_limit
        if self._empty_joiners:
            # Joined past the limit (an empty snapshot), the room back under it by this tick:
            # the room whole, or it would take the room's changes to an empty table.
            under = len(self.participants) <= limit
            for conn in self._empty_joiners:
                v = self.viewers.get(conn)
                if under and v is not None and conn not in self.subs:
                    v.pending = Delta(full=True)
                    self._behind[conn] = v
            self._empty_joiners.clear()
        if len(self.participants) > limit:
            self._over_at = now
            if len(self.viewers) > len(self.subs):
                newly = [conn for conn in self.viewers if conn not in self.subs]
                for conn in newly:
                    self.subscribe(conn, NOTHING)
                    self._summary_only.add(conn)
                told = [conn for conn in newly if conn not in self._told_full]
                self._told_full.update(told)
                if told:
                    sends.append((ErrorMsg(ErrorCode.FULL, (
                        f"this room has more than {limit} participants: SUBSCRIBE to the "
                        "ones you show; SUMMARY only until then")).serialize(), told))
        elif (self._summary_only and now - self._over_at >= FULL_VIEW_BACK_S
              and len(self.participants) <= limit - max(1, limit * FULL_VIEW_MARGIN)):
            for conn in list(self._summary_only):
                self._unsubscribe(conn)
                v = self.viewers[conn]
                v.pending = Delta(full=True)        # sent as any frame: when it may
                self._behind[conn] = v

__all__ = ("Delta", "Participant", "Room", "TickOutput", "Viewer")
