"""The weak-laptop bench's lecture row (issue 30): the teacher's grid and overview of a room of
10,000 (``benchmarks.weak_laptop``'s ``lecture`` page). The load is the lecture bench's own
(``benchmarks.lecture_clients`` senders: raw websocket clients in child processes, wandering in
bursts, 0.2 changes a second each on average) against a hub process of its own
(``benchmarks.lecture.start_hub``); the page is measured as every other row
(``weak_laptop.measure_page``), once it shows its first page and has a SUMMARY.
"""

from __future__ import annotations

import asyncio
import json
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

from benchmarks.weak_laptop import LECTURE_PROCS, LECTURE_RATE, Page, measure_page

LECTURE_READY = ("window.emolinkView.paging.paged && window.emolinkView.faces > 0 && "
                 "window.emolinkView.faces === window.emolinkView.paging.size && "
                 "window.emolinkView.hub.summaries > 0")


def hub_points_in(port: int) -> float:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/metrics", timeout=10) as r:
        for line in r.read().decode().splitlines():
            if line.startswith("emolink_hub_points_in_total "):
                return float(line.split()[1])
    return float("nan")


async def measure_lecture(ctx: Any, pg: Page, rates: tuple[int, ...], seconds: float,
                          settle: float, trace: Path | None = None
                          ) -> dict[int, dict[str, float]]:
    """``pg.n`` senders of ``benchmarks.lecture_clients`` (``LECTURE_PROCS`` processes) in the
    lecture's room of a hub process (``benchmarks.lecture.start_hub``); then the page. The
    senders stop by themselves after the page's time; everything is stopped at the end."""
    from benchmarks.lecture import client, start_hub
    from benchmarks.lecture_clients import ROOM

    span = 60.0 + len(rates) * (settle + seconds + 2.0) + (seconds + 30 if trace else 0)
    kids = []
    with tempfile.TemporaryDirectory(prefix="weak-lecture-") as tmp:
        work = Path(tmp)
        with (work / "hub.log").open("w") as hub_log, (work / "load.log").open("w") as log:
            hub, port = start_hub(hub_log, ())
            try:
                per = pg.n // LECTURE_PROCS
                for k in range(LECTURE_PROCS):
                    n = per if k < LECTURE_PROCS - 1 else pg.n - per * (LECTURE_PROCS - 1)
                    kids.append(client("senders", {
                        "host": "127.0.0.1", "port": port, "n": n, "base": k * per,
                        "rate": LECTURE_RATE, "seed": k, "seconds": span,
                        "out": str(work / f"send{k}.npz")}, log))
                joined = 0
                for kid in kids:
                    joined += json.loads(await asyncio.to_thread(kid.expect, "ready", 300.0))["n"]
                if joined != pg.n:
                    raise RuntimeError(f"{joined} of {pg.n} senders joined")
                t0 = time.monotonic() + 0.3
                for kid in kids:
                    kid.go(t0)

                async def points() -> dict[str, float]:
                    return {"points_in": await asyncio.to_thread(hub_points_in, port)}
                return await measure_page(ctx, port, ROOM, True, rates, seconds, settle,
                                          LECTURE_READY, points, trace)
            finally:
                for kid in kids:
                    kid.stop()
                hub.stop()
