"""``emolink demo``: a hub, simulated participants, the grid and the map, with no set-up.

Headless (or with no display) it runs for a while offscreen, writes a snapshot PNG and an
animated GIF of the grid, and prints the simulation report.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .aio import LoopThread
from .hub import Hub, HubConfig
from .protocol import quantise
from .sender.client import Sender
from .sender.motion import Wander
from .simulate import LatencyProbe

ROOM = "demo"
MOTION_HZ = 25.0
SETTLE_TIMEOUT_S = 5.0
NAMES = ("Aiko", "Ben", "Chloé", "Dmitri", "Emeka", "Fatima", "Gabriel", "Hana", "Ines", "Jonas",
         "Kenji", "Leila", "Mateo", "Nadia", "Omar", "Priya", "Quinn", "Rosa", "Sven", "Tamar",
         "Uma", "Viktor", "Wen", "Yusuf", "Zoe")


def print_web_links(url: str) -> None:
    """Where a browser joins this demo's room: the emotion map and the class grid."""
    from .web.links import grid_url, map_url

    print(f"in a browser: the map {map_url(url, ROOM, 'guest')}\n"
          f"              the grid {grid_url(url, ROOM)}", flush=True)


def missing_extras() -> list[str]:
    """The extras the demo would use that are not installed: ``record`` (mcap, zstandard) to
    record the room, ``report`` (matplotlib) to draw its report. A plain install has neither."""
    missing: list[str] = []
    for module, extra in (("mcap", "record"), ("zstandard", "record"), ("matplotlib", "report")):
        try:
            __import__(module)
        except ImportError:
            if extra not in missing:
                missing.append(extra)
    return missing


def extras_line(missing: list[str]) -> str:
    """One line saying what the demo leaves out, and what to install for it."""
    what = "recording and its report" if "record" in missing else "report"
    return f"not writing the {what}: pip install 'emolink[{','.join(missing)}]' adds it"


def participant_name(i: int) -> str:
    return NAMES[i] if i < len(NAMES) else f"guest {i + 1}"


@dataclass
class DemoRoom:
    """A hub and its wandering participants, living on a LoopThread."""

    n: int
    loop: LoopThread = field(default_factory=LoopThread)
    probe: LatencyProbe = field(default_factory=LatencyProbe)
    hub: Hub | None = None
    senders: list[Sender] = field(default_factory=list)
    _stack: contextlib.AsyncExitStack | None = None
    _walk: asyncio.Task[None] | None = None

    def start(self) -> str:
        return self.loop.submit(self._start())

    async def _start(self) -> str:
        self._stack = contextlib.AsyncExitStack()
        self.hub = await self._stack.enter_async_context(
            Hub(HubConfig(host="127.0.0.1", port=0)).running())
        for i in range(self.n):
            s = Sender(self.hub.url, ROOM, participant_name(i))
            s.on_sent = lambda q, t, s=s: self.probe.on_sent(s, q, t)
            s.start()
            self.senders.append(s)
        await asyncio.gather(*(s.wait_connected(15.0) for s in self.senders))
        self._walk = asyncio.create_task(self._wander())
        return self.hub.url

    async def _wander(self) -> None:
        walks = [Wander(seed=i) for i in range(self.n)]
        t0 = time.monotonic()
        while True:
            t = time.monotonic() - t0
            for s, w in zip(self.senders, walks, strict=True):
                s.set_point(*w.at(t))
            await asyncio.sleep(1.0 / MOTION_HZ)

    def rest(self) -> dict[int, bytes]:
        """Stop wandering; return each participant's final quantised point by id."""
        async def stop() -> dict[int, bytes]:
            if self._walk is not None:
                self._walk.cancel()
            return {s.participant_id: quantise(s._latest or (0.0, 0.0)) for s in self.senders}
        return self.loop.submit(stop())

    def close(self) -> None:
        async def close() -> None:
            await asyncio.gather(*(s.close() for s in self.senders))
            if self._stack is not None:
                await self._stack.aclose()
        try:
            self.loop.submit(close(), 15.0)
        finally:
            self.loop.stop()


def run_headless_demo(n: int, seconds: float, out: Path, size: tuple[int, int] = (1280, 720),
                      gif_fps: float = 6.0) -> dict[str, Any]:
    """Run the demo offscreen; write ``grid.png`` and ``grid.gif`` into ``out``; return report."""
    from .face.capture import offscreen_window, save_png

    out.mkdir(parents=True, exist_ok=True)
    room = DemoRoom(n)
    url = room.start()
    print_web_links(url)
    window = offscreen_window(*size)
    from .face.renderer import read_pixels
    from .receiver.viewer import GridView, NetworkThread, RateMeter, save_gif

    net = NetworkThread(url, ROOM).start()
    left_out = missing_extras()
    if left_out:
        print(extras_line(left_out), flush=True)
    recorder = None if "record" in left_out else start_recording(room, url, out / "demo.mcap")
    r = net.receiver
    r.on_frame = lambda frame, now: room.probe.on_frame(frame, now, r.table.dims)
    meter = RateMeter()
    view = GridView(r.copy_state, lambda: r.model,
                    lambda: f"emolink demo  |  {len(r.table)} participant"
                            f"{'' if len(r.table) == 1 else 's'}  |  "
                            f"{meter(r.table.updates):.0f} updates/s")
    gif: list[Any] = []
    try:
        t0 = last = time.monotonic()
        next_gif = t0
        wire0 = r.wire_bytes_received
        sent0 = sum(s.wire_bytes_sent for s in room.senders)
        points0 = sum(s.points_sent for s in room.senders)
        frames = 0
        while (now := time.monotonic()) - t0 < seconds:
            view.frame(now - last, *size, connected=net.connected)
            last, frames = now, frames + 1
            if now >= next_gif:
                next_gif += 1.0 / gif_fps
                gif.append(read_pixels(*size))
            time.sleep(max(0.0, 1 / 30 - (time.monotonic() - now)))
        elapsed = time.monotonic() - t0
        points = sum(s.points_sent for s in room.senders) - points0
        up = sum(s.wire_bytes_sent for s in room.senders) - sent0
        down = r.wire_bytes_received - wire0
        final = room.rest()
        settle0 = time.monotonic()
        matched = 0
        while time.monotonic() - settle0 < SETTLE_TIMEOUT_S:
            with r.lock:
                matched = sum(r.table.point_of(pid) == q for pid, q in final.items())
            view.frame(1 / 30, *size, connected=net.connected)
            if matched == len(final):
                break
            time.sleep(1 / 30)
        for _ in range(30):                       # let the smoothing settle on screen
            view.frame(1 / 30, *size, connected=net.connected)
        image = read_pixels(*size)
        save_png(image, out / "grid.png")
        save_gif(gif, str(out / "grid.gif"), gif_fps)
        mood = write_mood_and_report(room, recorder, r, image, out,
                                     report="report" not in left_out)
        ms = np.array(room.probe.samples or [np.nan]) * 1000.0
        return {
            "participants": n, "seconds": round(elapsed, 1), "frames_drawn": frames,
            "faces_drawn": view.faces_drawn, "points_sent": points,
            "up_wire_bytes_per_participant_per_s": round(up / n / elapsed, 1),
            "down_wire_bytes_per_participant_per_s": round(down / n / elapsed, 1),
            "latency_ms_p50": round(float(np.percentile(ms, 50)), 1),
            "latency_ms_p99": round(float(np.percentile(ms, 99)), 1),
            "convergence": matched / max(len(final), 1),
            "snapshot": str(out / "grid.png"), "gif": str(out / "grid.gif"),
            "gif_frames": len(gif), "image": image, **mood,
        }
    finally:
        net.stop()
        window.close()
        room.close()


def start_recording(room: DemoRoom, url: str, path: Path) -> Any:
    """A Recorder of the demo room on the room's loop (needs the ``record`` extra)."""
    from .record.recorder import Recorder

    rec = Recorder(url, ROOM, path)
    room.loop.call(rec.start)
    return rec


def write_mood_and_report(room: DemoRoom, recorder: Any, receiver: Any, grid: Any,
                          out: Path, report: bool = True) -> dict[str, Any]:
    """The mood overview beside the grid (``grid-mood.png``); stop the recording (if any) and
    write its report (``report.png``, if ``report``); the figures for the demo's report."""
    from .face.capture import save_png
    from .receiver.moodpanel import make_overview, snapshot_beside

    save_png(snapshot_beside(make_overview(), receiver, grid), out / "grid-mood.png")
    figures: dict[str, Any] = {"mood_snapshot": str(out / "grid-mood.png")}
    if recorder is None:
        return figures
    room.loop.submit(recorder.close(), 15.0)
    figures |= {"recording": str(out / "demo.mcap"), "recorded_frames": recorder.frames}
    if report:
        from .record.mcapio import read_recording
        from .record.report import report_data
        from .record.reportplot import render
        from .record.timeline import build_timeline

        tl = build_timeline(read_recording(out / "demo.mcap"))
        render(report_data(tl, rules=tuple(make_overview().tracker.monitor.rules)),
               out / "report.png", "demo room")
        figures["report"] = str(out / "report.png")
    return figures


def run_window_demo(n: int) -> None:
    """The grid window and a map window on an embedded hub, until both are closed."""
    import pyglet

    from .model import EmotionModel, load_teaching
    from .receiver.viewer import exit_on_signals, open_grid_window
    from .sender.map_window import HEIGHT, WIDTH, MapState, MapWindow, sender_status

    room = DemoRoom(n)
    url = room.start()
    print_web_links(url)
    grid, net = open_grid_window(url, ROOM)
    me = Sender(url, ROOM, "you")
    room.loop.call(me.start)
    map_win = pyglet.window.Window(WIDTH, HEIGHT, caption="emolink map - you")
    MapWindow(map_win, MapState(load_teaching("paper")), EmotionModel.builtin(), me,
              sender_status(me))
    try:
        with exit_on_signals():         # SIGINT and SIGTERM close both, in the background too
            pyglet.app.run(None)        # each window draws itself when it changed
        for w in (grid, map_win):       # (a signal before the windows show: the default)
            if w.context is not None:
                w.dispatch_event("on_close")
                if w.context is not None:
                    w.close()
    finally:
        net.stop()
        with contextlib.suppress(Exception):
            room.loop.submit(me.close(), 5.0)
        room.close()
