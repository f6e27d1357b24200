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
rate the page settles, then for ``seconds`` we read the DevTools ``Performance`` metrics
(their growth over the wall time) and draws a second from the page's own counters (frames the
grid's renderer drew, in its worker where it has one; overview draws).

The lecture row (issue 30) is a room of 10,000: the lecture bench's own load generator
(``benchmarks.lecture_clients`` senders: raw websocket clients in child processes, wandering in
bursts, 0.2 changes a second each on average) against a hub process of its own; the page is
paged (it subscribes to its page and a page either side) and its overview draws from the hub's
SUMMARY. Its target is on all of the main thread's tasks.

``--only KEY,..`` measures some rows (keys: ``PAGES``); with ``--write`` their rows replace
theirs in the section of BENCHMARKS.md (``--out``) and the other rows stay as they were.
``--trace DIR`` also records a Chromium trace and a JS profile of each page at 4x (after its
measurement) and prints what took the main thread (``benchmarks.weak_trace``).
"""

from __future__ import annotations

import argparse
import asyncio
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmarks.browser import chromium

WIDTH, HEIGHT = 1280, 720
RATES = (1, 4, 6)
SETTLE_S = 3.0
SECTION = "weak-laptop"
LECTURE = 10_000
LECTURE_PROCS = 4        # sender processes of the lecture row
LECTURE_RATE = 0.2       # changes a second per sender, on average (issue 30)


@dataclass(frozen=True)
class Page:
    key: str             # for --only
    label: str
    n: int               # participants
    moving: bool
    overview: bool
    lecture: bool = False        # the lecture's raw senders, a hub process of its own
    # The target at 4x: (the figure: "busy" or "tasks", its max share, min draws/s, max draws/s).
    target: tuple[str, float, float | None, float | None] | None = None


def lecture_page(n: int = LECTURE) -> Page:
    return Page("lecture", f"grid + overview, {n:,} moving (summary)", n, True, True, True,
                ("tasks", 0.30, None, None))


PAGES = (
    Page("idle", "grid, 30 idle (nothing arriving)", 30, False, False,
         target=("busy", 0.02, None, 0.0)),
    Page("moving", "grid, 300 moving", 300, True, False, target=("busy", 0.25, None, None)),
    Page("overview", "grid + overview, 100 moving", 100, True, True,
         target=("busy", 0.30, 30.0, None)),
    Page("overview-idle", "grid + overview, 30 idle", 30, False, True),
    lecture_page(),
)
# scripts/bench --quick: the lecture row in a room of 400 (still paged, past 300).
QUICK_PAGES = tuple(lecture_page(400) if p.lecture else p for p in PAGES)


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


COUNTERS = ("({ f: window.emolinkView.drawn, m: window.emolinkView.mood.draws, "
            "h: window.emolinkView.hubFrames, s: window.emolinkView.hub.summaries, "
            "seats: window.emolinkView.paging.held.count, faces: window.emolinkView.faces })")


async def measure_page(ctx: Any, port: int, room: str, overview: bool, rates: tuple[int, ...],
                       seconds: float, settle: float = SETTLE_S, ready: str = "true",
                       on_sample: Any = None, trace: Path | None = None
                       ) -> dict[int, dict[str, float]]:
    """The page's figures at each rate. ``ready``: a script the page must make true before the
    first rate settles (a lecture's first page shown); ``on_sample``: called (async) at the
    start and end of each measurement (the hub's counters); ``trace``: after the 4x
    measurement, a trace and profile of as long again (``benchmarks.weak_trace``)."""
    page = await ctx.new_page()
    await page.set_viewport_size({"width": WIDTH, "height": HEIGHT})
    await page.goto(f"http://127.0.0.1:{port}/view?room={room}" + ("&mood=1" if overview else ""))
    deadline = time.monotonic() + 60.0         # (the page's CSP forbids wait_for_function)
    while not await page.evaluate(ready):
        if time.monotonic() > deadline:
            raise TimeoutError(f"the page did not get ready: {ready}")
        await asyncio.sleep(0.2)
    cdp = await ctx.new_cdp_session(page)
    await cdp.send("Performance.enable")
    out: dict[int, dict[str, float]] = {}

    async def sample() -> tuple[dict[str, float], dict[str, float]]:
        got = await cdp.send("Performance.getMetrics")
        counts = await page.evaluate(COUNTERS)
        return {m["name"]: m["value"] for m in got["metrics"]}, counts

    for rate in rates:
        await cdp.send("Emulation.setCPUThrottlingRate", {"rate": rate})
        await asyncio.sleep(settle)
        hub_a = await on_sample() if on_sample else {}
        (a, ca), t0 = await sample(), time.monotonic()
        await asyncio.sleep(seconds)
        (b, cb), wall = await sample(), time.monotonic() - t0
        hub_b = await on_sample() if on_sample else {}
        r = out[rate] = {
            "busy": share(a, b, wall, "ScriptDuration", "LayoutDuration", "RecalcStyleDuration"),
            "tasks": share(a, b, wall, "TaskDuration"), "cpu": share(a, b, wall, "ThreadTime"),
            "fps": (cb["f"] - ca["f"]) / wall, "mood_fps": (cb["m"] - ca["m"]) / wall,
            "frames": (cb["h"] - ca["h"]) / wall, "summaries": (cb["s"] - ca["s"]) / wall,
            "seats": float(cb["seats"] or 0), "faces": float(cb["faces"] or 0),
            "load": os.getloadavg()[0]}
        r.update({k: (hub_b[k] - hub_a[k]) / wall for k in hub_a})
        print(f"  {rate}x: busy {r['busy']:.1%} (all tasks {r['tasks']:.1%}, main-thread CPU "
              f"{r['cpu']:.1%}), {r['fps']:.1f} draws/s, overview {r['mood_fps']:.1f}/s, "
              f"{r['frames']:.1f} FRAMEs/s, {r['summaries']:.2f} SUMMARYs/s, load "
              f"{r['load']:.1f}" + (f", hub got {r['points_in']:.0f} points/s"
                                    if "points_in" in r else ""), file=sys.stderr, flush=True)
        if trace is not None and rate == 4:
            from benchmarks.weak_trace import record

            print(await record(ctx, page, seconds, trace), file=sys.stderr, flush=True)
    await cdp.send("Emulation.setCPUThrottlingRate", {"rate": 1})
    await page.close()
    return out


async def measure_async(rates: tuple[int, ...], seconds: float, settle: float = SETTLE_S,
                        pages: tuple[Page, ...] = PAGES, trace: Path | None = None
                        ) -> dict[Page, dict[int, dict[str, float]]]:
    from emolink.hub import Hub, HubConfig

    results = {}
    hub = Hub(HubConfig(host="127.0.0.1", port=0))
    async with hub.running(), chromium() as ctx:
        for k, pg in enumerate(pages):
            print(f"{pg.label} ...", file=sys.stderr, flush=True)
            if pg.lecture:
                from benchmarks.weak_lecture import measure_lecture

                results[pg] = await measure_lecture(ctx, pg, rates, seconds, settle,
                                                    trace and trace / pg.key)
                continue
            room = f"weak{k}"
            span = len(rates) * (settle + seconds) + 20
            proc = await asyncio.to_thread(people, hub.url, room, pg.n, pg.moving, span)
            try:
                results[pg] = await measure_page(ctx, hub.port, room, pg.overview, rates,
                                                 seconds, settle, trace=trace and trace / pg.key)
            finally:
                proc.terminate()
                await asyncio.to_thread(proc.wait, 30)
    return results


def measure(rates: tuple[int, ...] = RATES, seconds: float = 6.0, settle: float = SETTLE_S,
            pages: tuple[Page, ...] = PAGES, trace: Path | None = None
            ) -> dict[Page, dict[int, dict[str, float]]]:
    budget = sum(600 if pg.lecture else 120 for pg in pages)       # a bound on the whole run
    return asyncio.run(asyncio.wait_for(measure_async(rates, seconds, settle, pages, trace),
                                        budget))


def verdict(pg: Page, r: dict[str, float]) -> str:
    if pg.target is None:
        return ""
    figure, most, fps_min, fps_max = pg.target
    ok = r[figure] <= most and (fps_min is None or r["fps"] >= fps_min) and \
        (fps_max is None or r["fps"] <= fps_max)
    want = [f"<= {most:.0%} {'busy' if figure == 'busy' else 'of all tasks'}"] + \
        ([f">= {fps_min:g} fps"] if fps_min is not None else []) + \
        ([f"{fps_max:g} draws/s"] if fps_max is not None else [])
    return f"{'yes' if ok else '**no**'} ({', '.join(want)})"


def note(pg: Page, by_rate: dict[int, dict[str, float]]) -> str:
    """A row's line under the table (the lecture's: its load and what the page got)."""
    if not pg.lecture:
        return ""
    from benchmarks.report import machine

    rates = sorted(by_rate)

    def each(k: str, fmt: str) -> str:
        return " / ".join(format(by_rate[r][k], fmt) for r in rates)
    r0 = by_rate[rates[0]]
    return (f"- *{pg.label}*: {machine()}, load average {each('load', '.1f')} (at "
            f"{' / '.join(f'{r}x' for r in rates)}). {pg.n:,} raw websocket senders "
            f"(`benchmarks.lecture_clients`, {LECTURE_PROCS} processes) wander in bursts, "
            f"{LECTURE_RATE:g} changes a second each on average ({pg.n * LECTURE_RATE:,.0f}/s); "
            f"the hub (a process of its own, `benchmarks.lecture.start_hub`) received "
            f"{each('points_in', ',.0f')} points/s. The page is paged: it showed "
            f"{r0['faces']:.0f} faces and held {r0['seats']:.0f} seats (its page and a page "
            f"either side, subscribed), got {each('frames', '.1f')} FRAMEs/s and "
            f"{each('summaries', '.2f')} SUMMARYs/s; its overview drew from the SUMMARY. "
            f"Main-thread CPU time (ThreadTime): {each('cpu', '.1%')}; at 1x below all "
            f"tasks by the time the thread waited for a core, when throttled above them (the "
            f"throttling's holds count as the thread's CPU time), so only the 1x figure is the "
            f"page's own.")


def table(results: dict[Page, dict[int, dict[str, float]]], seconds: float) -> str:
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
        f"20, and for the room of {LECTURE:,} from issue 30 (on all tasks). A row measured on "
        f"its own (`python -m benchmarks.weak_laptop --only KEY --write`) replaces its row "
        f"and its line under the table; the machine line is the other rows'.", "",
        f"Machine: {machine()}.", "",
        "| page | " + " | ".join(f"{r}x busy (all tasks) | {r}x draws/s" for r in rates)
        + " | 4x target met |",
        "|---|" + "---:|---:|" * len(rates) + "---|",
    ]
    for pg, by_rate in results.items():
        cells = [f"{by_rate[r]['busy']:.1%} ({by_rate[r]['tasks']:.0%}) | "
                 f"{by_rate[r]['fps']:.1f} / "
                 f"{by_rate[r]['mood_fps']:.1f}" for r in rates]
        lines.append(f"| {pg.label} | " + " | ".join(cells) + f" | "
                     f"{verdict(pg, by_rate[4]) if 4 in by_rate else ''} |")
    notes = [n for pg, by_rate in results.items() if (n := note(pg, by_rate))]
    return "\n".join(lines + ([""] + notes if notes else []))


def _parts(text: str) -> tuple[list[str], list[str], dict[str, str], dict[str, str]]:
    """A section: (the lines before its table's rows, the table's head, rows by label, notes by
    label)."""
    lines = text.strip().splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith("| page |"))
    rows, notes = {}, {}
    for ln in lines[start + 2:]:
        if ln.startswith("| "):
            rows[ln.split(" | ", 1)[0][2:]] = ln
        elif ln.startswith("- *"):
            notes[ln[3:].split("*:", 1)[0]] = ln
    return lines[:start], lines[start:start + 2], rows, notes


def merge(old: str, new: str) -> str:
    """The section ``new`` (some rows, measured on their own) into ``old``: its rows and notes
    replace those of the same label, the others stay; old's machine line stays (the other
    rows'). The columns (rates) must be the same."""
    head, cols, rows, notes = _parts(new)
    old_head, old_cols, old_rows, old_notes = _parts(old)
    if cols != old_cols:
        raise ValueError("the section's columns (rates) differ from this run's: measure "
                         "every row, or the same rates")
    machine = next((ln for ln in old_head if ln.startswith("Machine: ")), None)
    head = [machine if machine and ln.startswith("Machine: ") else ln for ln in head]
    all_notes = list({**old_notes, **notes}.values())
    return "\n".join(head + cols + list({**old_rows, **rows}.values())
                     + ([""] + all_notes if all_notes else []))


def current_section(path: Path) -> str | None:
    text = path.read_text(encoding="utf-8") if path.exists() else ""
    begin, end = f"<!-- {SECTION}:begin -->", f"<!-- {SECTION}:end -->"
    if begin not in text or end not in text:
        return None
    return text.split(begin, 1)[1].split(end, 1)[0]


def main(argv: list[str] | None = None) -> int:
    from benchmarks.report import BENCHMARKS, write_section

    ap = argparse.ArgumentParser(prog="benchmarks.weak_laptop")
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--settle", type=float, default=SETTLE_S)
    ap.add_argument("--rates", default=",".join(map(str, RATES)))
    ap.add_argument("--only", help="measure these rows only: " + ",".join(p.key for p in PAGES))
    ap.add_argument("--lecture-senders", type=int, default=LECTURE,
                    help="senders of the lecture row (a smaller room to try the harness)")
    ap.add_argument("--write", action="store_true",
                    help="also write this table's section of BENCHMARKS.md (--only: its rows)")
    ap.add_argument("--out", default=str(BENCHMARKS), help="the file --write writes")
    ap.add_argument("--trace", metavar="DIR", help="also trace each page at 4x into DIR")
    ap.add_argument("--people", nargs=5, metavar=("URL", "ROOM", "N", "MOVING", "SECONDS"),
                    help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.people:
        url, room, n, moving, secs = args.people
        asyncio.run(_people(url, room, int(n), moving == "1", float(secs)))
        return 0
    pages = tuple(lecture_page(args.lecture_senders) if p.lecture else p for p in PAGES)
    if args.only:
        keys = args.only.split(",")
        if unknown := set(keys) - {p.key for p in pages}:
            ap.error(f"no such row: {', '.join(sorted(unknown))}")
        pages = tuple(p for p in pages if p.key in keys)
    trace = Path(args.trace) if args.trace else None
    if trace:
        trace.mkdir(parents=True, exist_ok=True)
    results = measure(tuple(int(r) for r in args.rates.split(",")), args.seconds, args.settle,
                      pages, trace)
    text = table(results, args.seconds)
    out = Path(args.out)
    if args.write and args.only and (old := current_section(out)) is not None:
        text = merge(old, text)
    print(text)
    if args.write:
        write_section(SECTION, text, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
