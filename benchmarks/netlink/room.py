"""The hub's side (run in the hub's namespace): a room of wanderers, a probe, an observer.

- ``wanderers`` light raw senders (benchmarks/rawclient.py) on emolink's own wandering walk
  (glide to a waypoint, rest, go on), sampled at ``rate`` Hz and sent only when the quantised
  point changed, as ``Sender`` does; each send logged;
- a probe sender that jumps to a new random point every ``probe_period`` seconds (its moves
  are the point updates whose latency the impaired receiver reports);
- an observer, the project's own ``Receiver`` on loopback, logging every point and leave of a
  participant that is not ours (the impaired side's sender).

It scrapes the hub's ``/metrics`` at ``T0`` and at the end (the hub's closes, by reason).

``python -m benchmarks.netlink.room '{"port": 8765, ...}'``
"""

from __future__ import annotations

import asyncio
import json
import random
import sys
import time
import urllib.request
from typing import Any

import numpy as np

from benchmarks.rawclient import RawPeer, open_peers, point_frame
from emolink.protocol import ROLE_SEND, Frame
from emolink.receiver import Receiver
from emolink.sender.motion import Wander

from .child import Log, qcode, ready_then_go, save, sleep_until

STEP_S = 0.01


def scrape(port: int) -> str:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/metrics", timeout=5) as r:
        return str(r.read().decode())


async def connect(port: int, n: int, room: str, deadline: float) -> list[RawPeer]:
    """Open ``n`` wanderers, retrying while the hub is still starting."""
    while True:
        try:
            return await open_peers("127.0.0.1", port, n, room, ROLE_SEND, None, "w",
                                    batch=100, timeout=60.0)
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.2)


class Observer:
    """Points and leaves of participants that are not ours, as the observer sees them."""

    def __init__(self, own: set[int]) -> None:
        self.own = own
        self.points = Log()
        self.leaves = Log()

    def on_frame(self, frame: Frame, now: float) -> None:
        for pid in frame.leaves:
            if pid not in self.own:
                self.leaves.add(pid, 0, now)
        rec = frame.records(2)
        for pid, q in zip(rec["id"].tolist(), rec["q"], strict=True):
            if pid not in self.own:
                self.points.add(pid, qcode(q), now)


class Walks:
    """Every wanderer's walk (emolink's own ``Wander``: glides and rests), quantised."""

    def __init__(self, n: int, seed: int) -> None:
        self.walks = [Wander(seed * 100_000 + i) for i in range(n)]

    def q(self, idx: np.ndarray, t: float) -> np.ndarray:
        """Points ``(len(idx), 2)`` uint8 at time ``t`` for wanderers ``idx``."""
        xy = np.array([self.walks[i].at(t) for i in idx.tolist()]).reshape(-1, 2)
        q: np.ndarray = np.rint((np.clip(xy, -1.0, 1.0) + 1.0) * 127.0).astype(np.uint8)
        return q


def first(peers: list[RawPeer], probe: RawPeer, walks: Walks, sends: Log) -> np.ndarray:
    """Everyone's first point, before T0: every participant has a last point from the start."""
    now = time.monotonic()
    q = walks.q(np.arange(len(peers)), 0.0)
    for p, qi in zip([*peers, probe], [*q, np.array([127, 127], np.uint8)], strict=True):
        p.send(point_frame(qi.tobytes()))
        sends.add(p.pid, qcode(qi), now)
    return q.astype(np.int32)


async def wander(peers: list[RawPeer], probe: RawPeer, walks: Walks, last: np.ndarray,
                 cfg: dict[str, Any], t0: float, sends: Log) -> None:
    """Move every wanderer and the probe until ``T0 + move_s``; log every send."""
    pids = np.array([p.pid for p in peers])
    groups = max(1, round(1.0 / (cfg["rate"] * STEP_S)))
    rng = random.Random(cfg.get("seed", 0))
    probe_next, k = t0, 0
    while (now := time.monotonic()) < t0 + cfg["move_s"]:
        idx = np.arange(k % groups, len(peers), groups)
        k += 1
        q = walks.q(idx, now - t0)
        changed = (q != last[idx]).any(axis=1)
        for i, qi in zip(idx[changed].tolist(), q[changed], strict=True):
            peers[i].send(point_frame(qi.tobytes()))
            sends.add(int(pids[i]), qcode(qi), now)
        last[idx] = q
        if now >= probe_next:
            qp = bytes([rng.randrange(255), rng.randrange(255)])
            probe.send(point_frame(qp))
            sends.add(probe.pid, qcode(qp), now)
            probe_next += cfg["probe_period"]
        await sleep_until(t0 + k * STEP_S)


async def main(cfg: dict[str, Any]) -> None:
    port, room = cfg["port"], cfg["room"]
    start = time.monotonic()
    peers = await connect(port, cfg["wanderers"] + 1, room, start + 15.0)
    probe, peers = peers[-1], peers[:-1]
    own = {p.pid for p in peers} | {probe.pid}
    observer = Observer(own)
    watch = Receiver(f"ws://127.0.0.1:{port}", room, name="observer",
                     on_frame=observer.on_frame)
    watch.start()
    await watch.wait_connected(15.0)
    sends = Log()
    walks = Walks(len(peers), cfg.get("seed", 0))
    last = first(peers, probe, walks, sends)
    t0 = await ready_then_go({"probe": probe.pid, "own": sorted(own)})
    metrics0 = scrape(port)
    await wander(peers, probe, walks, last, cfg, t0, sends)
    await sleep_until(t0 + cfg["move_s"] + cfg["settle_s"])
    metrics1 = scrape(port)
    lost = sum(p.closed for p in peers) + probe.closed
    save(cfg["out"], {"probe": probe.pid, "own": sorted(own), "t0": t0, "metrics0": metrics0,
                      "metrics1": metrics1, "wanderers_lost": lost,
                      "observer_reconnects": watch.reconnects},
         **sends.arrays("send"), **observer.points.arrays("obs"),
         **observer.leaves.arrays("obsleave"))
    await watch.close()
    for p in [*peers, probe]:
        if p.transport is not None:
            p.transport.close()
    print("done", flush=True)


if __name__ == "__main__":
    asyncio.run(main(json.loads(sys.argv[1])))
