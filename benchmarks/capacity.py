"""Hub capacity: a hub process under load from a light generator process (this one).

For each configuration: senders x rate x receivers -> points in/s, updates delivered/s, hub CPU,
hub RSS, delivery latency p50/p99; the same for the hub in per-update forwarding mode, so the
saving of tick batching is a ratio measured in one run.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from benchmarks.rawclient import Motion, RawPeer, open_peers, point_frame
from emolink.model import EmotionModel
from emolink.protocol import ROLE_SEND, ROLE_VIEW
from emolink.simulate import cpu_seconds, hub_process

PROBES = 5                # receivers that also measure latency
# msgpack: bytes taken by an int starting with this byte (other first bytes are fixints: 1)
TICK_SIZE = {0xCC: 2, 0xCD: 3, 0xCE: 5, 0xCF: 9}
BIN_HEADER = {0xC4: 2, 0xC5: 3, 0xC6: 5}     # bin8/16/32: header bytes including the length


def rss_bytes(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    return 0


@dataclass
class LoadResult:
    senders: int
    rate: float
    receivers: int
    mode: str
    points_per_s: float
    delivered_per_s: float
    hub_cpu_percent: float
    hub_rss_mb: float
    p50_ms: float
    p99_ms: float
    cpu_us_per_update: float
    hub_points_per_s: float
    generator_cpu_percent: float

    def row(self) -> list[Any]:
        return [self.mode, self.senders, f"{self.rate:g}", self.receivers,
                f"{self.points_per_s:,.0f}", f"{self.hub_points_per_s:,.0f}",
                f"{self.delivered_per_s:,.0f}",
                f"{self.hub_cpu_percent:.0f}", f"{self.hub_rss_mb:.0f}",
                f"{self.p50_ms:.1f}", f"{self.p99_ms:.1f}", f"{self.cpu_us_per_update:.2f}",
                f"{self.generator_cpu_percent:.0f}"]


class _Counter:
    def __init__(self, max_id: int = 65536) -> None:
        self.records = 0
        self.last_q = np.zeros((max_id, 2), dtype=np.uint8)
        self.last_t = np.zeros(max_id, dtype=np.float64)
        self.latencies: list[np.ndarray] = []
        self.measuring = False

    def on_message(self, peer: RawPeer, payload: bytes, now: float) -> None:
        if not self.measuring or payload[:2] != b"\x98\x11":   # only FRAMEs are counted
            return
        at = 2 + TICK_SIZE.get(payload[2], 1) + 1             # past type, tick and flags
        head = BIN_HEADER.get(payload[at])
        if head is None:
            return
        n = int.from_bytes(payload[at + 1:at + head], "big") // 4
        self.records += n
        if peer.probe and n:                    # type: ignore[attr-defined]
            points = payload[at + head:at + head + 4 * n]
            rec = np.frombuffer(points, dtype=[("id", ">u2"), ("q", "u1", (2,))])
            ids = rec["id"].astype(np.int64)
            match = (self.last_q[ids] == rec["q"]).all(axis=1)
            self.latencies.append(now - self.last_t[ids[match]])


async def _run(host: str, port: int, hub_pid: int, senders: int, rate: float, receivers: int,
               seconds: float, mode: str, hub_points: Callable[[], int]) -> LoadResult:
    counter = _Counter()
    model_id = EmotionModel.builtin().id
    viewers = await open_peers(host, port, receivers, "bench", ROLE_VIEW, model_id, "v",
                               on_message=counter.on_message)
    for i, v in enumerate(viewers):
        v.probe = i < PROBES                   # type: ignore[attr-defined]
    peers = await open_peers(host, port, senders, "bench", ROLE_SEND, None, "s")
    pids = np.array([p.pid for p in peers])
    motion = Motion(senders)
    step = 0.01
    groups = max(1, round(1.0 / (rate * step)))          # senders split over `groups` steps
    frames = {}

    def frame_of(q: bytes) -> bytes:
        f = frames.get(q)
        if f is None:
            f = frames[q] = point_frame(q)
        return f

    sent = 0
    t0 = time.monotonic()
    warm = 1.0
    cpu0 = rss = 0.0
    k = 0
    while (t := time.monotonic() - t0) < seconds + warm:
        if not counter.measuring and t >= warm:
            counter.measuring = True
            cpu0 = cpu_seconds(hub_pid)
            gen0 = cpu_seconds(os.getpid())
            hub0 = hub_points()
            sent = 0
            tm0 = time.monotonic()
        idx = np.arange(k % groups, senders, groups)
        qs = motion.q(idx, t)
        now = time.monotonic()
        counter.last_q[pids[idx]] = qs
        counter.last_t[pids[idx]] = now
        raw = qs.tobytes()
        for j, i in enumerate(idx.tolist()):
            peers[i].send(frame_of(raw[2 * j:2 * j + 2]))
        sent += len(idx)
        k += 1
        await asyncio.sleep(max(0.0, t0 + k * step - time.monotonic()))
    elapsed = time.monotonic() - tm0
    cpu = cpu_seconds(hub_pid) - cpu0
    gen_cpu = cpu_seconds(os.getpid()) - gen0
    await asyncio.sleep(1.2)                  # the hub's next stats line covers the window's end
    hub_in = hub_points() - hub0
    rss = rss_bytes(hub_pid)
    counter.measuring = False
    for p in [*peers, *viewers]:
        if p.transport is not None:
            p.transport.close()
    lat = np.concatenate(counter.latencies) * 1000 if counter.latencies else np.array([np.nan])
    delivered = counter.records / elapsed
    return LoadResult(senders, rate, receivers, mode, sent / elapsed, delivered,
                      100 * cpu / elapsed, rss / 2**20, float(np.percentile(lat, 50)),
                      float(np.percentile(lat, 99)),
                      1e6 * cpu / max(counter.records, 1), hub_in / elapsed,
                      100 * gen_cpu / elapsed)


async def measure(senders: int, rate: float, receivers: int, seconds: float,
                  mode: str = "batched", repeats: int = 1,
                  python_flags: tuple[str, ...] = (), full_view: bool = True) -> LoadResult:
    """Median (by delivered/s) of ``repeats`` runs, each on a fresh hub process (its
    interpreter given ``python_flags``). The receivers never subscribe: with ``full_view`` the
    hub's ``--full-view-limit`` is raised to the room's size so that they get every point, the
    load this measures (past the default 1000 they would get the summary only); off for a hub
    of a commit without the option."""
    from emolink.hub.config import raise_open_file_limit

    raise_open_file_limit()
    results = []
    extra: tuple[str, ...] = ("--forward-each",) if mode == "per-update" else ()
    if full_view:
        extra += ("--full-view-limit", str(max(senders, 1000)))
    for _ in range(repeats):
        async with hub_process(20.0, (*extra, "--stats-interval", "0.25"),
                               quiet=False, python_flags=python_flags) as (url, pid, log):
            host, port = url[5:].split(":")

            def hub_points() -> int:
                totals = [line for line in log if " stats " in line]
                return int(totals[-1].split("points_total=")[1].split()[0]) if totals else 0
            results.append(await _run(host, int(port), pid, senders, rate, receivers, seconds,
                                      mode, hub_points))
        await asyncio.sleep(0.5)
    results.sort(key=lambda r: r.delivered_per_s)
    return results[len(results) // 2]


def median(values: list[float]) -> float:
    return statistics.median(values)


if __name__ == "__main__":
    import sys
    s, r, v, sec = (float(a) for a in sys.argv[1:5])
    mode = sys.argv[5] if len(sys.argv) > 5 else "batched"
    with contextlib.suppress(KeyboardInterrupt):
        res = asyncio.run(measure(int(s), r, int(v), sec, mode))
        print(res)


FULL_SWEEP = ((200, 10.0, 10), (1000, 10.0, 50), (4000, 10.0, 100))
RATIO_CONFIG = (500, 10.0, 20)
QUICK_SWEEP = ((100, 10.0, 5),)
QUICK_RATIO = (100, 10.0, 5)


def sweep_table(quick: bool = False) -> str:
    """Run the sweep and the batching ratio; return the BENCHMARKS.md section."""
    seconds, repeats = (2.0, 1) if quick else (8.0, 3)
    configs = QUICK_SWEEP if quick else FULL_SWEEP
    ratio_cfg = QUICK_RATIO if quick else RATIO_CONFIG
    rows = [asyncio.run(measure(s, r, v, seconds, "batched", repeats)) for s, r, v in configs]
    batched = asyncio.run(measure(*ratio_cfg, seconds, "batched", repeats))
    each = asyncio.run(measure(*ratio_cfg, seconds, "per-update", repeats))
    ratio = each.cpu_us_per_update / batched.cpu_us_per_update
    big = max(rows, key=lambda r: r.senders * r.rate)
    ok = lambda c: "yes" if c else "**no**"  # noqa: E731
    lines = [
        "## Hub capacity (`scripts/bench`)", "",
        f"The hub in its own process (`emolink hub`, uvloop, 20 Hz ticks); a light generator in "
        f"another (`benchmarks/rawclient.py`: pre-encoded frames, every sender's point changing "
        f"at its rate, receivers counting records; {PROBES} of them match records to send "
        f"times for latency). {seconds:g} s measured after 1 s of warm-up; each row the median "
        f"of {repeats} runs on a fresh hub. Delivered = point records received by all "
        "receivers; CPU is the hub process's user + system time.", "",
        "| mode | senders | Hz | receivers | points sent/s | hub points in/s | "
        "updates delivered/s | hub CPU % | hub RSS MB | p50 ms | p99 ms | hub CPU us/update | "
        "generator CPU % |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in [*rows, batched, each]:
        lines.append("| " + " | ".join(str(c) for c in r.row()) + " |")
    lines += [
        "", "| target | measured | met |", "|---|---:|:---|",
        f"| one hub ingests >= 40k points/s (4000 senders x 10 Hz) | "
        f"{big.hub_points_per_s:,.0f}/s from {big.senders} senders | "
        f"{ok(big.hub_points_per_s >= 40000 * 0.98 and big.senders >= 4000)} |",
        f"| serves >= 100 receivers with p99 <= 100 ms | {big.receivers} receivers, p99 "
        f"{big.p99_ms:.1f} ms | {ok(big.receivers >= 100 and big.p99_ms <= 100)} |",
        f"| batching uses >= 5x less hub CPU per delivered update | {ratio:.1f}x "
        f"({each.cpu_us_per_update:.2f} vs {batched.cpu_us_per_update:.2f} us, "
        f"{ratio_cfg[0]} senders x {ratio_cfg[2]} receivers) | {ok(ratio >= 5)} |",
    ]
    if quick:
        lines.append("\n(quick smoke run: small loads, not the targets' configuration)")
    return "\n".join(lines)
