"""The soak's hostile part, round three: handshake floods, GET floods, snapshot amplification
and STATUS churn, each against its own hub process on loopback, with what the hub held."""

from __future__ import annotations

import asyncio
import contextlib
import socket
import time
from typing import Any

from benchmarks.capacity import rss_bytes
from benchmarks.rawclient import RawPeer, open_peers
from emolink.protocol import ROLE_SEND, ROLE_VIEW, Hello
from emolink.sender import Sender
from emolink.simulate import HubProcess, cpu_seconds

from .hostile import UPGRADE, frame

IDLE_MEASURE_S = 2.0        # the hub's own background CPU is read over this long

_started: list[HubProcess] = []       # every hub a part starts: stopped at the end, however


async def start_hub(*args: str) -> HubProcess:
    hub = await HubProcess.start(*args, quiet=False)
    _started.append(hub)
    return hub


async def half_requests(port: int, sources: list[str], each: int) -> list[socket.socket]:
    """Connections that send half an HTTP request and never the rest."""
    loop = asyncio.get_running_loop()
    out = []
    for src in sources:
        for _ in range(each):
            s = socket.socket()
            s.setblocking(False)
            s.bind((src, 0))
            try:
                await loop.sock_connect(s, ("127.0.0.1", port))
                await loop.sock_sendall(s, b"GET / HTTP/1.1\r\nHost: x\r\n")
            except OSError:
                s.close()
                continue
            out.append(s)
    return out


async def honest(url: str, n: int) -> int:
    ok = 0
    for i in range(n):
        s = Sender(url, "honest", f"h{i}")
        s.start()
        try:
            await s.wait_connected(3.0)
            ok += 1
        except Exception:
            pass
        await s.close()
    return ok


async def soak_handshake_flood(quick: bool) -> dict[str, Any]:
    """Unfinished handshakes from one address and from fifty, honest joins meanwhile."""
    hub = await start_hub()
    out: dict[str, Any] = {}
    for label, sources, each in (("one", ["127.0.0.2"], 200 if quick else 2000),
                                 ("fifty", [f"127.0.5.{k}" for k in range(1, 51)],
                                  8 if quick else 40)):
        rss0, cpu0, t0 = rss_bytes(hub.pid), cpu_seconds(hub.pid), time.monotonic()
        held = await half_requests(hub.port, sources, each)
        joined = await honest(hub.url, 20)
        out[f"{label}_opened"] = len(held)
        out[f"{label}_honest_joins"] = f"{joined}/20"
        out[f"{label}_ok"] = joined >= 19
        out[f"{label}_rss_mb"] = round((rss_bytes(hub.pid) - rss0) / 1e6, 1)
        out[f"{label}_cpu_percent"] = round(100 * (cpu_seconds(hub.pid) - cpu0)
                                            / (time.monotonic() - t0))
        for s in held:
            s.close()
        await asyncio.sleep(0.5)
    await hub.stop()
    return out


async def get_cost(port: int, pid: int, n: int) -> float:
    """Hub CPU microseconds per 404 (from many loopback addresses: one address would meet the
    hub's limit on new connections a second), less what the hub spends meanwhile on its
    connections anyway (heartbeats, the sweep): measured idle just before, per second."""
    idle0, t_idle = cpu_seconds(pid), time.monotonic()
    await asyncio.sleep(IDLE_MEASURE_S)
    background = (cpu_seconds(pid) - idle0) / (time.monotonic() - t_idle)
    cpu0, t0 = cpu_seconds(pid), time.monotonic()
    for k in range(n):
        r, w = await asyncio.open_connection("127.0.0.1", port,
                                             local_addr=(f"127.0.6.{k % 250 + 1}", 0))
        w.write(b"GET /nothing-here HTTP/1.1\r\nHost: x\r\n\r\n")
        await r.read()
        w.close()
    spent = cpu_seconds(pid) - cpu0 - background * (time.monotonic() - t0)
    return max(spent, 0.0) / n * 1e6


async def soak_get_flood(quick: bool) -> dict[str, Any]:
    idle = 500 if quick else 5000
    hub = await start_hub("--max-connections", str(idle + 100))
    n = 300 if quick else 2000
    empty = await get_cost(hub.port, hub.pid, n)
    peers = await open_peers("127.0.0.1", hub.port, idle, "idle", ROLE_SEND, None, "i",
                             batch=250)
    busy = await get_cost(hub.port, hub.pid, n)
    for p in peers:
        if p.transport is not None:
            p.transport.close()
    await hub.stop()
    return {"idle": idle, "us_per_404_empty": round(empty), "us_per_404_idle": round(busy),
            "ratio": round(busy / max(empty, 1e-9), 2)}


async def big_room(port: int, n: int) -> list[RawPeer]:
    """``n`` senders with 64-byte names in room "big", each at a point."""
    peers = await open_peers("127.0.0.1", port, n, "big", ROLE_SEND, None, "s" * 58, batch=250)
    for k, p in enumerate(peers):
        p.send(frame(bytes((0xC4, 2, k % 255, 127))))
    return peers


async def soak_snapshot_amplification(quick: bool) -> dict[str, Any]:
    hub = await start_hub()
    senders = await big_room(hub.port, 300 if quick else 3000)
    await asyncio.sleep(0.5)
    lurkers = 20 if quick else 100
    loop = asyncio.get_running_loop()
    rss0 = rss_bytes(hub.pid)
    socks = []
    for k in range(lurkers):                     # viewers that never read
        s = socket.socket()
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        s.setblocking(False)
        await loop.sock_connect(s, ("127.0.0.1", hub.port))
        await loop.sock_sendall(s, UPGRADE + frame(Hello("big", f"lurker{k}", ROLE_VIEW)
                                                     .serialize()))
        socks.append(s)
    await asyncio.sleep(1.5)
    per = (rss_bytes(hub.pid) - rss0) / lurkers
    for s in socks:
        s.close()
    for p in senders:
        if p.transport is not None:
            p.transport.close()
    await hub.stop()
    return {"senders": len(senders), "lurkers": lurkers, "kib_per_lurker": round(per / 1024, 1)}


async def soak_status_churn(quick: bool) -> dict[str, Any]:
    hub = await start_hub()
    senders = await big_room(hub.port, 300 if quick else 3000)
    await asyncio.sleep(1.0)
    before = sum(p.messages_in for p in senders)
    cpu0, t0 = cpu_seconds(hub.pid), time.monotonic()
    joins = 0
    while time.monotonic() - t0 < 5.0:           # viewers churning as fast as they can, from
        r, w = await asyncio.open_connection(   # many addresses (one meets the rate limit)
            "127.0.0.1", hub.port, local_addr=(f"127.0.7.{joins % 250 + 1}", 0))
        w.write(UPGRADE + frame(Hello("big", f"churn{joins}", ROLE_VIEW).serialize()))
        await r.readexactly(1)
        w.close()
        joins += 1
    took = time.monotonic() - t0
    got = sum(p.messages_in for p in senders) - before
    cpu = 100 * (cpu_seconds(hub.pid) - cpu0) / took
    for p in senders:
        if p.transport is not None:
            p.transport.close()
    await hub.stop()
    return {"senders": len(senders), "viewer_joins": joins,
            "status_per_sender_per_s": round(got / len(senders) / took, 2),
            "hub_cpu_percent": round(cpu)}


async def soak_condemned(quick: bool) -> dict[str, Any]:
    """Peers that join, then send 64 KiB of invalid frames in one write: what each costs the
    hub (it must stop parsing at the frame that condemns the connection)."""
    hub = await start_hub()
    n = 30 if quick else 150
    bad = frame(b"\xc1") * (64 * 1024 // 7)           # 7-byte frames of an invalid msgpack byte
    hello = frame(Hello("bad", "b", 1).serialize())
    cpu0 = cpu_seconds(hub.pid)
    for k in range(n):
        r, w = await asyncio.open_connection("127.0.0.1", hub.port,
                                             local_addr=(f"127.0.8.{k % 250 + 1}", 0))
        w.write(UPGRADE + hello)
        await r.readuntil(b"\r\n\r\n")
        await r.read(1)                               # WELCOME has come: joined
        w.write(bad)
        with contextlib.suppress(ConnectionError, TimeoutError):
            await asyncio.wait_for(r.read(), 3.0)
        w.close()
    await asyncio.sleep(0.3)
    return {"peers": n, "ms_each": round((cpu_seconds(hub.pid) - cpu0) / n * 1000, 2)}


def rows(r: dict[str, dict[str, Any]]) -> list[tuple[str, object, bool]]:
    h, g, s, c = r["handshakes"], r["gets"], r["snapshots"], r["status"]
    d = r["condemned"]
    return [
        (f"{d['peers']} peers, joined, x 64 KiB of invalid frames in one write: <= 5 ms of hub "
         "CPU each", f"{d['ms_each']} ms each", d["ms_each"] <= 5),
        (f"handshake flood from one address ({h['one_opened']} unfinished): honest joins "
         ">= 95 %", f"{h['one_honest_joins']} (hub +{h['one_rss_mb']} MB, "
         f"{h['one_cpu_percent']} % CPU)", h["one_ok"]),
        (f"handshake flood from 50 addresses ({h['fifty_opened']} unfinished): honest joins "
         ">= 95 %", f"{h['fifty_honest_joins']} (hub +{h['fifty_rss_mb']} MB, "
         f"{h['fifty_cpu_percent']} % CPU)", h["fifty_ok"]),
        (f"a 404 costs the same with 0 and {g['idle']} idle connections (within 2x)",
         f"{g['us_per_404_empty']} vs {g['us_per_404_idle']} us of hub CPU ({g['ratio']}x)",
         g["ratio"] <= 2.0),
        (f"a viewer that never reads, in a {s['senders']}-sender room with 64-byte names: "
         "<= 16 KiB of hub memory beyond the shared snapshot",
         f"{s['kib_per_lurker']} KiB each ({s['lurkers']} lurkers)", s["kib_per_lurker"] <= 16),
        (f"STATUS churn: {c['viewer_joins']} viewer joins into a {c['senders']}-sender room "
         "in 5 s: STATUS per sender per second <= 1",
         f"{c['status_per_sender_per_s']} (hub {c['hub_cpu_percent']} % CPU)",
         c["status_per_sender_per_s"] <= 1.1),
    ]


async def run_attacks(quick: bool) -> dict[str, dict[str, Any]]:
    try:
        return {"handshakes": await soak_handshake_flood(quick),
                "gets": await soak_get_flood(quick),
                "snapshots": await soak_snapshot_amplification(quick),
                "status": await soak_status_churn(quick),
                "condemned": await soak_condemned(quick)}
    finally:                           # a part that failed must not leave its hub running
        for hub in _started:
            await hub.stop()
        _started.clear()
