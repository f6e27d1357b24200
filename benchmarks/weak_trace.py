"""What takes a page's main thread: a Chromium trace and a JS CPU profile of one window of time
(``python -m benchmarks.weak_laptop --trace DIR``), summed by what ran.

The trace (DevTools protocol ``Tracing``, the ``devtools.timeline`` categories the Performance
panel records) is summed on the page's renderer main thread (``CrRendererMain``): each event's
self time (its duration less its children's), by name, and the tasks' total. The profile
(``Profiler``, V8's sampling profiler) gives self time by JS function (name, file:line).
"""

from __future__ import annotations

import asyncio
import json
from collections import defaultdict
from pathlib import Path
from typing import Any

CATEGORIES = ["devtools.timeline", "disabled-by-default-devtools.timeline", "v8.execute",
              "blink", "cc", "gpu", "toplevel", "disabled-by-default-devtools.timeline.frame"]


async def record(ctx: Any, page: Any, seconds: float, out: Path) -> str:
    """Trace and profile ``page`` for ``seconds``; write both to ``out`` (a stem) and return
    the summary (also written, as ``out``.txt)."""
    cdp = await ctx.new_cdp_session(page)
    chunks: list[dict[str, Any]] = []
    done = asyncio.get_running_loop().create_future()
    cdp.on("Tracing.dataCollected", lambda ev: chunks.extend(ev["value"]))

    def complete(ev: Any) -> None:
        if not done.done():
            done.set_result(ev)
    cdp.on("Tracing.tracingComplete", complete)
    await cdp.send("Profiler.enable")
    await cdp.send("Profiler.setSamplingInterval", {"interval": 500})
    await cdp.send("Tracing.start", {"traceConfig": {"includedCategories": CATEGORIES},
                                     "transferMode": "ReportEvents"})
    await cdp.send("Profiler.start")
    await asyncio.sleep(seconds)
    profile = (await cdp.send("Profiler.stop"))["profile"]
    await cdp.send("Tracing.end")
    await asyncio.wait_for(done, 60)
    await cdp.detach()
    out.with_suffix(".trace.json").write_text(json.dumps({"traceEvents": chunks}))
    out.with_suffix(".cpuprofile").write_text(json.dumps(profile))
    text = summary(chunks, profile, seconds)
    out.with_suffix(".txt").write_text(text)
    return text


def main_thread(events: list[dict[str, Any]]) -> tuple[int, int] | None:
    """(pid, tid) of the busiest CrRendererMain (the page's; other renderers idle)."""
    mains = {(e["pid"], e["tid"]) for e in events
             if e.get("ph") == "M" and e.get("name") == "thread_name"
             and e.get("args", {}).get("name") == "CrRendererMain"}
    busy: dict[tuple[int, int], float] = defaultdict(float)
    for e in events:
        if (e.get("pid"), e.get("tid")) in mains and e.get("ph") == "X":
            busy[(e["pid"], e["tid"])] += e.get("dur", 0)
    return max(busy, key=busy.__getitem__) if busy else None


def self_times(events: list[dict[str, Any]], thread: tuple[int, int]
               ) -> tuple[dict[str, float], float]:
    """Self time (ms) by event name on ``thread``, and the top-level tasks' total (ms)."""
    spans = sorted(((e["ts"], e.get("dur", 0), e["name"], e.get("args", {})) for e in events
                    if (e.get("pid"), e.get("tid")) == thread and e.get("ph") == "X"),
                   key=lambda s: (s[0], -s[1]))
    out: dict[str, float] = defaultdict(float)
    stack: list[list[Any]] = []            # [end, name, children's time]
    top = 0.0

    def close(item: list[Any], dur: float) -> None:
        out[item[1]] += (dur - item[2]) / 1e3

    for ts, dur, name, args in spans:
        while stack and stack[-1][0] <= ts:
            item = stack.pop()
            close(item, item[3])
        if stack:
            stack[-1][2] += dur
        else:
            top += dur / 1e3
        data = args.get("data", {}) if isinstance(args, dict) else {}
        label = name
        if name in ("FunctionCall", "EvaluateScript", "TimerFire", "EventDispatch",
                    "FireAnimationFrame"):
            label = f"{name} {data.get('functionName') or data.get('type') or ''} " \
                    f"{str(data.get('url', '')).rsplit('/', 1)[-1]}:{data.get('lineNumber', '')}"
        stack.append([ts + dur, label, 0.0, dur])
    while stack:
        item = stack.pop()
        close(item, item[3])
    return out, top


def js_self(profile: dict[str, Any]) -> dict[str, float]:
    """Self time (ms) by JS function from a V8 CPU profile."""
    nodes = {n["id"]: n for n in profile["nodes"]}
    out: dict[str, float] = defaultdict(float)
    for node_id, dt in zip(profile.get("samples", []), profile.get("timeDeltas", []),
                           strict=False):
        f = nodes[node_id]["callFrame"]
        url = f.get("url", "").rsplit("/", 1)[-1]
        out[f"{f.get('functionName') or '(anonymous)'} {url}:{f.get('lineNumber', -1) + 1}"] += \
            dt / 1e3
    return out


def summary(events: list[dict[str, Any]], profile: dict[str, Any], seconds: float,
            top: int = 20) -> str:
    thread = main_thread(events)
    lines = []
    if thread is not None:
        selfs, tasks = self_times(events, thread)
        lines.append(f"main thread {thread}: top-level events {tasks:.0f} ms in {seconds:g} s "
                     f"({tasks / seconds / 10:.1f} %); self time by event:")
        lines += [f"  {ms:8.1f} ms  {name}" for name, ms in
                  sorted(selfs.items(), key=lambda kv: -kv[1])[:top]]
    js = js_self(profile)
    lines.append(f"JS self time by function (sampled; {sum(js.values()):.0f} ms in all, idle "
                 f"and program included):")
    lines += [f"  {ms:8.1f} ms  {name}" for name, ms in
              sorted(js.items(), key=lambda kv: -kv[1])[:top]]
    return "\n".join(lines)
