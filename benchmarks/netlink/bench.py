"""One profile end to end: namespaces, hub, room, impaired side, the schedule, the figures.

The bench process stays in the host's namespace and only starts children inside the two it
makes (``ip netns exec``); whatever happens, ``run_profile`` stops its children and removes
the namespaces before it returns or raises.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import analyse, netns
from .proc import Proc
from .profiles import Profile

HUB_PORT = 8765
ROOM = "netlink"
READY_TIMEOUT_S = 60.0


@dataclass
class Side:
    """One impaired client's figures (None: not measured for this side)."""

    latency: tuple[float, float, float] | None = None     # s
    moves: tuple[int, int] = (0, 0)                       # shown, made
    staleness: tuple[float, float, float] | None = None   # s
    converged: tuple[int, int] = (0, 0)
    converged_after: float | None = None
    reconnects: int = 0
    ids: list[int] = field(default_factory=list)
    noticed: list[float | None] = field(default_factory=list)   # per stall, s after start
    back: list[float | None] = field(default_factory=list)      # per stall, s after return
    fresh: list[float | None] = field(default_factory=list)     # per stall, s after return
    left: list[float | None] = field(default_factory=list)      # seen leaving, s after start


@dataclass
class Result:
    profile: Profile
    receiver: Side
    sender: Side | None
    down_bps: float                 # IP bytes/s on the client's link while moving
    up_bps: float
    frames_per_s: float             # FRAMEs the receiver had a second, while moving
    cuts: int
    leaves_seen: int                # the impaired sender leaving (observer), anyone (receiver)
    seconds: float
    notes: list[str] = field(default_factory=list)


def _schedule(p: Profile, t0: float) -> list[tuple[float, str, Any]]:
    events: list[tuple[float, str, Any]] = [(t0, "count", 0), (t0 + p.move_s, "count", 1)]
    for s in p.stalls:
        events += [(t0 + s.start, "stall", (s.direction, True)),
                   (t0 + s.end, "stall", (s.direction, False))]
    return sorted(events, key=lambda e: e[0])


def run_profile(p: Profile, keep: Path | None = None) -> Result:
    """Run one profile (``p.move_s + p.settle_s`` seconds plus setup) and measure it."""
    netns.ensure_tools()
    with netns.exclusive():
        return _run_profile(p, keep)


def _run_profile(p: Profile, keep: Path | None) -> Result:
    started = time.monotonic()
    children: list[Proc] = []
    tmp = tempfile.TemporaryDirectory(prefix="netlink-")
    work = keep or Path(tmp.name)
    work.mkdir(parents=True, exist_ok=True)
    log = (work / "children.log").open("w")
    hub_log = (work / "hub.log").open("w")
    try:
        netns.create(netns.Shape(p.rate_kbit, p.loss))
        children.append(Proc([sys.executable, "-m", "emolink", "hub", "--host", "0.0.0.0",
                              "--port", str(HUB_PORT), *p.hub_args], hub_log, netns.HUB_NS))
        room_cfg = {"port": HUB_PORT, "room": ROOM, "wanderers": p.wanderers, "rate": 10.0,
                    "probe_period": 0.5, "move_s": 0.0 if p.still else p.move_s,
                    "settle_s": p.settle_s + (p.move_s if p.still else 0.0),
                    "out": str(work / "room.npz")}
        room = Proc([sys.executable, "-m", "benchmarks.netlink.room", json.dumps(room_cfg)], log,
                    netns.HUB_NS)
        children.append(room)
        room.expect("ready", READY_TIMEOUT_S)
        imp_cfg = {"hub": [netns.HUB_ADDR, HUB_PORT], "room": ROOM, "delay_s": p.delay_ms / 1e3,
                   "jitter_s": p.jitter_ms / 1e3, "sender": p.sender,
                   "move_s": 0.0 if p.still else p.move_s,
                   "settle_s": p.settle_s + (p.move_s if p.still else 0.0),
                   "out": str(work / "impaired.npz")}
        imp = Proc([sys.executable, "-m", "benchmarks.netlink.impaired", json.dumps(imp_cfg)], log,
                   netns.CLIENT_NS)
        children.append(imp)
        imp.expect("ready", READY_TIMEOUT_S)
        t0 = time.monotonic() + 0.3
        room.go(t0)
        imp.go(t0)
        counts: list[netns.Counters] = []
        for at, what, arg in _schedule(p, t0):
            time.sleep(max(0.0, at - time.monotonic()))
            if what == "count":
                counts.append(netns.counters())
            else:
                netns.stall(*arg)
        end = t0 + p.move_s + p.settle_s
        for child in (room, imp):
            child.expect("done", max(1.0, end - time.monotonic()) + 30.0)
        down, up = counts[0].ip_rates(counts[1])
        return measure(p, np.load(work / "room.npz"), np.load(work / "impaired.npz"),
                       down, up, time.monotonic() - started)
    except (TimeoutError, RuntimeError) as exc:
        # The children's stderr (the hub's log among them) says why; the folder goes away.
        words = []
        for f in (hub_log, log):
            f.flush()
            words += Path(f.name).read_text(errors="replace").splitlines()[-8:]
        raise RuntimeError(f"profile {p.name}: {exc}; the hub's and the children's last "
                           "words:\n" + "\n".join(words)) from exc
    finally:
        for child in reversed(children):
            child.stop()
        netns.cleanup()
        log.close()
        hub_log.close()
        tmp.cleanup()


class Logs:
    """The two children's logs of one run, and what every figure needs from them."""

    def __init__(self, p: Profile, room: Any, imp: Any) -> None:
        self.p, self.room, self.imp = p, room, imp
        self.rmeta, self.imeta = json.loads(str(room["meta"])), json.loads(str(imp["meta"]))
        self.t0 = float(self.rmeta["t0"])
        self.move_end = self.t0 + p.move_s
        self.end = self.move_end + p.settle_s
        self.states = imp["states"]
        self.sender_pids = sorted(set(imp["send_pid"].tolist()) - {0})
        self.hist = analyse.History(*(np.concatenate([room[f"send_{c}"], imp[f"send_{c}"]])
                                      for c in ("pid", "q", "t")))
        own = set(self.rmeta["own"])
        self.last = {pid: q for pid, q in self.hist.last().items() if pid in own}
        self.final_sender = int(self.states[-1, 6]) if p.sender and len(self.states) else 0
        if self.final_sender in self.hist.q:
            self.last[self.final_sender] = int(self.hist.q[self.final_sender][-1])
        self.tables = (imp["table_t"], imp["table_n"], imp["table_id"], imp["table_q"])

    def pick(self, data: Any, prefix: str, pid: int) -> tuple[np.ndarray, np.ndarray]:
        sel = data[f"{prefix}_pid"] == pid
        return data[f"{prefix}_t"][sel], data[f"{prefix}_q"][sel]

    def stall_views(self, column: int) -> list[analyse.StallView]:
        return [analyse.stall_view(self.states, column, self.t0 + s.start, self.t0 + s.end,
                                   self.end) for s in self.p.stalls]

    def receiver(self) -> Side:
        t0 = self.t0
        mt, mq = self.pick(self.room, "send", self.rmeta["probe"])
        moving = mt >= t0
        st, sq = self.pick(self.imp, "seen", self.rmeta["probe"])
        lat = analyse.move_latencies(mt[moving], mq[moving], st, sq)
        stale = analyse.table_staleness(self.hist, sorted(self.last), *self.tables, t0,
                                        self.move_end)
        matched, total, after = analyse.converged(self.last, *self.tables, self.move_end)
        views = self.stall_views(1)
        return Side(analyse.spread(lat), (len(lat), int(moving.sum())), analyse.spread(stale),
                    (matched, total), after, int(self.states[-1, 2] - self.states[0, 2]),
                    analyse.stall_view(self.states, 1, t0, t0, self.end).ids,
                    [v.noticed_s for v in views], [v.back_s for v in views],
                    [analyse.fresh_after(mt, mq, st, sq, t0 + s.end) for s in self.p.stalls])

    def sender(self) -> Side:
        t0, room = self.t0, self.room
        lat: list[float] = []
        for pid in self.sender_pids:
            a, b = self.pick(self.imp, "send", pid)
            c, d = self.pick(room, "obs", pid)
            lat += analyse.move_latencies(a[a >= t0], b[a >= t0], c, d)
        shown = room["obs_q"][room["obs_pid"] == self.final_sender][-1:].tolist()
        ok = int(bool(shown) and shown[0] == self.last.get(self.final_sender))
        views = self.stall_views(4)
        left: list[float | None] = []
        for s in self.p.stalls:
            gone = room["obsleave_t"][np.isin(room["obsleave_pid"], self.sender_pids)
                                      & (room["obsleave_t"] >= t0 + s.start)]
            left.append(float(gone.min() - t0 - s.start) if gone.size else None)
        return Side(analyse.spread(lat), (len(lat), int((self.imp["send_t"] >= t0).sum())),
                    None, (ok, 1), None, int(self.states[-1, 5] - self.states[0, 5]),
                    analyse.stall_view(self.states, 4, t0, t0, self.end).ids,
                    [v.noticed_s for v in views], [v.back_s for v in views], [], left)

    def leaves(self) -> int:
        """The impaired sender leaving (at the observer), anyone leaving (at the receiver),
        while the run lasts: at its end the room's peers close, and a viewer may see that."""
        obs_t, seen_t = self.room["obsleave_t"], self.imp["seenleave_t"]
        return int((np.isin(self.room["obsleave_pid"], self.sender_pids) & (obs_t < self.end)
                    ).sum() + ((seen_t >= self.t0) & (seen_t < self.end)).sum())

    def frames_per_s(self) -> float:
        t = self.states[:, 0]
        i0, i1 = np.searchsorted(t, [self.t0, self.move_end])
        i1 = min(int(i1), len(t) - 1)
        return float((self.states[i1, -1] - self.states[i0, -1]) / max(t[i1] - t[i0], 1e-9))

    def notes(self, sides: dict[str, Side | None]) -> list[str]:
        notes = [f"{who} reconnected; its last failure: {self.imeta[who + '_reason']}"
                 for who, side in sides.items()
                 if side is not None and side.reconnects and self.imeta.get(who + "_reason")]
        closes = analyse.hub_cuts(self.rmeta["metrics0"], self.rmeta["metrics1"])
        if closes:
            notes.append(f"the hub's /metrics counted {closes} closes with a reason other "
                         "than 'peer'")
        if self.rmeta["wanderers_lost"]:
            notes.append(f"{self.rmeta['wanderers_lost']} wanderers lost their connection")
        return notes


def measure(p: Profile, room: Any, imp: Any, down: float, up: float, seconds: float) -> Result:
    logs = Logs(p, room, imp)
    receiver = logs.receiver()
    sender = logs.sender() if p.sender else None
    cuts = sum(t >= logs.t0 for t in logs.imeta["hub_closed_at"])
    return Result(p, receiver, sender, down, up, logs.frames_per_s(), cuts, logs.leaves(),
                  seconds, logs.notes({"receiver": receiver, "sender": sender}))
