"""``emolink simulate --hubs N --redis URL``: the simulation spread over a cluster of hubs.

Senders connect to hubs 0..N-2 and receivers to hub N-1 (with one hub, both to it), so every
latency sample crosses Redis. Redis's own counters (``INFO stats``) give the commands and bytes
the hubs sent it; divided by hubs and seconds they are the per-hub cost.
"""

from __future__ import annotations

import contextlib
import time

from .hub.cluster.connect import open_client
from .hub.cluster.connect import server_counters as _redis_counters
from .simulate import HubProcess, SimConfig, cpu_seconds, run_room


async def simulate_cluster(cfg: SimConfig, progress: bool = True) -> dict[str, object]:
    """Run the simulation on ``cfg.hubs`` hub processes sharing ``cfg.redis``; the report."""
    assert cfg.redis is not None
    client, _ = open_client(cfg.redis)          # one server, or every node of a cluster
    hubs: list[HubProcess] = []
    try:
        for _ in range(cfg.hubs):
            hubs.append(await HubProcess.start("--redis", cfg.redis, tick_hz=cfg.tick_hz))
        urls = [h.url for h in hubs]
        senders_at = urls[:-1] if len(urls) > 1 else urls
        cmds0, bytes0 = await _redis_counters(client)
        cpu0 = [cpu_seconds(h.pid) for h in hubs]
        t0 = time.monotonic()
        report = await run_room(cfg, urls[0], 0, progress, sender_urls=senders_at,
                            receiver_urls=urls[-1:])
        elapsed = time.monotonic() - t0
        cmds1, bytes1 = await _redis_counters(client)
        cpu = [cpu_seconds(h.pid) - c for h, c in zip(hubs, cpu0, strict=True)]
    finally:
        for h in hubs:
            await h.stop()
        with contextlib.suppress(Exception):
            await client.aclose()
    n = max(cfg.hubs, 1)
    report.update({
        "hubs": cfg.hubs,
        "cross_hub_latency_ms_p50": report.pop("latency_ms_p50"),
        "cross_hub_latency_ms_p99": report.pop("latency_ms_p99"),
        "redis_commands_per_s_per_hub": round((cmds1 - cmds0) / n / elapsed, 1),
        "redis_bytes_per_s_per_hub": round((bytes1 - bytes0) / n / elapsed, 1),
        "hub_cpu_percent": [round(100.0 * c / elapsed, 1) for c in cpu],
    })
    return report
