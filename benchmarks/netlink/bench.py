"""One profile end to end: namespaces, hub, room, impaired side, the schedule, the figures.

The bench process stays in the host's namespace and only starts children inside the two it
makes (``ip netns exec``); whatever happens, ``run_profile`` stops its children and removes
the namespaces before it returns or raises.
"""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from benchmarks.report import ROOT

from . import analyse, netns
from .profiles import Profile

HUB_PORT = 8765
ROOM = "netlink"
READY_TIMEOUT_S = 60.0


class Child:
    """A child process in a namespace, its stdout lines read by a thread."""

    def __init__(self, ns: str, args: list[str], log: IO[str]) -> None:
        self.proc = subprocess.Popen(netns.in_ns(ns, sys.executable, *args), cwd=ROOT,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=log, text=True)
        self.lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line.strip())
        self.lines.put("")

    def expect(self, word: str, timeout: float) -> str:
        deadline = time.monotonic() + timeout
        while True:
            try:
                line = self.lines.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                raise TimeoutError(f"{word!r} not said in {timeout:.0f} s") from None
            if line.startswith(word):
                return line[len(word):].strip()
            if line == "" and self.proc.poll() is not None:
                raise RuntimeError(f"child exited ({self.proc.returncode}) before {word!r}")

    def go(self, t0: float) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(f"go {t0!r}\n")
        self.proc.stdin.flush()

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)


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
    started = time.monotonic()
    children: list[Child] = []
    tmp = tempfile.TemporaryDirectory(prefix="netlink-")
    work = keep or Path(tmp.name)
    work.mkdir(parents=True, exist_ok=True)
    log = (work / f"{p.name}.log").open("w")
    try:
        netns.create(netns.Shape(p.rate_kbit, p.loss))
        children.append(Child(netns.HUB_NS, ["-m", "emolink", "hub", "--host", "0.0.0.0",
                                             "--port", str(HUB_PORT), *p.hub_args], log))
        room_cfg = {"port": HUB_PORT, "room": ROOM, "wanderers": p.wanderers, "rate": 10.0,
                    "probe_period": 0.5, "move_s": 0.0 if p.still else p.move_s,
                    "settle_s": p.settle_s + (p.move_s if p.still else 0.0),
                    "out": str(work / "room.npz")}
        room = Child(netns.HUB_NS, ["-m", "benchmarks.netlink.room", json.dumps(room_cfg)], log)
        children.append(room)
        room.expect("ready", READY_TIMEOUT_S)
        imp_cfg = {"hub": [netns.HUB_ADDR, HUB_PORT], "room": ROOM, "delay_s": p.delay_ms / 1e3,
                   "jitter_s": p.jitter_ms / 1e3, "sender": p.sender,
                   "move_s": 0.0 if p.still else p.move_s,
                   "settle_s": p.settle_s + (p.move_s if p.still else 0.0),
                   "out": str(work / "impaired.npz")}
        imp = Child(netns.CLIENT_NS, ["-m", "benchmarks.netlink.impaired",
                                      json.dumps(imp_cfg)], log)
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
    finally:
        for child in reversed(children):
            child.stop()
        netns.cleanup()
        log.close()
        tmp.cleanup()


def measure(p: Profile, room: Any, imp: Any, down: float, up: float, seconds: float) -> Result:
    rmeta, imeta = json.loads(str(room["meta"])), json.loads(str(imp["meta"]))
    t0 = rmeta["t0"]
    move_end = t0 + p.move_s
    probe, own = rmeta["probe"], rmeta["own"]
    states = imp["states"]
    sender_pids = sorted(set(imp["send_pid"].tolist()) - {0})
    hist = analyse.History(np.concatenate([room["send_pid"], imp["send_pid"]]),
                           np.concatenate([room["send_q"], imp["send_q"]]),
                           np.concatenate([room["send_t"], imp["send_t"]]))
    last = {pid: q for pid, q in hist.last().items() if pid in own}
    final_sender = int(states[-1, 6]) if p.sender and len(states) else 0
    if final_sender and final_sender in hist.q:
        last[final_sender] = int(hist.q[final_sender][-1])
    tables = (imp["table_t"], imp["table_n"], imp["table_id"], imp["table_q"])

    def pick(prefix: str, data: Any, pid: int) -> tuple[np.ndarray, np.ndarray]:
        sel = data[f"{prefix}_pid"] == pid
        return data[f"{prefix}_t"][sel], data[f"{prefix}_q"][sel]

    mt, mq = pick("send", room, probe)
    moving = mt >= t0
    st, sq = pick("seen", imp, probe)
    lat = analyse.move_latencies(mt[moving], mq[moving], st, sq)
    stale = analyse.table_staleness(hist, sorted(last), *tables, t0, move_end)
    matched, total, after = analyse.converged(last, *tables, move_end)
    receiver = Side(analyse.spread(lat), (len(lat), int(moving.sum())), analyse.spread(stale),
                    (matched, total), after, int(states[-1, 2] - states[0, 2]),
                    analyse.stall_view(states, 1, t0, t0, t0 + p.move_s + p.settle_s).ids)
    for s in p.stalls:
        v = analyse.stall_view(states, 1, t0 + s.start, t0 + s.end, t0 + p.move_s + p.settle_s)
        receiver.noticed.append(v.noticed_s)
        receiver.back.append(v.back_s)
        receiver.fresh.append(analyse.fresh_after(mt, mq, st, sq, t0 + s.end))
    sender = None
    if p.sender:
        lat_s: list[float] = []
        for pid in sender_pids:
            a, b = pick("send", imp, pid)
            c, d = pick("obs", room, pid)
            lat_s += analyse.move_latencies(a[a >= t0], b[a >= t0], c, d)
        obs_last = [int(q) for q in room["obs_q"][room["obs_pid"] == final_sender][-1:]]
        ok = int(bool(obs_last) and final_sender in last and obs_last[0] == last[final_sender])
        sent = int((imp["send_t"] >= t0).sum())
        sender = Side(analyse.spread(lat_s), (len(lat_s), sent), None, (ok, 1), None,
                      int(states[-1, 5] - states[0, 5]),
                      analyse.stall_view(states, 4, t0, t0, t0 + p.move_s + p.settle_s).ids)
        for s in p.stalls:
            v = analyse.stall_view(states, 4, t0 + s.start, t0 + s.end,
                                   t0 + p.move_s + p.settle_s)
            sender.noticed.append(v.noticed_s)
            sender.back.append(v.back_s)
            gone = room["obsleave_t"][np.isin(room["obsleave_pid"], sender_pids)
                                      & (room["obsleave_t"] >= t0 + s.start)]
            sender.left.append(float(gone.min() - t0 - s.start) if gone.size else None)
    # Leaves while the run lasts: at its end the room's peers close, and a viewer may see it.
    run_end = t0 + p.move_s + p.settle_s
    obs_leave_t, seen_leave_t = room["obsleave_t"], imp["seenleave_t"]
    leaves = int((np.isin(room["obsleave_pid"], sender_pids) & (obs_leave_t < run_end)).sum()
                 + ((seen_leave_t >= t0) & (seen_leave_t < run_end)).sum())
    cuts = sum(t >= t0 for t in imeta["hub_closed_at"])
    closes = analyse.hub_cuts(rmeta["metrics0"], rmeta["metrics1"])
    notes = [f"{who} reconnected; its last failure: {imeta[who + '_reason']}"
             for who, side in (("receiver", receiver), ("sender", sender))
             if side is not None and side.reconnects and imeta.get(who + "_reason")]
    if closes:
        notes.append(f"the hub's /metrics counted {closes} closes of its own (not the peer's)")
    if rmeta["wanderers_lost"]:
        notes.append(f"{rmeta['wanderers_lost']} wanderers lost their connection")
    return Result(p, receiver, sender, down, up, cuts, leaves, seconds, notes)
