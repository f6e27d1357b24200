"""Browser on a weak laptop: the class grid's main-thread cost in headless Chromium with its CPU
slowed down through the DevTools protocol (``Emulation.setCPUThrottlingRate``: 4x and 6x).

Busy share is the page's own work on the main thread: script, style and layout
(``ScriptDuration + RecalcStyleDuration + LayoutDuration``). The table also gives all of the
renderer's tasks (``TaskDuration``), which here includes compositing the canvases and
Chromium's software GL (SwiftShader, ``--disable-gpu``) drawing the faces: on a machine with a
GPU that part is the GPU's.

A real hub on 127.0.0.1; participants are real ``Sender``s in a child process (so their Python
does not share this process's core), either idle (one point each, then nothing but the 5 s
refresh) or moving (a wander each, sent at the library's 10 points a second). For each page and
rate the page settles, then for ``seconds`` we read the DevTools ``Performance`` metrics:
main-thread busy share = TaskDuration / wall time, and draws a second from the page's own
counters (frames the grid's renderer drew, in its worker where it has one; overview draws).
"""

from __future__ import annotations

import argparse
import asyncio
import subprocess
import sys
import time
from typing import Any

from benchmarks.browser import chromium

WIDTH, HEIGHT = 1280, 720
RATES = (1, 4, 6)
SETTLE_S = 3.0
PAGES = (  # (label, participants, moving, overview)
    ("grid, 30 idle (nothing arriving)", 30, False, False),
    ("grid, 300 moving", 300, True, False),
    ("grid + overview, 100 moving", 100, True, True),
    ("grid + overview, 30 idle", 30, False, True),
)
# The targets at 4x: (max busy share, min draws a second or None, max draws or None).
TARGETS = {PAGES[0][0]: (0.02, None, 0.0), PAGES[1][0]: (0.25, None, None),
           PAGES[2][0]: (0.30, 30.0, None)}


def participant_name(i: int) -> str:
    long = ("Valentina Schwarzenberger-Hohenlohe", "Umar", "Guadalupe Fernández de Córdoba",
            "山田 花子", "Kwame Nkrumah-Asante", "Bo")
    return f"{long[i % len(long)]} {i:03d}"


async def _people(url: str, room: str, n: int, moving: bool, seconds: float) -> None:
    from emolink.sender import Sender
    from emolink.sender.motion import Wander

    senders = [Sender(url, room, participant_name(i)) for i in range(n)]
    for s in senders:
        s.start()
    await asyncio.gather(*(s.wait_connected(30) for s in senders))
    walks = [Wander(seed=i) for i in range(n)]
    for s, w in zip(senders, walks, strict=True):
        s.set_point(*w.at(0.0))
    print("ready", flush=True)
    t0 = time.monotonic()
    while (t := time.monotonic() - t0) < seconds:
        if moving:
            for s, w in zip(senders, walks, strict=True):
                s.set_point(*w.at(t))
        await asyncio.sleep(0.05)
    await asyncio.gather(*(s.close() for s in senders))


def people(url: str, room: str, n: int, moving: bool, seconds: float) -> subprocess.Popen[str]:
    """``n`` participants in a child process for ``seconds``; returns once all have joined."""
    proc = subprocess.Popen([sys.executable, "-m", "benchmarks.weak_laptop", "--people", url,
                             room, str(n), "1" if moving else "0", str(seconds)],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if line.strip() != "ready":
        proc.kill()
        raise RuntimeError("the participants did not join")
    return proc


def share(a: dict[str, float], b: dict[str, float], wall: float, *keys: str) -> float:
    """The share of ``wall`` seconds that the metrics ``keys`` grew by from ``a`` to ``b``."""
    return sum(b[k] - a[k] for k in keys) / wall


async def measure_page(ctx: Any, port: int, room: str, overview: bool, rates: tuple[int, ...],
                       seconds: float, settle: float = SETTLE_S) -> dict[int, dict[str, float]]:
    page = await ctx.new_page()
    await page.set_viewport_size({"width": WIDTH, "height": HEIGHT})
    await page.goto(f"http://127.0.0.1:{port}/view?room={room}" + ("&mood=1" if overview else ""))
    cdp = await ctx.new_cdp_session(page)
    await cdp.send("Performance.enable")
    out: dict[int, dict[str, float]] = {}

    async def sample() -> tuple[dict[str, float], dict[str, float]]:
        got = await cdp.send("Performance.getMetrics")
        counts = await page.evaluate("({ f: window.emolinkView.drawn, "
                                     "m: window.emolinkView.mood.draws })")
        return {m["name"]: m["value"] for m in got["metrics"]}, counts

    for rate in rates:
        await cdp.send("Emulation.setCPUThrottlingRate", {"rate": rate})
        await asyncio.sleep(settle)
        (a, ca), t0 = await sample(), time.monotonic()
        await asyncio.sleep(seconds)
        (b, cb), wall = await sample(), time.monotonic() - t0
        out[rate] = {"busy": share(a, b, wall, "ScriptDuration", "LayoutDuration",
                                   "RecalcStyleDuration"),
                     "tasks": share(a, b, wall, "TaskDuration"),
                     "fps": (cb["f"] - ca["f"]) / wall, "mood_fps": (cb["m"] - ca["m"]) / wall}
        print(f"  {rate}x: busy {out[rate]['busy']:.1%} (all tasks {out[rate]['tasks']:.1%}), "
              f"{out[rate]['fps']:.1f} draws/s, "
              f"overview {out[rate]['mood_fps']:.1f}/s", file=sys.stderr, flush=True)
    await cdp.send("Emulation.setCPUThrottlingRate", {"rate": 1})
    await page.close()
    return out


async def measure_async(rates: tuple[int, ...], seconds: float, settle: float = SETTLE_S
                        ) -> dict[str, dict[int, dict[str, float]]]:
    from emolink.hub import Hub, HubConfig

    results = {}
    hub = Hub(HubConfig(host="127.0.0.1", port=0))
    async with hub.running(), chromium() as ctx:
        for k, (label, n, moving, overview) in enumerate(PAGES):
            print(f"{label} ...", file=sys.stderr, flush=True)
            room = f"weak{k}"
            span = len(rates) * (settle + seconds) + 20
            proc = await asyncio.to_thread(people, hub.url, room, n, moving, span)
            try:
                results[label] = await measure_page(ctx, hub.port, room, overview, rates,
                                                    seconds, settle)
            finally:
                proc.terminate()
                await asyncio.to_thread(proc.wait, 30)
    return results


def measure(rates: tuple[int, ...] = RATES, seconds: float = 6.0, settle: float = SETTLE_S
            ) -> dict[str, dict[int, dict[str, float]]]:
    return asyncio.run(asyncio.wait_for(measure_async(rates, seconds, settle), 900))


def verdict(label: str, r: dict[str, float]) -> str:
    if label not in TARGETS:
        return ""
    busy, fps_min, fps_max = TARGETS[label]
    ok = r["busy"] <= busy and (fps_min is None or r["fps"] >= fps_min) and \
        (fps_max is None or r["fps"] <= fps_max)
    want = [f"<= {busy:.0%} busy"] + ([f">= {fps_min:g} fps"] if fps_min is not None else []) \
        + ([f"{fps_max:g} draws/s"] if fps_max is not None else [])
    return f"{'yes' if ok else '**no**'} ({', '.join(want)})"


def table(results: dict[str, dict[int, dict[str, float]]], seconds: float) -> str:
    from benchmarks.report import machine

    rates = sorted(next(iter(results.values())))
    lines = [
        "## Browser on a weak laptop (`scripts/bench`, `benchmarks/weak_laptop.py`)", "",
        f"Headless Chromium (software GL), {WIDTH}x{HEIGHT}, the class grid of a real hub with "
        f"real senders in another process; the CPU slowed with the DevTools protocol's "
        f"`Emulation.setCPUThrottlingRate`. Busy: the page's script, style and layout on the "
        f"main thread over {seconds:g} s of wall time; all tasks: everything the renderer's "
        f"main thread did. The grid's faces are drawn by WebGL in a worker (OffscreenCanvas), "
        f"whose software GL, read back for the software compositor, is not the main thread's "
        f"(the throttling slows the main thread only; a GPU's work on a real laptop). Draws a "
        f"second: frames the grid's renderer drew / overview draws. Targets at 4x from issue "
        f"20.", "",
        f"Machine: {machine()}.", "",
        "| page | " + " | ".join(f"{r}x busy (all tasks) | {r}x draws/s" for r in rates)
        + " | 4x target met |",
        "|---|" + "---:|---:|" * len(rates) + "---|",
    ]
    for label, by_rate in results.items():
        cells = [f"{by_rate[r]['busy']:.1%} ({by_rate[r]['tasks']:.0%}) | "
                 f"{by_rate[r]['fps']:.1f} / "
                 f"{by_rate[r]['mood_fps']:.1f}" for r in rates]
        lines.append(f"| {label} | " + " | ".join(cells) + f" | "
                     f"{verdict(label, by_rate[4]) if 4 in by_rate else ''} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="benchmarks.weak_laptop")
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--rates", default=",".join(map(str, RATES)))
    ap.add_argument("--write", action="store_true",
                    help="also replace this table's section of BENCHMARKS.md")
    ap.add_argument("--people", nargs=5, metavar=("URL", "ROOM", "N", "MOVING", "SECONDS"),
                    help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.people:
        url, room, n, moving, secs = args.people
        asyncio.run(_people(url, room, int(n), moving == "1", float(secs)))
        return 0
    results = measure(tuple(int(r) for r in args.rates.split(",")), args.seconds)
    text = table(results, args.seconds)
    print(text)
    if args.write:
        from benchmarks.report import write_section

        write_section("weak-laptop", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
