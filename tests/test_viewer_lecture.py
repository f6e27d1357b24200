"""The desktop viewer in a lecture (issue 30, items 2 and 3): the pager's rules (pure, the twin
of the page's pager.js), the hub's SUMMARY as the overview's summary, and the grid window under
Xvfb against a real hub with 1,200 cheap senders: it pages, subscribes to what it shows (read
at the hub: the viewer's subscription), and PageDown / End move it."""

from __future__ import annotations

import asyncio
import shutil
import time

import numpy as np
import pytest

from emolink.hub.summary import regions_for, summarise
from emolink.mood import MoodTracker
from emolink.mood.regions import Regions
from emolink.protocol import MAX_WINDOW, Summary, dequantise, parse_hub
from emolink.receiver.lecture import SummaryTracker, mood_summary
from emolink.receiver.pager import LARGE_ROOM, RESUBSCRIBE_S, Pager, page_layout, page_shape

from .helpers import WindowApp, running_hub, xvfb
from .test_web_lecture import ROOM, N, lecture, spots


def test_the_pager_pages_a_large_room_and_subscribes_to_the_page_and_its_margins() -> None:
    p = Pager()
    assert not p.set_total(LARGE_ROOM) and p.due(0.0) is None      # small: as before
    assert p.set_total(1200) and p.paged
    p.set_size(100, 10)
    sub = p.due(0.0)
    assert sub is not None and (sub.offset, sub.count) == (0, 300)
    p.sent(sub, 0.0)
    assert p.due(1.0) is None                           # in flight
    p.full_frame()                                      # the join's snapshot
    assert p.held.offset == 0 and p.held.count > MAX_WINDOW
    p.full_frame()                                      # the answer
    assert (p.held.offset, p.held.count) == (0, 300) and p.settled()
    assert p.words() == "faces 1 to 100 of 1,200"
    assert p.move("PageDown") and p.settled()           # inside the margin: no SUBSCRIBE
    assert p.move("End") and p.offset == 1100 and not p.settled()
    assert p.due(0.0 + RESUBSCRIBE_S / 2) is None       # too soon after the last
    sub = p.due(1.0)
    assert sub is not None and (sub.offset, sub.count) == (1000, 300)
    assert p.words() == "faces 1,101 to 1,200 of 1,200"
    assert not p.move("", 5) and p.move("", -1) and p.offset == 1090   # a row
    # Rows of the table on the page, in seat order (case fold, name, id), with their cells.
    q = Pager()
    q.set_total(400)
    q.set_size(2, 2)
    q.move("", 1)                                       # seats 2 and 3 of the whole room
    rows, slots = q.page([7, 3, 9, 4], ["bea", "Ann", "ann", "Cid"])
    assert (rows, slots) == ([0, 3], [0, 1])            # Ann, ann, bea, Cid
    sub = q.due(0.0)
    assert sub is not None
    q.sent(sub, 0.0)
    assert not q.set_total(250, 0, from_summary=True) and q.set_total(200, 0, True)
    sub = q.due(10.0)                                   # whole again: MAX_WINDOW from seat 0
    assert not q.paged and sub is not None and (sub.offset, sub.count) == (0, MAX_WINDOW)


def test_a_page_is_cols_by_rows_of_faces_at_least_the_radius() -> None:
    cols, rows = page_shape(1280, 694, 28.0, 18.0)
    layout = page_layout(cols, rows, 1280, 720, 18.0, 26)
    assert len(layout) == cols * rows and layout[0, 2] >= 28.0
    assert layout[cols - 1, 1] == layout[0, 1] and layout[cols, 1] < layout[0, 1]


def test_the_hubs_summary_is_the_overviews_summary_of_the_same_points() -> None:
    q = spots(500)
    stale = np.zeros(500, bool)
    stale[:40] = True
    hub = parse_hub(summarise(7, q, stale, regions_for(2)).serialize())
    assert isinstance(hub, Summary)
    regions = Regions.builtin("paper")
    s = mood_summary(hub, regions, 3.0)
    local = MoodTracker(regions).update(dequantise(q), stale, 3.0)
    assert s.n == 500 and s.n_active == 460 and s.labels == local.labels
    assert list(s.counts) == list(local.counts)
    assert np.allclose(s.mean, local.mean, atol=1 / 127)
    tracker = SummaryTracker(regions)
    tracker.hub = hub
    t = tracker.update(np.zeros((0, 2)), np.zeros(0, bool), 4.0)
    assert list(t.counts) == list(local.counts) and tracker.history.values()[0][-1] == 4.0
    assert t.density.shape == (8, 8) and abs(t.density.sum() - 1) < 1e-9


@pytest.mark.skipif(not (shutil.which("Xvfb") and shutil.which("xdotool")),
                    reason="scripts/test installs xvfb and xdotool")
def test_the_grid_window_pages_a_lecture_and_subscribes_to_its_page() -> None:
    from PIL import ImageGrab

    async def main(display: str) -> None:
        async with running_hub() as hub, lecture(hub, moving=True):
            win = WindowApp(display, "view", "--url", hub.url, "--room", ROOM, "--mood", "-v")
            app = await win.start()

            def want() -> tuple[int, int] | None:
                subs = hub.directory.rooms[ROOM].subs
                ws = list(subs.of.values())
                return (ws[0].offset, ws[0].count) if ws else None

            try:
                first = await win.line_with("paged: faces 1 to ")
                size = int(first.split("faces 1 to ")[1].split()[0].replace(",", ""))
                assert 20 <= size <= 400, first
                for _ in range(100):
                    if want() == (0, min(3 * size, MAX_WINDOW)):
                        break
                    await asyncio.sleep(0.1)
                assert want() == (0, min(3 * size, MAX_WINDOW)), (want(), "".join(win.log))
                wid = await win.window_id(f"emolink - {ROOM}")
                await win.xdotool("key", "--window", wid, "Next")            # PageDown
                await win.line_with(f"page: faces {size + 1:,} to {2 * size:,} of 1,200")
                await win.xdotool("key", "--window", wid, "End")
                await win.line_with(f"page: faces {N - size + 1:,} to 1,200 of 1,200")
                end = (max(0, N - 2 * size), min(3 * size, MAX_WINDOW))
                for _ in range(100):
                    if want() == end:
                        break
                    await asyncio.sleep(0.1)
                assert want() == end, (want(), end)
                group = hub.directory.rooms[ROOM].subs.groups[next(iter(
                    hub.directory.rooms[ROOM].subs.of.values()))]
                assert len(group.members) <= 3 * size < N
                await asyncio.sleep(1.0)
                img = np.asarray(ImageGrab.grab(xdisplay=display).convert("RGB"))[:720, :1280]
                r, g, b = (img[..., k].astype(int) for k in range(3))
                assert ((r > 150) & (g > 0.65 * r) & (b < 0.6 * g)).mean() > 0.03  # faces
                await win.xdotool("key", "--window", wid, "Escape")
                assert await asyncio.wait_for(app.wait(), 20) == 0
                assert "Traceback" not in "".join(win.log)
            finally:
                await win.stop()

    with xvfb() as display:
        asyncio.run(asyncio.wait_for(main(display), 120))


def test_a_viewer_joining_past_the_full_view_limit_gets_no_points() -> None:
    """protocol.md: past the limit an unsubscribed viewer gets ERROR FULL, then SUMMARY and
    empty heartbeat FRAMEs only (its first tick's shared FRAME carried the room's points)."""
    from emolink.protocol import Frame, Hello, quantise

    from .helpers import MemoryViewer, make_room, tick

    room = make_room(full_view_limit=3)
    for i, name in enumerate("abcd"):
        room.join(f"s{i}", Hello("r", name, 1, None), 0.0)
        room.point(f"s{i}", quantise((0.5, 0.5)), 0.0)
    tick(room, [], 0.05)
    late = MemoryViewer(room, "late", 0.06)
    room.point("s0", quantise((-0.5, 0.5)), 0.07)        # the room moves in its first tick
    tick(room, [late], 0.1)
    tick(room, [late], 0.15)
    moved = [m for m in late.messages if isinstance(m, Frame) and len(m.points)]
    assert moved == [], moved


def test_the_grid_view_holds_its_window_only_and_the_overview_draws_the_summary() -> None:
    """In-process (headless GL): the view's table holds the page and its margins, never the
    room; End shows the last seats; the overview's tracker counts the SUMMARY's regions."""
    from emolink.aio import LoopThread
    from emolink.face.capture import offscreen_window
    from emolink.hub import Hub, HubConfig
    from emolink.receiver.lecture import lecture_overview
    from emolink.receiver.viewer import GridView, NetworkThread

    from .test_viewer import run_until

    bg = LoopThread()
    stop = asyncio.Event()
    ready: list[str] = []

    async def serve() -> None:
        async with Hub(HubConfig(host="127.0.0.1", port=0)).running() as hub, \
                lecture(hub, moving=False):
            ready.append(hub.url)
            await stop.wait()
    done = asyncio.run_coroutine_threadsafe(serve(), bg.loop)
    window = offscreen_window(1280, 720)
    net = None
    try:
        t0 = time.monotonic()
        while not ready:
            assert time.monotonic() - t0 < 60 and not done.done(), "no hub"
            time.sleep(0.05)
        net = NetworkThread(ready[0], ROOM).start()
        view = GridView(net.receiver.copy_state, lambda: net.receiver.model, lambda: "",
                        net.lecture)
        pager = net.lecture.pager
        size = (1280, 720)
        run_until(view, lambda: pager.paged and view.faces_drawn == pager.size and
                  view.seat_of("p00000") is not None, net, 30, size)
        assert len(net.receiver.table) <= 3 * pager.size < N
        assert view.move_page("End")
        run_until(view, lambda: view.seat_of("p01199") is not None and
                  view.seat_of("p00000") is None, net, 15, size)
        assert len(net.receiver.table) <= 3 * pager.size
        overview = lecture_overview(2)
        overview.tracker.hub = net.lecture.summary
        s = overview.tracker.update(np.zeros((0, 2)), np.zeros(0, bool))
        regions = Regions.builtin("paper")
        region_of = regions.classify(dequantise(spots()))
        assert s.n == N and list(s.counts) == [int((region_of == k).sum())
                                               for k in range(len(regions))]
    finally:
        if net is not None:
            net.stop()
        window.close()
        bg.loop.call_soon_threadsafe(stop.set)
        done.result(30)
        bg.stop()
