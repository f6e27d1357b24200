"""``scripts/soak``: the long hardening runs against a hub process; figures to BENCHMARKS.md.

1. Mutation fuzz (>= 100k frames) beside a normal room: crashes, invalid values forwarded,
   the normal room's latency.
2. SIGKILL and restart with 200 receivers: time until every receiver holds the senders' latest
   points again, and how spread out the reconnections were (jitter).
3. A receiver that stops reading in a busy room: when the hub drops it, what it queued in the
   kernel for it, and the hub's memory growth.
4. A peer that vanishes without a close, and one that never joins: when each is removed.
5. 5000 idle connections: memory per connection, and the cap answered with 503; and 5000 idle
   viewers (``benchmarks/idle.py``): the hub's CPU and its tick rate with them.
6. Hostile peers (``benchmarks/hostile.py``): HELLO and close in one write, a ping flood from a
   peer that never reads (before and after HELLO), a burst of invalid frames and of points in
   one read, validly signed tokens with forbidden names: what the hub held in each.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import signal
import socket
import sys
import time
from typing import Any

from benchmarks.capacity import rss_bytes
from benchmarks.fuzz import fuzz
from benchmarks.hostile import (
    HOSTILE_NAMES,
    burst,
    errors_in,
    flood_pings,
    frame,
    ghost_joins,
    hello_answer,
    raw_token,
)
from benchmarks.idle import measure as idle_measure
from benchmarks.rawclient import RawPeer, open_peers
from benchmarks.report import write_section
from benchmarks.soak_attacks import rows as attack_rows
from benchmarks.soak_attacks import run_attacks
from emolink.hub.auth import mint_token
from emolink.hub.config import raise_open_file_limit
from emolink.protocol import ROLE_SEND, ROLE_VIEW, ErrorCode, Hello, Point, quantise
from emolink.receiver import Receiver
from emolink.sender import Sender
from emolink.simulate import HubProcess


def crashes(log: str) -> int:
    """Handler crashes and internal errors the hub logged."""
    return sum(1 for line in log.splitlines() if "Traceback" in line or " ERROR " in line
               or "handler failed" in line or "parser failed" in line)


async def soak_fuzz(frames: int) -> dict[str, Any]:
    hub = await HubProcess.start("--point-rate", "1000", quiet=False)
    try:
        report = await fuzz("127.0.0.1", hub.port, frames, seconds=600, peers=8)
        alive = hub.proc.returncode is None
    finally:
        log = await hub.stop()
    return {**report.summary(), "hub_crashes": crashes(log) + (0 if alive else 1)}


async def soak_restart(receivers: int, senders: int) -> dict[str, Any]:
    hub = await HubProcess.start(quiet=False)
    url, port = hub.url, hub.port
    rs = [Receiver(url, "class") for _ in range(receivers)]
    ss = [Sender(url, "class", f"s{i}") for i in range(senders)]
    for c in [*rs, *ss]:
        c.start()
    await asyncio.gather(*(c.wait_connected(30) for c in [*rs, *ss]))
    for i, s in enumerate(ss):
        s.set_point(i / senders * 2 - 1, 0.5)
    await asyncio.sleep(1.0)
    hub.proc.send_signal(signal.SIGKILL)
    await hub.stop()
    killed = time.monotonic()
    for i, s in enumerate(ss):                    # the points move while the hub is down
        s.set_point(0.5, i / senders * 2 - 1)
    hub = await HubProcess.start(port=port, quiet=False)
    reconnect_at: dict[int, float] = {}
    converged = None
    while time.monotonic() - killed < 30:
        for i, r in enumerate(rs):
            if i not in reconnect_at and r.connected.is_set():
                reconnect_at[i] = time.monotonic() - killed
        want = {s.participant_id: quantise(s._latest or (0, 0)) for s in ss}
        if all(r.table.snapshot() == want for r in rs) and len(want) == senders:
            converged = time.monotonic() - killed
            break
        await asyncio.sleep(0.05)
    times = sorted(reconnect_at.values())
    for c in [*rs, *ss]:
        await c.close()
    log = await hub.stop()
    return {"receivers": receivers, "senders": senders,
            "converged_s": None if converged is None else round(converged, 2),
            "reconnect_first_s": round(times[0], 2) if times else None,
            "reconnect_last_s": round(times[-1], 2) if times else None,
            "hub_crashes": crashes(log)}


def kernel_send_queue(port: int) -> int:
    """Largest send queue (bytes) among the hub's sockets on ``port`` (/proc/net/tcp)."""
    best = 0
    for path in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = open(path).read().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            local_port = int(f[1].rsplit(":", 1)[1], 16)
            if local_port == port:
                best = max(best, int(f[4].split(":")[0], 16))
    return best


async def soak_slow_receiver(senders: int) -> dict[str, Any]:
    hub = await HubProcess.start(quiet=False)
    url, port, pid = hub.url, hub.port, hub.pid
    loop = asyncio.get_running_loop()
    # A viewer on a slow link: small receive buffer, and soon it stops reading altogether.
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8192)
    sock.setblocking(False)
    await loop.sock_connect(sock, ("127.0.0.1", port))
    _, stuck = await loop.create_connection(
        lambda: RawPeer(f"127.0.0.1:{port}", "busy", "stuck", ROLE_VIEW, None), sock=sock)
    await stuck.joined
    healthy = Receiver(url, "busy")
    healthy.start()
    ss = [Sender(url, "busy", f"s{i}", rate=10) for i in range(senders)]
    for s in ss:
        s.start()
    await asyncio.gather(healthy.wait_connected(), *(s.wait_connected(30) for s in ss))
    rss0 = rss_bytes(pid)
    stuck.pause()                                  # it stops reading
    t0 = time.monotonic()
    peak_q = 0
    peak_rss = rss0
    gone = "leave room='busy' name='stuck'"    # a viewer: no id
    while not hub.logged(gone) and time.monotonic() - t0 < 60:
        t = time.monotonic() - t0
        for i, s in enumerate(ss):
            s.set_point(((t * 3 + i * 0.1) % 2) - 1, ((t * 2) % 2) - 1)
        peak_q = max(peak_q, kernel_send_queue(port))
        peak_rss = max(peak_rss, rss_bytes(pid))
        await asyncio.sleep(0.05)
    closed_after = time.monotonic() - t0 if hub.logged(gone) else None
    why = "write buffer" if hub.logged("closing stuck viewer") else "keepalive"
    # The healthy receiver kept up all along.
    want = {s.participant_id: quantise(s._latest or (0, 0)) for s in ss}
    for _ in range(100):
        if healthy.table.snapshot() == want:
            break
        await asyncio.sleep(0.05)
    ok = healthy.table.snapshot() == want
    for c in [healthy, *ss]:
        await c.close()
    await hub.stop()
    return {"closed_after_s": None if closed_after is None else round(closed_after, 1),
            "closed_by": why,
            "kernel_send_queue_peak_kib": round(peak_q / 1024, 1),
            "hub_rss_growth_mb": round((peak_rss - rss0) / 2**20, 2),
            "healthy_receiver_converged": ok}


async def soak_dead_peers() -> dict[str, Any]:
    hub = await HubProcess.start(quiet=False)
    url, port = hub.url, hub.port
    watcher = Receiver(url, "r")
    watcher.start()
    await watcher.wait_connected()
    loop = asyncio.get_running_loop()
    _, ghost = await loop.create_connection(
        lambda: RawPeer(f"127.0.0.1:{port}", "r", "ghost", ROLE_SEND, None), "127.0.0.1", port)
    await ghost.joined
    for _ in range(100):
        if "ghost" in watcher.table.names:
            break
        await asyncio.sleep(0.05)
    ghost.pause()                                  # no more reading: no pongs, no close
    first_data: list[float] = []

    class Idler(asyncio.Protocol):
        def data_received(self, data: bytes) -> None:
            first_data.append(time.monotonic())
    idler, _ = await loop.create_connection(Idler, "127.0.0.1", port)
    idler.write(b"GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13"
                b"\r\n\r\n")                       # upgrades, then never says HELLO
    t0 = time.monotonic()
    ghost_gone = idler_gone = None
    while time.monotonic() - t0 < 40 and (ghost_gone is None or idler_gone is None):
        if ghost_gone is None and "ghost" not in watcher.table.names:
            ghost_gone = time.monotonic() - t0
        if idler_gone is None and idler.is_closing():
            idler_gone = time.monotonic() - t0
        await asyncio.sleep(0.1)
    await watcher.close()
    await hub.stop()
    # first_data[0] is the 101 answer; the next arrival is the hub's close frame.
    told = first_data[1] - t0 if len(first_data) > 1 else None
    return {"vanished_peer_removed_s": None if ghost_gone is None else round(ghost_gone, 1),
            "never_joined_told_s": None if told is None else round(told, 1),
            "never_joined_closed_s": None if idler_gone is None else round(idler_gone, 1)}


async def soak_idle(n: int) -> dict[str, Any]:
    hub = await HubProcess.start("--max-connections", str(n))
    url, port = hub.url, hub.port
    await asyncio.sleep(0.5)
    rss0 = rss_bytes(hub.pid)
    peers = await open_peers("127.0.0.1", port, n, "idle", ROLE_SEND, None, "i", batch=250,
                             timeout=120)
    await asyncio.sleep(1.0)
    rss1 = rss_bytes(hub.pid)
    from websockets.asyncio.client import connect
    from websockets.exceptions import InvalidStatus
    status = None
    try:
        ws = await connect(url, compression=None)
        await ws.close()
    except InvalidStatus as exc:
        status = exc.response.status_code
    for p in peers:
        if p.transport is not None:
            p.transport.close()
    await hub.stop()
    return {"idle_connections": len(peers), "hub_rss_mb_before": round(rss0 / 2**20, 1),
            "hub_rss_mb_with_idle": round(rss1 / 2**20, 1),
            "kib_per_connection": round((rss1 - rss0) / len(peers) / 1024, 1),
            "next_connection_status": status}


async def soak_idle_viewers(quick: bool) -> dict[str, Any]:
    """Idle viewers (they read their heartbeats and answer the keepalive, no more): what they
    cost the hub's CPU and its tick (the quick run's figure is not held to the rate)."""
    out = await idle_measure(500 if quick else 5000, 0, 1, 5.0 if quick else 10.0)
    return {**out, "quick": quick}


SOAK_SECRET = "a-soak-secret-that-is-long-enough-0123456789"


async def soak_hostile(ghosts: int) -> dict[str, Any]:
    out: dict[str, Any] = {}
    # Ghosts: with --max-rooms N, N ghost joins in N rooms must not stop a real join after.
    hub = await HubProcess.start("--max-rooms", str(ghosts), quiet=False)
    t0 = time.monotonic()
    for how in ("close frame", "fin", "rst"):
        await ghost_joins(hub.port, ghosts // 3 + 1,
                          lambda i, how=how: Hello(f"g-{how}-{i}", "g", 3).serialize(), how)
    out["ghost_joins"] = 3 * (ghosts // 3 + 1)
    s = Sender(hub.url, "after-the-ghosts", "real")
    s.start()
    try:
        await s.wait_connected(10)
        out["real_join_after_ghosts"] = True
    except (TimeoutError, Exception):
        out["real_join_after_ghosts"] = False
    out["ghosts_s"] = round(time.monotonic() - t0, 1)
    await s.close()
    # A non-reader flooding pings, before and after HELLO: time to cut and the hub's memory.
    for join in (False, True):
        rss0 = peak = rss_bytes(hub.pid)

        def sample() -> None:
            nonlocal peak
            peak = max(peak, rss_bytes(hub.pid))
        took = await flood_pings(hub.port, join, 20.0, sample=sample)
        key = "ping_flood_joined" if join else "ping_flood_unjoined"
        out[key + "_cut_s"] = round(took, 2)
        out[key + "_rss_growth_mb"] = round((peak - rss0) / 2**20, 2)
    # One read full of invalid frames, and one full of points.
    msgs, close = await burst(hub.port, frame(b"\xc1") * 9000)
    out["bad_burst_frames"], out["bad_burst_errors"] = 9000, len(errors_in(msgs))
    out["bad_burst_close"] = close
    pts = b"".join(frame(Point.of((i % 200) / 100 - 1, 0).serialize()) for i in range(6500))
    msgs, close = await burst(hub.port, pts)
    out["point_burst_frames"], out["point_burst_rate_errors"] = 6500, len(errors_in(msgs))
    log = await hub.stop()
    out["crashes"] = crashes(log)
    # Hostile names in validly signed tokens: refused with AUTH, and the room goes on.
    hub = await HubProcess.start("--secret", SOAK_SECRET, quiet=False)
    view = Receiver(hub.url, "class", token=mint_token(SOAK_SECRET, "class", "v", "viewer"))
    view.start()
    await view.wait_connected(10)
    refused = 0
    for bad in HOSTILE_NAMES:
        msgs, close = await hello_answer(hub.port, Hello("class", "x", 1,
                                                          token=raw_token(SOAK_SECRET, bad)))
        refused += errors_in(msgs) == [ErrorCode.AUTH] and close == 1008
    frames0 = view.frames
    s = Sender(hub.url, "class", "s", token=mint_token(SOAK_SECRET, "class", "ok", "sender"))
    s.start()
    await s.wait_connected(10)
    s.set_point(1, 1)
    for _ in range(100):
        if list(view.table.snapshot().values()) == [quantise([1, 1])]:
            break
        await asyncio.sleep(0.05)
    out["hostile_names"], out["hostile_names_refused"] = len(HOSTILE_NAMES), refused
    out["room_goes_on"] = view.frames > frames0 and list(view.table.snapshot().values()) == [
        quantise([1, 1])] and view.reconnects == 0
    await s.close()
    await view.close()
    out["crashes"] += crashes(await hub.stop())
    return out


def section(results: dict[str, dict[str, Any]], took: float) -> str:
    from benchmarks.report import machine

    f, r, s, d, i, h = (results[k] for k in ("fuzz", "restart", "slow", "dead", "idle",
                                             "hostile"))
    iv = results["idle_viewers"]
    ok = lambda c: "yes" if c else "**no**"  # noqa: E731
    rows = [
        ("fuzz: frames thrown (>= 100k)", f"{f['frames_thrown']:,} frames, "
         f"{f['fuzz_connections']} connections", f["frames_thrown"] >= 100_000),
        ("fuzz: hub crashes (0)", f["hub_crashes"], f["hub_crashes"] == 0),
        ("fuzz: invalid values forwarded (0)", f["invalid_values_forwarded"],
         f["invalid_values_forwarded"] == 0),
        ("fuzz: ghost participants left behind (0)", f["ghosts_left"], f["ghosts_left"] == 0),
        ("fuzz: the normal room's point intact", "intact" if f["normal_point_wrong"] == 0
         else "**changed**", f["normal_point_wrong"] == 0),
        ("fuzz: normal room latency p50 / p99", f"{f['normal_latency_ms_p50']} / "
         f"{f['normal_latency_ms_p99']} ms", True),
        (f"SIGKILL + restart: {r['receivers']} receivers converge <= 10 s",
         f"{r['converged_s']} s (reconnections from {r['reconnect_first_s']} to "
         f"{r['reconnect_last_s']} s)", r["converged_s"] is not None and r["converged_s"] <= 10),
        ("stopped reader closed <= 30 s", f"{s['closed_after_s']} s (by {s['closed_by']})",
         s["closed_after_s"]
         is not None and s["closed_after_s"] <= 30),
        ("stopped reader: kernel send queue (hub holds <= 64 KiB)",
         f"{s['kernel_send_queue_peak_kib']} KiB", s["kernel_send_queue_peak_kib"] <= 64),
        ("stopped reader: hub memory growth < 5 MB", f"{s['hub_rss_growth_mb']} MB",
         s["hub_rss_growth_mb"] < 5),
        ("stopped reader: the healthy receiver kept up", s["healthy_receiver_converged"],
         s["healthy_receiver_converged"]),
        ("vanished peer removed <= 30 s", f"{d['vanished_peer_removed_s']} s",
         d["vanished_peer_removed_s"] is not None and d["vanished_peer_removed_s"] <= 30),
        ("never-joined connection closed at the join deadline (10 s)",
         f"close sent at {d['never_joined_told_s']} s, socket dropped at "
         f"{d['never_joined_closed_s']} s",
         d["never_joined_told_s"] is not None and d["never_joined_told_s"] <= 10.5),
        (f"{i['idle_connections']} idle connections on one hub", f"{i['kib_per_connection']} "
         f"KiB each ({i['hub_rss_mb_before']} -> {i['hub_rss_mb_with_idle']} MB)", True),
        ("the connection over the cap", f"HTTP {i['next_connection_status']}",
         i["next_connection_status"] == 503),
        (f"{iv['viewers']} idle viewers: the tick keeps its rate (>= 19 of 20 a second)",
         f"{iv['ticks_per_s']} ticks/s, {iv['ticks_over_25ms']} of {iv['ticks']} over 25 ms, "
         f"hub {iv['hub_cpu_percent']} % CPU, each viewer hearing "
         f"{iv['messages_per_connection_per_s']} messages/s",
         iv["ticks_per_s"] >= 19 or iv["quick"]),
        (f"{h['ghost_joins']} ghost joins (HELLO + close/FIN/RST in one write) into as many "
         "rooms as --max-rooms: a real join after them", f"joined: {h['real_join_after_ghosts']}"
         f" ({h['ghosts_s']} s)", h["real_join_after_ghosts"]),
        ("ping flood from a non-reader before HELLO: cut, hub memory growth < 5 MB",
         f"cut after {h['ping_flood_unjoined_cut_s']} s, "
         f"{h['ping_flood_unjoined_rss_growth_mb']} MB",
         h["ping_flood_unjoined_cut_s"] < 20 and h["ping_flood_unjoined_rss_growth_mb"] < 5),
        ("ping flood from a non-reader after HELLO: cut, hub memory growth < 5 MB",
         f"cut after {h['ping_flood_joined_cut_s']} s, {h['ping_flood_joined_rss_growth_mb']} MB",
         h["ping_flood_joined_cut_s"] < 20 and h["ping_flood_joined_rss_growth_mb"] < 5),
        (f"{h['bad_burst_frames']} invalid frames in one write: at most 21 ERRORs, then 1008",
         f"{h['bad_burst_errors']} ERRORs, close {h['bad_burst_close']}",
         h["bad_burst_errors"] <= 21 and h["bad_burst_close"] == 1008),
        (f"{h['point_burst_frames']} points in one write: one RATE error",
         f"{h['point_burst_rate_errors']} ERRORs", h["point_burst_rate_errors"] == 1),
        ("validly signed tokens with forbidden names refused (AUTH, 1008)",
         f"{h['hostile_names_refused']} of {h['hostile_names']}",
         h["hostile_names_refused"] == h["hostile_names"]),
        ("... and the room's frames go on", h["room_goes_on"], h["room_goes_on"]),
        ("hostile part: hub crashes (0)", h["crashes"], h["crashes"] == 0),
        *attack_rows(results["attacks"]),
    ]
    lines = ["## Soak (`scripts/soak`)", "",
             f"Each part against its own `emolink hub` process on loopback; {took / 60:.1f} "
             f"minutes in all on {time.strftime('%Y-%m-%d %H:%M %Z')}. Machine: {machine()}.",
             "", "| check | measured | met |", "|---|---|:---|"]
    lines += [f"| {a} | {b} | {ok(c)} |" for a, b, c in rows]
    return "\n".join(lines)


async def run_all(quick: bool) -> dict[str, dict[str, Any]]:
    raise_open_file_limit()
    out: dict[str, dict[str, Any]] = {}
    steps = [("fuzz", soak_fuzz(5000 if quick else 100_000)),
             ("restart", soak_restart(20 if quick else 200, 10 if quick else 40)),
             ("slow", soak_slow_receiver(50 if quick else 400)),
             ("dead", soak_dead_peers()),
             ("idle", soak_idle(200 if quick else 5000)),
             ("idle_viewers", soak_idle_viewers(quick)),
             ("hostile", soak_hostile(60 if quick else 1000)),
             ("attacks", run_attacks(quick))]
    for name, coro in steps:
        print(f"soak: {name} ...", file=sys.stderr, flush=True)
        out[name] = await coro
        print(f"  {out[name]}", file=sys.stderr, flush=True)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/soak")
    ap.add_argument("--quick", action="store_true", help="small loads (a smoke run)")
    ap.add_argument("--no-write", action="store_true", help="print only")
    args = ap.parse_args(argv)
    t0 = time.monotonic()
    results = asyncio.run(run_all(args.quick))
    text = section(results, time.monotonic() - t0)
    print(text)
    if not args.no_write and not args.quick:
        write_section("soak", text)
    return 0


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
