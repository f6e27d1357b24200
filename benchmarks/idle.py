"""What idle connections cost a hub, per second and per tick (issue 27, attack 12).

``python -m benchmarks.idle``: a hub process on loopback; from this process, N raw viewers (or
senders) join and then do nothing but what any client does (read their heartbeats, answer the
keepalive ping). Over ``--seconds`` the hub's CPU is read from /proc and its ticks from its own
/metrics (``emolink_hub_tick_duration_seconds``): ticks a second (20 is the configured rate) and
how many took over 25 ms (half a tick). The heartbeats the viewers got are counted too (each
should hear about one message a second), and an honest sender and viewer in a room of their own
time their points meanwhile. Bounded in count (``--viewers``, ``--senders``) and time.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import re
import sys
import time
from typing import Any

from benchmarks.floods import Honest
from benchmarks.rawclient import RawPeer, open_peers
from emolink.hub.config import raise_open_file_limit
from emolink.protocol import ROLE_SEND, ROLE_VIEW
from emolink.simulate import HubProcess, cpu_seconds

SETTLE_S = 3.0                  # after the joins, before the measurement
SLOW_TICK_S = 0.025


async def scrape(port: int) -> dict[str, float]:
    """The tick histogram's count, sum and the count at or under 25 ms, from /metrics."""
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    writer.write(b"GET /metrics HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
    data = (await asyncio.wait_for(reader.read(), 30.0)).decode(errors="replace")
    writer.close()

    def value(pattern: str) -> float:
        m = re.search(pattern + r" ([0-9.e+-]+)", data)
        return float(m.group(1)) if m else float("nan")
    return {"count": value(r"emolink_hub_tick_duration_seconds_count"),
            "sum": value(r"emolink_hub_tick_duration_seconds_sum"),
            "fast": value(r'emolink_hub_tick_duration_seconds_bucket\{le="0.025"\}')}


async def measure(viewers: int, senders: int, rooms: int, seconds: float,
                  extra: tuple[str, ...] = ()) -> dict[str, Any]:
    raise_open_file_limit()
    cap = max(10_000, viewers + senders + 10)
    hub = await HubProcess.start("--max-connections", str(cap), *extra, quiet=False)
    peers: list[RawPeer] = []
    try:
        for k in range(rooms):
            share_v = viewers // rooms + (1 if k < viewers % rooms else 0)
            share_s = senders // rooms + (1 if k < senders % rooms else 0)
            if share_v:
                peers += await open_peers("127.0.0.1", hub.port, share_v, f"idle{k}", ROLE_VIEW,
                                          None, f"v{k}-", batch=250, timeout=300)
            if share_s:
                peers += await open_peers("127.0.0.1", hub.port, share_s, f"idle{k}", ROLE_SEND,
                                          None, f"s{k}-", batch=250, timeout=300)
        honest = Honest()
        task = asyncio.ensure_future(honest.run(hub.port))
        await asyncio.sleep(SETTLE_S)
        m0, cpu0, t0 = await scrape(hub.port), cpu_seconds(hub.pid), time.monotonic()
        heard0 = sum(p.messages_in for p in peers)
        await asyncio.sleep(seconds)
        m1, cpu1, t1 = await scrape(hub.port), cpu_seconds(hub.pid), time.monotonic()
        heard = sum(p.messages_in for p in peers) - heard0
        alive = sum(1 for p in peers if not p.closed)
        task.cancel()
        latency = honest.window(t0, t1)
    finally:
        for p in peers:
            if p.transport is not None:
                p.transport.abort()
        log = await hub.stop()
    took = t1 - t0
    ticks = m1["count"] - m0["count"]
    return {"viewers": viewers, "senders": senders, "rooms": rooms,
            "hub_cpu_percent": round(100 * (cpu1 - cpu0) / took, 1),
            "ticks_per_s": round(ticks / took, 2),
            "ticks_over_25ms": int(ticks - (m1["fast"] - m0["fast"])),
            "ticks": int(ticks),
            "mean_tick_ms": round(1000 * (m1["sum"] - m0["sum"]) / max(ticks, 1), 2),
            "messages_per_connection_per_s": round(heard / max(len(peers), 1) / took, 2),
            "connections_left": alive,
            "honest_median_ms": latency.get("median_ms"), "honest_p95_ms": latency.get("p95_ms"),
            "hub_tracebacks": log.count("Traceback")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.idle")
    ap.add_argument("--viewers", type=int, action="append",
                    help="idle viewers (repeat for several runs; default 5000 and 10000)")
    ap.add_argument("--senders", type=int, default=None,
                    help="idle senders in a run of their own (default 5000)")
    ap.add_argument("--rooms", type=int, default=1, help="rooms the connections are spread over "
                    "(10,000 viewers joining one room take minutes: every join's count goes to "
                    "every viewer in the next tick)")
    ap.add_argument("--seconds", type=float, default=10.0, help="the measurement's length")
    args = ap.parse_args(argv)
    runs = [(v, 0) for v in (args.viewers or [5000, 10000])]
    runs.append((0, 5000 if args.senders is None else args.senders))
    out = []
    for v, s in runs:
        if v + s == 0:
            continue
        r = asyncio.run(measure(v, s, args.rooms, args.seconds))
        print(json.dumps(r), file=sys.stderr, flush=True)
        out.append(r)
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
