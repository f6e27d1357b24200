"""The desktop viewer's overview (issue 30, item 2; issue 32, item 7): its alert's "since" is the
hub's time (the Receiver asks for ENTERED, protocol.md), as the web grid's is; in a large room
`emolink view --headless --mood` draws the hub's SUMMARY, not the window's few dots; and a click
on a region of the window's overview asks the hub for its members (MEMBERS), listed a page at a
time (N, P). A real hub on 127.0.0.1; headless GL in-process, and the window itself under Xvfb
driven by xdotool."""

from __future__ import annotations

import asyncio
import contextlib
import re
import shutil
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from emolink.aio import LoopThread
from emolink.face.capture import offscreen_window
from emolink.hub import Hub, HubConfig
from emolink.mood import AlertRule
from emolink.mood.regions import Regions
from emolink.protocol import dequantise
from emolink.receiver.entries import EntryClock
from emolink.receiver.lecture import lecture_overview
from emolink.receiver.pager import PAGE_RADIUS_PX, page_shape
from emolink.receiver.viewer import GridView, NetworkThread
from emolink.sender import Sender

from .helpers import WindowApp, xvfb
from .test_viewer import run_until
from .test_web_lecture import ROOM, N, lecture, spots


@pytest.fixture()
def bg() -> Iterator[LoopThread]:
    loop = LoopThread()
    yield loop
    loop.stop()


def start_hub(bg: LoopThread, crowd: bool = False) -> tuple[str, Any]:
    """A hub on ``bg`` (with the lecture's 1,200 still senders when ``crowd``); its url and
    what stops it."""
    stop = asyncio.Event()
    ready: list[str] = []

    async def serve() -> None:
        async with Hub(HubConfig(host="127.0.0.1", port=0)).running() as hub:
            ready.append(hub.url)
            if crowd:
                async with lecture(hub, moving=False):
                    ready.append("crowd")
                    await stop.wait()
            else:
                await stop.wait()
    done = asyncio.run_coroutine_threadsafe(serve(), bg.loop)
    t0 = time.monotonic()
    while len(ready) < (2 if crowd else 1):
        assert time.monotonic() - t0 < 60 and not done.done(), "no hub"
        time.sleep(0.05)

    def halt() -> None:
        bg.loop.call_soon_threadsafe(stop.set)
        done.result(30)
    return ready[0], halt


def test_the_entry_clock_takes_the_hubs_seed_at_its_first_look() -> None:
    c = EntryClock()
    c.seed([(5, 42), (9, 0)], 100.0)
    ids, stale = np.array([5, 9, 7]), np.zeros(3, bool)
    c.update(ids, np.array([3, 3, 3]), 101.0)
    assert c.since == {5: 58.0, 9: 100.0, 7: 101.0}
    assert c.held_since(ids, np.array([3, 3, 3]), stale, 3, 2) == 100.0
    c.update(ids, np.array([3, 1, 3]), 102.0)                 # 9 moves: a new entry
    assert c.since[9] == 102.0 and c.held_since(ids, np.array([3, 1, 3]), stale, 3, 3) is None
    c.update(np.array([5]), np.array([3]), 103.0)             # 9 and 7 left: forgotten
    assert set(c.since) == {5}


def test_the_overviews_since_is_when_the_students_turned_not_when_the_viewer_began(
        bg: LoopThread) -> None:
    url, halt = start_hub(bg)

    async def sad(name: str) -> Sender:
        s = Sender(url, "r", name)
        s.start()
        await s.wait_connected(10)
        s.set_point(-0.7, -0.7)
        return s
    window = offscreen_window(640, 360)
    students = [bg.submit(sad(n)) for n in ("Aiko", "Ben", "Cid")]
    turned_wall, turned = time.time(), time.monotonic()
    time.sleep(4.0)                                            # sad for 4 s before the viewer
    net = NetworkThread(url, "r").start()
    began = time.monotonic()
    try:
        view = GridView(net.receiver.copy_state, lambda: net.receiver.model, lambda: "",
                        net.lecture)
        run_until(view, lambda: len(net.receiver.table) == 3 and net.receiver.entered
                  is not None, net, 15, (640, 360))
        view.update(0.0, 640, 360)                              # drains ENTERED into the clock
        shown = lecture_overview(2, net.lecture.entries, [AlertRule("sadness", 0.5, 2.0)])
        tracker = shown.tracker
        shown.tick(*net.lecture.overview_rows(tracker, net.receiver))
        # Held for 4 s already by the hub's clock: it fires at the viewer's first look.
        assert [e.rule.region for e in tracker.monitor.events] == ["sadness"]
        since = tracker.monitor.events[0].since
        assert turned - 1.0 <= since <= began - 2.5, (since - turned, began - turned)
        line = tracker.status_line()
        m = re.search(r" since (\d\d):(\d\d):(\d\d)$", line)
        assert m and line.startswith("ALERT sadness 100% (>= 50% for 2 s) since "), line
        said = time.localtime(turned_wall)
        assert abs((int(m[1]) * 3600 + int(m[2]) * 60 + int(m[3])) - (
            said.tm_hour * 3600 + said.tm_min * 60 + said.tm_sec)) % 86400 <= 2, line
    finally:
        net.stop()
        window.close()
        for s in students:
            bg.submit(s.close())
        halt()


def test_a_large_rooms_overview_draws_the_summary_and_lists_a_regions_members(
        bg: LoopThread, tmp_path: Path) -> None:
    windows = bool(shutil.which("Xvfb") and shutil.which("xdotool"))
    with contextlib.ExitStack() as stack:
        # Xvfb first: its select() needs a descriptor under 1024, before the 1,200 sockets.
        display = stack.enter_context(xvfb()) if windows else ""
        large_room(bg, tmp_path, display)
    if not windows:
        pytest.skip("the window's part: scripts/test installs xvfb and xdotool")


def large_room(bg: LoopThread, tmp_path: Path, display: str) -> None:
    from emolink.receiver.viewer import run_headless

    url, halt = start_hub(bg, crowd=True)
    regions = Regions.builtin("paper")
    sad = int((regions.classify(dequantise(spots())) == regions.index("sadness")).sum())
    try:
        # --headless --mood: the overview counts the room from the SUMMARY, while the table
        # holds the page and its margins only.
        shot = tmp_path / "lecture.png"
        out = run_headless(url, ROOM, 6.0, str(shot), mood=True)
        cols, rows = page_shape(1280, 720 - 26, PAGE_RADIUS_PX, 18.0)
        assert out["participants"] <= 3 * cols * rows < N
        mood = out["mood"]
        assert mood is not None and mood.n == N, (mood and mood.n, out["participants"])
        assert int(mood.counts[regions.index("sadness")]) == sad
        assert shot.stat().st_size > 0
        if display:
            window_lists_members(url, sad, display)
    finally:
        halt()


def window_lists_members(url: str, sad: int, display: str) -> None:
    """The window (``emolink view --mood -v``) under Xvfb: a click on the overview's sad
    quadrant lists its members from the hub, N the next page."""
    from emolink.receiver.moodpanel import PAD_PX, SPARK_PX, STATUS_PX, TITLE_PX, panel_rect

    px, _, pw, ph = panel_rect(1280, 720)
    side = min(pw - 2 * PAD_PX, ph - TITLE_PX - SPARK_PX - STATUS_PX - 3 * PAD_PX)
    mx, my = px + (pw - side) // 2, STATUS_PX + SPARK_PX + 2 * PAD_PX
    # The sad quadrant's middle (x -0.5, y -0.5), in X's coordinates (y down).
    click = (mx + side // 4, 720 - (my + side // 4))

    async def main(display: str) -> None:
        win = WindowApp(display, "view", "--url", url, "--room", ROOM, "--mood", "-v")
        app = await win.start()
        try:
            await win.line_with("paged: faces 1 to ")
            wid = await win.window_id(f"emolink - {ROOM}")
            await asyncio.sleep(1.0)
            await win.xdotool("mousemove", "--window", wid, str(click[0]), str(click[1]),
                              "click", "1")
            first = await win.line_with("members: sadness: ")
            assert f"(1 to 30 of {sad:,}; N, P: more)" in first, first
            names = re.findall("\u2068(p\\d+)\u2069", first)
            assert len(names) == 30 and names == sorted(names), first
            await win.xdotool("key", "--window", wid, "n")
            second = await win.line_with(f"(31 to 60 of {sad:,}")
            assert re.findall("\u2068(p\\d+)\u2069", second)[0] > names[-1], second
            await win.xdotool("key", "--window", wid, "Escape")
            assert await asyncio.wait_for(app.wait(), 20) == 0
            assert "Traceback" not in "".join(win.log)
        finally:
            await win.stop()

    asyncio.run(asyncio.wait_for(main(display), 120))
