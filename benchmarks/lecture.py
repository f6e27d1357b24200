"""A lecture of 10,000 (issue 30, item 6): one room, subscribed viewers, the teacher's summary.

``python -m benchmarks.lecture [--quick] [--no-cluster | --no-one] [--no-gprs] [--senders N]
[--viewers N] [--seconds S] [--keep DIR] [--out FILE | --no-write]`` writes the ``lecture``
section of BENCHMARKS.md. One room of 10,000 senders (wandering in bursts, 0.2 changes a second
on average), 200 viewers each showing 30 faces (a window of the seat order, paging now and then)
and one teacher's overview (SUBSCRIBE to nothing: the SUMMARY only); first on one hub process,
then on two hubs over a real three-master Redis Cluster (senders and viewers half on each, the
teacher on the first). The load is raw websocket clients (``benchmarks.lecture_clients``) in
child processes of their own; each hub is a process of its own, its CPU read from
/proc/PID/stat, its memory from /proc/PID/status, its ticks from its /metrics. With root the
hubs run at nice -10 and the viewers' processes at -5 (the machine is shared).

The single hub runs in a network namespace (``benchmarks.netlink.netns``; root) beside one more
viewer on a GPRS link (20 kbit/s both ways by tc, 500 ms each way by the delay proxy) showing
``GPRS_FACES`` faces: its IP bytes a second down, how stale its faces are (sampled 10 times a
second: 0 when a face shows the sender's latest point, else the age of the first change it has
not shown) and how often its SUMMARY comes. Without root, the GPRS row says so.

Latency of subscribed faces: for each change a viewer was shown of a face it already held, the
time from the sender's write to the viewer's read (the same monotonic clock in every process).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
import urllib.request
from dataclasses import replace
from pathlib import Path
from typing import IO, Any

import numpy as np

from benchmarks.capacity import rss_bytes
from benchmarks.lecture_report import (
    GPRS_DELAY_S,
    GPRS_FACES,
    GPRS_KBIT,
    Load,
    faces,
    gprs_figures,
    section,
)
from benchmarks.netlink import netns
from benchmarks.netlink.proc import Proc
from benchmarks.report import BENCHMARKS, write_section
from emolink.simulate import cpu_seconds

SECTION = "lecture"
HUB_PORT = 8765
HUB_ARGS = ("--max-participants", "10000", "--max-connections", "12000",
            "--max-handshakes", "2048", "--quiet")




# On a shared machine a process waiting for a core measures the queue, not itself: with root,
# the hubs run at nice -10 and the measuring viewers at -5 (the senders, the load, at 0).
HUB_NICE, VIEWER_NICE = -10, -5


def niced(level: int, argv: list[str]) -> list[str]:
    """``argv`` at nice ``level`` when we may (root); as it is otherwise. ``nice`` execs, so
    the process's pid is the one started."""
    return ["nice", "-n", str(level), *argv] if os.geteuid() == 0 and level else argv


def client(role: str, cfg: dict[str, Any], log: IO[str], ns: str | None = None) -> Proc:
    argv = [sys.executable, "-m", "benchmarks.lecture_clients", role, json.dumps(cfg)]
    return Proc(niced(0 if role == "senders" else VIEWER_NICE, argv), log, ns)


def start_hub(log: IO[str], extra: tuple[str, ...], ns: str | None = None) -> tuple[Proc, int]:
    """A hub process; (it, its port). In a namespace it listens on every address of it."""
    host, port = ("0.0.0.0", HUB_PORT) if ns else ("127.0.0.1", 0)
    hub = Proc(niced(HUB_NICE, [sys.executable, "-m", "emolink", "hub", "--host", host,
                                "--port", str(port), *HUB_ARGS, *extra]), log, ns)
    line = hub.expect("emolink hub listening on", 30.0)
    cmdline = Path(f"/proc/{hub.proc.pid}/cmdline").read_bytes()
    assert b"emolink" in cmdline, "the hub's pid is not the hub (ip netns exec forked?)"
    return hub, int(line.split()[0].rsplit(":", 1)[1])


def ticks(port: int, ns: str | None) -> dict[str, float]:
    """The hub's tick histogram (count, sum, at most 25 ms) from its /metrics."""
    url = f"http://127.0.0.1:{port}/metrics"
    if ns:
        code = f"import urllib.request; print(urllib.request.urlopen({url!r}, timeout=10).read()" \
               ".decode())"
        text = subprocess.run(netns.in_ns(ns, sys.executable, "-c", code), capture_output=True,
                              text=True, timeout=30).stdout
    else:
        with urllib.request.urlopen(url, timeout=10) as r:
            text = r.read().decode()

    def value(pattern: str) -> float:
        m = re.search(pattern + r" ([0-9.e+-]+)", text)
        return float(m.group(1)) if m else float("nan")
    return {"count": value(r"emolink_hub_tick_duration_seconds_count"),
            "sum": value(r"emolink_hub_tick_duration_seconds_sum"),
            "fast": value(r'emolink_hub_tick_duration_seconds_bucket\{le="0.025"\}')}


# -- one room, on one hub or two --------------------------------------------------------------

def run_room(load: Load, hubs: list[tuple[Proc, int]], work: Path, log: IO[str],
             ns: str | None = None, gprs: bool = False,
             others: list[int] | None = None) -> dict[str, Any]:
    """The lecture on ``hubs`` (senders and viewers spread over them, the teacher on the first);
    with ``gprs``, one more viewer on the GPRS link of the namespaces. ``others``: more pids
    whose CPU counts (Redis)."""
    pids = [h.proc.pid for h, _ in hubs]
    rss0 = [rss_bytes(p) for p in pids]
    kids: list[Proc] = []
    per = load.senders // load.procs
    try:
        sends: list[tuple[int, str]] = []
        for k in range(load.procs):
            n = per if k < load.procs - 1 else load.senders - per * (load.procs - 1)
            cfg: dict[str, Any] = {
                "host": "127.0.0.1", "port": hubs[k % len(hubs)][1], "n": n, "base": k * per,
                "rate": load.rate, "seed": k, "seconds": load.seconds,
                "out": str(work / f"send{k}.npz")}
            sends.append((k % len(hubs), cfg["out"]))
            kids.append(client("senders", cfg, log, ns))
        for kid in kids:
            kid.expect("ready", 300.0)
        seen: list[tuple[int, str]] = []
        for h, (_, port) in enumerate(hubs):
            cfg = {"host": "127.0.0.1", "port": port, "n": load.viewers // len(hubs),
                   "base": h * (load.viewers // len(hubs)), "faces": load.faces,
                   "participants": load.senders, "scroll_s": load.scroll_s, "teacher": h == 0,
                   "seed": 100 + h, "warm": load.warm, "seconds": load.seconds,
                   "out": str(work / f"view{h}.npz")}
            seen.append((h, cfg["out"]))
            kids.append(client("viewers", cfg, log, ns))
        if gprs:
            cfg = {"hub": [netns.HUB_ADDR, hubs[0][1]], "delay_s": GPRS_DELAY_S,
                   "faces": GPRS_FACES, "offset": load.senders // 2, "seconds": load.seconds,
                   "out": str(work / "gprs.npz")}
            kids.append(client("gprs", cfg, log, netns.CLIENT_NS))
        for kid in kids[load.procs:]:
            kid.expect("ready", 120.0)
        rss1 = [rss_bytes(p) for p in pids]
        t0 = time.monotonic() + 0.3
        for kid in kids:
            kid.go(t0)
        time.sleep(max(0.0, t0 + load.warm - time.monotonic()))
        every = pids + (others or [])
        m0 = [ticks(port, ns) for _, port in hubs]
        cpu0, w0 = [cpu_seconds(p) for p in every], time.monotonic()
        c0 = netns.counters() if gprs else None
        time.sleep(max(0.0, t0 + load.seconds - 0.2 - time.monotonic()))
        cpu1, w1 = [cpu_seconds(p) for p in every], time.monotonic()
        m1 = [ticks(port, ns) for _, port in hubs]
        c1 = netns.counters() if gprs else None
        for kid in kids:
            kid.expect("done", 120.0)
    finally:
        for kid in kids:
            kid.stop()
    cpu = [(b - a) / (w1 - w0) for a, b in zip(cpu0, cpu1, strict=True)]
    conns = [load.senders // len(hubs) + load.viewers // len(hubs) for _ in hubs]
    conns[0] += 1 + int(gprs)
    out: dict[str, Any] = {
        "cpu": cpu[:len(hubs)], "redis_cpu": sum(cpu[len(hubs):]),
        "kib_per_conn": [(b - a) / c / 1024 for a, b, c in zip(rss0, rss1, conns, strict=True)],
        "rss_mib": [b / 2**20 for b in rss1], "t0": t0, "load": os.getloadavg()[0],
        "niced": os.geteuid() == 0,
        "ticks_per_s": [(b["count"] - a["count"]) / (w1 - w0) for a, b in zip(m0, m1, strict=True)],
        "tick_ms": [1e3 * (b["sum"] - a["sum"]) / max(1.0, b["count"] - a["count"])
                    for a, b in zip(m0, m1, strict=True)],
        "slow_ticks": [1 - (b["fast"] - a["fast"]) / max(1.0, b["count"] - a["count"])
                       for a, b in zip(m0, m1, strict=True)]}
    out["join_retries"] = sum(json.loads(str(np.load(f)["meta"]))["retries"] for _, f in sends)
    out.update(faces(load, t0, sends, seen))
    if gprs and c0 is not None and c1 is not None:
        out["gprs"] = gprs_figures(load, t0, sends, np.load(work / "gprs.npz"),
                                   c0.ip_rates(c1)[0])
    return out


def summary_cost(n: int) -> dict[str, float]:
    """The hub's own summary path (``Subscriptions.summary``) on a pure room of ``n`` senders,
    200 new points before each computation: CPU ms per computation and the SUMMARY's bytes;
    then the room's whole tick with 200 windows (CPU ms a tick)."""
    from emolink.hub.room import Room
    from emolink.hub.subscriptions import NOTHING
    from emolink.protocol import ROLE_SEND, ROLE_VIEW, Hello

    room = Room("r", model_id="m", model_data=b"", dims=2, epoch=1, tick_hz=20.0,
                max_participants=n, full_view_limit=0)
    rng = np.random.default_rng(0)
    for i in range(n):
        room.join(i + 1, Hello("r", f"s{i:05d}", ROLE_SEND, None), 0.0)
        room.point(i + 1, rng.integers(0, 255, 2, dtype=np.uint8).tobytes(), 0.0)
    room.join(0, Hello("r", "teacher", ROLE_VIEW, "m"), 0.0)
    room.subscribe(0, NOTHING)
    took, size = [], 0
    for k in range(1, 21):
        for i in rng.integers(1, n + 1, 200).tolist():
            room.point(i, rng.integers(0, 255, 2, dtype=np.uint8).tobytes(), float(k))
        t = time.process_time()
        out = room.subs.summary(k, room.participants, float(k), n)
        took.append(time.process_time() - t)
        size = max(size, max((len(d) for d, _ in out), default=0))
    # The whole room's tick, pure (no sockets): 200 windows of 30 and the teacher, a tick's
    # worth of changes (rate x senders / 20) before each; CPU per tick.
    from emolink.hub.subscriptions import Want
    for v in range(1, 201):
        room.join(-v, Hello("r", f"v{v:03d}", ROLE_VIEW, "m"), 0.0)
        room.subscribe(-v, Want(int(rng.integers(0, max(1, n - 30))), 30))
    per_tick = max(1, round(n * Load.rate / 20))
    cpu, now = 0.0, 30.0
    for k in range(120):
        now += 0.05
        for i in rng.integers(1, n + 1, per_tick).tolist():
            room.point(i, rng.integers(0, 255, 2, dtype=np.uint8).tobytes(), now)
        t = time.process_time()
        room.tick(now, lambda conn: False)
        cpu += (time.process_time() - t) if k >= 20 else 0.0
    return {"ms": float(np.median(took)) * 1e3, "bytes": float(size), "tick_ms": cpu * 10}


def _tracebacks(out: dict[str, Any], work: Path) -> dict[str, Any]:
    """The hubs' tracebacks (their log, ``hub.log``): counted, the first kept; the load's
    (``load.log``: a proxy cancelled at the end says so there) counted apart."""
    text = (work / "hub.log").read_text(errors="replace")
    out["tracebacks"] = text.count("Traceback")
    if out["tracebacks"]:
        out["traceback"] = text[text.index("Traceback"):][:2000]
    out["load_tracebacks"] = (work / "load.log").read_text(errors="replace").count("Traceback")
    lost = [ln for ln in text.splitlines() if " unavailable (" in ln]
    out["redis_lost"] = len(lost)           # a hub lost a node (or fell behind): why, the first
    out["redis_lost_why"] = sorted({ln.split(" unavailable ", 1)[1][:90] for ln in lost})[:4]
    return out


def one_hub(load: Load, work: Path, gprs: bool) -> dict[str, Any]:
    ns = netns.HUB_NS if gprs else None
    hub: Proc | None = None
    with (work / "hub.log").open("w") as hub_log, (work / "load.log").open("w") as log:
        try:
            if gprs:
                netns.create(netns.Shape(GPRS_KBIT))
            hub, port = start_hub(hub_log, load.hub_extra, ns)
            out = run_room(load, [(hub, port)], work, log, ns, gprs)
        finally:
            if hub is not None:
                hub.stop()
            if gprs:
                netns.cleanup()
    return _tracebacks(out, work)


def two_hubs(load: Load, work: Path) -> dict[str, Any]:
    from benchmarks.cluster import redis_cluster

    hubs: list[tuple[Proc, int]] = []
    with (work / "hub.log").open("w") as hub_log, (work / "load.log").open("w") as log:
        with redis_cluster() as backend:
            try:
                for _ in range(2):
                    hubs.append(start_hub(hub_log, (*load.hub_extra, "--redis", backend.url)))
                time.sleep(1.0)                   # both joined the cluster
                out = run_room(load, hubs, work, log, others=backend.pids)
            finally:                              # the hubs go before their Redis does
                for h, _ in hubs:
                    h.stop()
    return _tracebacks(out, work)


# -- the section ------------------------------------------------------------------------------

QUICK = Load(senders=400, viewers=10, faces=10, scroll_s=3.0, warm=2.0, seconds=8.0, procs=2,
             hub_extra=("--full-view-limit", "100"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.lecture", description=__doc__)
    ap.add_argument("--quick", action="store_true", help="a small room for a few seconds")
    ap.add_argument("--no-cluster", action="store_true", help="one hub only")
    ap.add_argument("--no-one", action="store_true", help="the two hubs only")
    ap.add_argument("--senders", type=int, help="senders (default 10,000)")
    ap.add_argument("--viewers", type=int, help="viewers (default 200)")
    ap.add_argument("--seconds", type=float, help="length of a run (default 35)")
    ap.add_argument("--no-gprs", action="store_true", help="no GPRS viewer (no namespaces)")
    ap.add_argument("--out", default=str(BENCHMARKS), help="file to write (default BENCHMARKS.md)")
    ap.add_argument("--no-write", action="store_true", help="print the section only")
    ap.add_argument("--keep", metavar="DIR", help="keep the logs (hub, load, numpy) in DIR")
    args = ap.parse_args(argv)
    load = QUICK if args.quick else Load()
    load = replace(load, **{k: v for k in ("senders", "viewers", "seconds")
                            if (v := getattr(args, k)) is not None})
    gprs = not args.no_gprs and os.geteuid() == 0
    if gprs:
        netns.ensure_tools()
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="lecture-") as tmp:
        work = Path(args.keep or tmp)
        work.mkdir(parents=True, exist_ok=True)
        one = None
        if args.no_one:
            pass
        elif gprs:
            with netns.exclusive():
                one = one_hub(load, work, gprs=True)
        else:
            one = one_hub(load, work, gprs=False)
        print(json.dumps(one, default=str), file=sys.stderr, flush=True)
        two = None
        if not args.no_cluster:
            (work / "two").mkdir(exist_ok=True)
            two = two_hubs(replace(load, procs=max(2, load.procs)), work / "two")
            print(json.dumps(two, default=str), file=sys.stderr, flush=True)
    cost = summary_cost(load.senders)
    text = section(load, one, two, cost, time.monotonic() - started, args.quick)
    print(text)
    if not args.no_write:
        write_section(SECTION, text, Path(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
