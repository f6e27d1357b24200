"""Every view and report of a room with 0, 1 and 2 participants (issue 27: a teacher opens the
overview before the class arrives): the desktop grid, the mood overview and its statistics, the
`view --mood` command, a recording's report (PNG, HTML, CSV) and the web overview. Real hubs on
127.0.0.1 port 0, real senders and viewers; pictures go to tmp_path."""

from __future__ import annotations

import asyncio
import contextlib
import csv
import subprocess
import sys
import time
from collections.abc import Iterator
from io import BytesIO
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray
from PIL import Image

from emolink.aio import LoopThread
from emolink.face.capture import offscreen_window
from emolink.hub import Hub, HubConfig
from emolink.model import EmotionModel
from emolink.mood import AlertRule, MeanHistory, MoodTracker, Regions, density_grid, summarise
from emolink.mood.raster import DOT, map_image, map_pixel, region_map, sparkline_image
from emolink.protocol import dequantise, quantise
from emolink.receiver.viewer import GridView, NetworkThread
from emolink.sender import Sender

from .helpers import until

NAMES = ["Aiko", "Ben"]
SPOTS = [(-0.8, -0.7), (0.6, 0.5)]           # sadness, happy: far apart on the map
COUNTS = [0, 1, 2]
EMPTY_TEXT = "no one has joined yet"       # what every view says before anyone joins
W, H = 480, 320


def relayed(n: int) -> NDArray[np.float64]:
    """The first n spots as the hub relays them (quantised), ``(n, 2)``."""
    return np.array([dequantise(bytes(quantise(p))) for p in SPOTS[:n]],
                    dtype=np.float64).reshape(n, 2)


@contextlib.contextmanager
def room_of(n: int, room: str = "r") -> Iterator[tuple[str, LoopThread]]:
    """A hub on a background loop with ``n`` senders in ``room`` at their spots."""
    bg = LoopThread()
    ctx = Hub(HubConfig(host="127.0.0.1", port=0)).running()
    hub = bg.submit(ctx.__aenter__())
    senders: list[Sender] = []

    async def join(name: str, x: float, y: float) -> Sender:
        s = Sender(hub.url, room, name)
        s.start()
        await s.wait_connected(10)
        s.set_point(x, y)
        return s
    try:
        for name, (x, y) in zip(NAMES[:n], SPOTS[:n], strict=True):
            senders.append(bg.submit(join(name, x, y)))
        yield str(hub.url), bg
    finally:
        for s in senders:
            bg.submit(s.close())
        bg.submit(ctx.__aexit__(None, None, None))
        bg.stop()


def skin(img: NDArray[np.uint8]) -> NDArray[np.bool_]:
    rgb = img[..., :3].astype(int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return (r > 150) & (g > 0.65 * r) & (b < 0.6 * g)


def runs(mask: NDArray[np.bool_]) -> int:
    """How many separate runs of True a 1-D mask has (faces side by side, dots apart)."""
    m = np.concatenate([[False], mask.astype(bool), [False]])
    return int(np.count_nonzero(m[1:] & ~m[:-1]))


def dots(img: NDArray[np.uint8], tol: int = 12) -> NDArray[np.bool_]:
    return np.asarray(np.abs(img[..., :3].astype(int) - np.array(DOT)).max(axis=2) <= tol)


# -- the pure pieces: statistics, images, history --------------------------------------------

@pytest.mark.parametrize("n", COUNTS)
def test_mood_pieces_take_an_empty_room_one_and_two(n: int) -> None:
    regions = Regions.builtin()
    pts = relayed(n)
    stale = np.zeros(n, dtype=bool)
    s = summarise(pts, stale, regions, 1.0)
    assert s.n == s.n_active == n and int(s.counts.sum()) == n
    np.testing.assert_allclose(s.mean, pts.mean(axis=0) if n else np.zeros(2))
    assert s.density.sum() == pytest.approx(1.0 if n else 0.0)
    assert np.array_equal(regions.classify(pts), regions.classify(pts.astype(np.float32)))
    size = 120
    for p in (pts, pts.astype(np.float32), pts.ravel()):        # (n, 2), float32, flat
        img = map_image(size, p, stale, density_grid(pts), region_map(regions, size))
        assert img.shape == (size, size, 4)
        assert runs(dots(img).any(axis=0)) == n
        for c, r in map_pixel(pts, size):
            assert dots(img)[r, c]
    # Everyone stale: hollow rings, no mean, nothing counted.
    all_stale = summarise(pts, np.ones(n, dtype=bool), regions)
    assert all_stale.n == n and all_stale.n_active == 0 and not all_stale.counts.any()
    img = map_image(size, pts, np.ones(n, dtype=bool), all_stale.density)
    assert not dots(img).any()
    # The sparkline of n samples: a baseline only below two.
    history = MeanHistory()
    for k in range(n):
        history.add(float(k), pts[k])
    t, means = history.values()
    assert len(t) == n and means.shape == (n, 2)
    spark = sparkline_image(100, 30, t, means, 300.0)
    assert spark.shape == (30, 100, 4)
    # The tracker: an empty room raises no alert and keeps no history; one in sadness does.
    tracker = MoodTracker(regions, [AlertRule("sadness", 0.2, 0.0)])
    for k in range(3):
        tracker.update(pts, stale, float(k))
    assert tracker.monitor.events == [] if n == 0 else len(tracker.monitor.events) == 1
    assert len(tracker.history.values()[0]) == (0 if n == 0 else 3)
    assert tracker.status_line() == "" if n == 0 else "ALERT sadness" in tracker.status_line()


# -- the desktop grid, in-process (headless GL) ----------------------------------------------

@pytest.mark.parametrize("n", COUNTS)
def test_grid_view_draws_the_empty_state_or_the_faces(n: int) -> None:
    from emolink.face.renderer import read_pixels
    from emolink.receiver.viewer import _status_fn

    with room_of(n) as (url, bg):
        window = offscreen_window(W, H)
        net = NetworkThread(url, "r").start()
        try:
            view = GridView(net.receiver.copy_state, lambda: net.receiver.model,
                            _status_fn(net, "r"))
            t0 = time.monotonic()
            while not (net.connected and len(net.receiver.table) == n and
                       net.receiver.table.updates >= n):
                assert time.monotonic() - t0 < 15, "the viewer did not see the room"
                time.sleep(0.02)
            for _ in range(30):                        # faces glide to their points
                view.frame(1 / 20, W, H, connected=net.connected)
            img = read_pixels(W, H)
        finally:
            net.stop()
            window.close()
    assert view.faces_drawn == n
    assert f"{n} participant{'' if n == 1 else 's'}" in view.status_label.text
    face = skin(img)
    assert runs(face.any(axis=0)) == n                   # n faces side by side
    label = view.empty_label
    if n == 0:
        assert label.text == EMPTY_TEXT
        # The words are drawn, in the middle of the window, below the status line.
        x0, x1 = int(label.x - label.content_width / 2), int(label.x + label.content_width / 2)
        y0, y1 = int(H - label.y - label.content_height / 2), \
            int(H - label.y + label.content_height / 2)
        assert 0.3 * H < (y0 + y1) / 2 < 0.7 * H and 0.3 * W < (x0 + x1) / 2 < 0.7 * W
        ink = img[y0:y1, x0:x1, :3].min(axis=2) > 150
        assert ink.sum() > 100, ink.sum()
    else:
        assert label.text == ""
        for name in NAMES[:n]:
            seat = view.seat_of(name)
            assert seat is not None
            col, row = int(seat[0]), int(H - seat[1])
            assert face[row - 5:row + 5, col - 5:col + 5].mean() > 0.5, name


def test_the_grid_says_no_one_has_joined_until_someone_does_and_after_they_leave() -> None:
    with room_of(0) as (url, bg):
        window = offscreen_window(W, H)
        net = NetworkThread(url, "r").start()
        try:
            view = GridView(net.receiver.copy_state, lambda: net.receiver.model, lambda: "s")
            bg.submit(until(lambda: net.connected, timeout=10))
            view.frame(0.05, W, H, connected=True)
            assert view.empty_label.text == EMPTY_TEXT
            view.frame(0.05, W, H, connected=False)         # not connected: no claim made
            assert view.empty_label.text == ""

            async def come_and_go() -> Sender:
                s = Sender(url, "r", "Aiko")
                s.start()
                await s.wait_connected(10)
                return s
            s = bg.submit(come_and_go())
            bg.submit(until(lambda: len(net.receiver.table) == 1, timeout=10))
            view.frame(0.05, W, H, connected=True)
            assert view.faces_drawn == 1 and view.empty_label.text == ""
            bg.submit(s.close())
            bg.submit(until(lambda: len(net.receiver.table) == 0, timeout=10))
            view.frame(0.05, W, H, connected=True)
            assert view.faces_drawn == 0 and view.empty_label.text == EMPTY_TEXT
        finally:
            net.stop()
            window.close()


# -- the mood overview, drawn from a real Receiver's table -----------------------------------

@pytest.mark.parametrize("n", COUNTS)
def test_mood_overview_of_a_room_of_0_1_2(n: int, tmp_path: Path) -> None:
    from emolink.face.capture import save_png
    from emolink.receiver import Receiver

    async def watch(url: str) -> tuple[Any, list[int]]:
        async with Receiver(url, "r") as r:
            await until(lambda: r.connected.is_set() and len(r.table) == n and
                        r.table.updates >= n, timeout=10)
            tracker = MoodTracker()
            seen = []
            async for m in r.moods(tracker, interval=0.05):         # the program hook
                seen.append(m.n)
                if len(seen) == 3:
                    break
            return r.copy_state(), seen

    with room_of(n) as (url, bg):
        (_, names, points, stale, _), seen = bg.submit(watch(url))
    assert seen == [n, n, n] and sorted(names) == NAMES[:n]
    w, h = 460, 600
    window = offscreen_window(w, h)
    try:
        from emolink.face.renderer import clear, read_pixels
        from emolink.receiver.moodpanel import MoodOverview

        ov = MoodOverview(MoodTracker(rules=[AlertRule("sadness", 0.2, 0.0)]))
        for k in range(3):
            clear()
            s = ov.draw(points, stale, (0, 0, w, h), (w, h), EmotionModel.builtin(),
                        now=float(k))
        img = read_pixels(w, h)
    finally:
        window.close()
    save_png(img, tmp_path / f"overview-{n}.png")
    assert s.n == s.n_active == n and int(s.counts.sum()) == n
    title, status = ov.title.text, ov.status.text
    if n == 0:
        assert "no one has joined yet" in title and "mean" not in title, title
        assert status == "no alerts"
    else:
        assert f"{n} active, 0 stale" in title and "of the class is" in title, title
        assert "mean" not in title, title                 # the room in words, not coordinates
        assert "ALERT sadness" in status, status          # Aiko is in sadness
    mx, my, side = ov.map_rect
    top = h - (my + side)                                  # texture rows are top-down
    on_map = dots(img[top:top + side, mx:mx + side])
    assert runs(on_map.any(axis=0)) == n
    for c, r in map_pixel(np.asarray(points), side):
        assert on_map[r, c]
    # The room's mean as a face, bottom left: only when someone is there to have a mean.
    corner = skin(img[h - 90:h - 20, 5:80])
    assert (corner.sum() > 300) == (n > 0), corner.sum()


# -- `emolink view --headless --mood`: the teacher's first minute ----------------------------

@pytest.mark.parametrize("n", COUNTS)
def test_view_command_draws_the_grid_and_the_overview_of_0_1_2(n: int, tmp_path: Path) -> None:
    out = tmp_path / f"view-{n}.png"
    with room_of(n) as (url, bg):
        res = subprocess.run(
            [sys.executable, "-m", "emolink", "view", "--url", url, "--room", "r",
             "--headless", "--seconds", "2", "--mood", "--size", f"{W}x{H}", "--snapshot",
             str(out)], capture_output=True, text=True, timeout=90)
    assert res.returncode == 0, res.stderr
    assert f"{n} faces" in res.stdout, res.stdout
    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape == (H, W + 460, 3)                    # the grid and the overview beside it
    grid, panel = img[:, :W], img[:, W:]
    assert runs(skin(grid).any(axis=0)) == n
    if n == 0:                                            # the words in the grid's middle
        middle = grid[H // 3: 2 * H // 3, W // 5: 4 * W // 5].min(axis=2) > 150
        assert middle.sum() > 100, middle.sum()
    on_map = dots(panel[30:H - 100])                       # the map, without the face below it
    assert runs(on_map.any(axis=0)) == n


# -- a recording's report: `emolink record`, then `emolink report` ----------------------------

@pytest.mark.parametrize("n", COUNTS)
def test_report_of_a_recording_of_0_1_2(n: int, tmp_path: Path) -> None:
    from emolink.record.mcapio import read_recording
    from emolink.record.report import report_data
    from emolink.record.reportplot import render
    from emolink.record.timeline import build_timeline

    mcap = tmp_path / "class.mcap"
    with room_of(n, "class") as (url, bg):
        rec = subprocess.run([sys.executable, "-m", "emolink", "record", "--url", url,
                              "--room", "class", "--seconds", "3", "--out", str(mcap)],
                             capture_output=True, text=True, timeout=60)
    assert rec.returncode == 0, rec.stderr
    rep = subprocess.run([sys.executable, "-m", "emolink", "report", str(mcap), "--out",
                          str(tmp_path / "class.html")], capture_output=True, text=True,
                         timeout=90)
    assert rep.returncode == 0, rep.stderr
    assert rep.stdout.startswith(f"{n} participant"), rep.stdout
    png, page, table = (tmp_path / f"class.{ext}" for ext in ("png", "html", "csv"))
    assert png.exists() and page.exists() and table.exists()
    img = np.asarray(Image.open(png).convert("RGB"))
    assert img.shape[1:] == (1100, 3) and 600 < img.shape[0] < 1000 and img.std() > 20
    # The CSV: a header and one row per participant.
    rows = list(csv.reader(table.open(encoding="utf-8-sig")))
    assert rows[0][0] == "participant" and sorted(r[0] for r in rows[1:]) == NAMES[:n]
    sad = rows[0].index("% sadness")
    if n:
        assert rows[1][0] == "Aiko" and rows[1][sad] == "100"     # most time in sadness first
    # The page says how many, and what an empty room means.
    text = page.read_text(encoding="utf-8")
    people = f"{n} participant{'' if n == 1 else 's'}"
    assert people in text
    assert ("no one joined during the recording" in text) == (n == 0)
    assert all(name in text for name in NAMES[:n])
    # The picture: the table's title says how many; an empty room has no mean line at 0.
    data = report_data(build_timeline(read_recording(mcap)),
                       rules=(AlertRule("sadness", 0.4, 60.0),))
    assert len(data.names) == n and (data.active == n).all()
    fig = render(data, tmp_path / "again.png", "class")
    titles = [ax.get_title(loc="left") for ax in fig.axes]
    assert any(f": {people}" in t for t in titles), titles
    mean_x = np.asarray(fig.axes[0].lines[0].get_ydata(), dtype=np.float64)
    if n == 0:
        assert np.isnan(mean_x).all()                     # a mean of nobody is not neutral
        words = [t.get_text() for ax in fig.axes for t in ax.texts]
        assert "no one was in the room" in words, words
    else:
        np.testing.assert_allclose(mean_x, relayed(n)[:, 0].mean(), atol=1e-6)


# -- the web overview in Chromium --------------------------------------------------------------

@pytest.mark.parametrize("n", COUNTS)
def test_web_overview_and_list_of_a_room_of_0_1_2(n: int, tmp_path: Path) -> None:
    from benchmarks.browser import chromium

    async def js_until(page: Any, expr: str, what: str, timeout: float = 15.0) -> Any:
        for _ in range(int(timeout / 0.05)):
            value = await page.evaluate(expr)
            if value:
                return value
            await asyncio.sleep(0.05)
        raise AssertionError(f"timed out waiting for {what}: {page.emolink_errors}")

    async def main(url: str) -> None:
        port = url.rsplit(":", 1)[1]
        async with chromium() as ctx:
            page = await ctx.new_page()
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.emolink_errors = errors
            await page.set_viewport_size({"width": 1100, "height": 640})
            await page.goto(f"http://127.0.0.1:{port}/view?room=r&mood=1")
            await js_until(page, "window.emolinkView.state === 'joined' && "
                           f"window.emolinkView.mood.summary && "
                           f"window.emolinkView.mood.summary.n === {n} && "
                           f"window.emolinkView.faces === {n} && "
                           "window.emolinkView.mood.draws >= 1", "the room")
            await asyncio.sleep(0.5)
            title = await page.text_content("#mood-title")
            if n == 0:
                assert "no one has joined yet" in title and "mean" not in title, title
                assert await page.text_content("#summary") == "nobody in the room yet"
            else:
                assert f"{n} active, 0 stale" in title, title
            await page.keyboard.press("l")                      # and the list of everyone
            await js_until(page, "window.emolinkView.listShown", "the list")
            rows = page.locator("#list-body tr")
            assert await rows.count() == max(n, 1)
            if n == 0:                                          # the list says so too
                assert await rows.first.text_content() == "no one has joined yet"
            png = await page.screenshot(path=str(tmp_path / f"web-{n}.png"))
            img = np.asarray(Image.open(BytesIO(png)).convert("RGB"))
            box = await page.evaluate(
                "(() => { const c = document.getElementById('mood-map'); "
                "const r = c.getBoundingClientRect(); return [r.left, r.top, r.width]; })()")
            left, top, size = (int(v) for v in box)
            on_map = (img[top:top + size, left:left + size] > 235).all(axis=2)
            assert runs(on_map.any(axis=0)) == n
            # The mean face: drawn for a room with someone in it, empty for none.
            face = await page.evaluate(
                "(() => { const r = document.getElementById('mood-face')"
                ".getBoundingClientRect(); return [r.left, r.top, r.width, r.height]; })()")
            fl, ft, fw, fh = (int(v) for v in face)
            # (its first draw can come after the map's on a loaded machine: looked at again)
            for _ in range(20 if n else 1):
                if (skin(img[ft:ft + fh, fl:fl + fw]).mean() > 0.2) == (n > 0):
                    break
                await asyncio.sleep(0.25)
                img = np.asarray(Image.open(BytesIO(await page.screenshot())).convert("RGB"))
            assert (skin(img[ft:ft + fh, fl:fl + fw]).mean() > 0.2) == (n > 0)
            assert errors == [], errors

    with room_of(n) as (url, bg):
        asyncio.run(asyncio.wait_for(main(url), 90))


def test_report_of_a_room_where_no_one_was_active_and_of_no_sample(tmp_path: Path) -> None:
    """Everyone quiet for the whole recording: no mean, no shares, the plots say so; a gap
    (nobody there) is no pull toward 0 in the smoothed mean; a report of no sample still draws."""
    from emolink.protocol import Frame, ModelMsg, Welcome
    from emolink.record.mcapio import RecordingWriter, read_recording
    from emolink.record.report import ReportData, report_data, write_csv, write_html
    from emolink.record.reportplot import band, render, smooth
    from emolink.record.timeline import build_timeline

    model = EmotionModel.builtin()
    t0 = 1_700_000_000 * 10**9
    path = tmp_path / "quiet.mcap"
    w = RecordingWriter(path, {"room": "quiet"})
    w.add(Welcome(7, 0, model.id, 2, 20.0, 12.0).serialize(), t0)
    w.add(ModelMsg(model.id, model.data).serialize(), t0)
    w.add(Frame(0, 1, b"", ((1, "Aiko"),), (), (1,), 1).serialize(), t0)
    for s in range(1, 11):
        w.add(Frame(s, 0, b"", (), (), (1,), 1).serialize(), t0 + s * 10**9)
    w.close()
    data = report_data(build_timeline(read_recording(path)))
    assert len(data.t) == 11 and not data.active.any() and np.isnan(data.mean).all()
    assert not data.shares.any() and data.names == ["Aiko"]
    fig = render(data, tmp_path / "quiet.png", "quiet")
    assert "no one was active" in [t.get_text() for ax in fig.axes for t in ax.texts]
    write_csv(data, tmp_path / "quiet.csv")
    rows = list(csv.reader((tmp_path / "quiet.csv").open(encoding="utf-8-sig")))
    assert [r[:2] for r in rows[1:]] == [["Aiko", "0"]]
    write_html(data, tmp_path / "quiet.png", tmp_path / "quiet.html", "quiet")
    assert "1 participant</p>" in (tmp_path / "quiet.html").read_text(encoding="utf-8")
    # A gap stays a gap: the samples around it are averaged over those that have a value.
    v = np.array([[0.5], [0.5], [np.nan], [np.nan], [0.5], [0.5]])
    np.testing.assert_array_equal(smooth(v, 3), v)
    lo, hi = band(v, 3)
    np.testing.assert_array_equal(lo, v)
    np.testing.assert_array_equal(hi, v)
    # No sample at all (only through the API: `emolink report` refuses a file of no frames).
    empty = ReportData(0.0, np.zeros(0), np.zeros((0, 2)), np.zeros((0, 5)),
                       np.zeros(0, np.int64), [], np.zeros((0, 5)), [], data.labels)
    fig = render(empty, tmp_path / "none.png", "none")
    assert "no one was in the room" in [t.get_text() for ax in fig.axes for t in ax.texts]
    width, height = Image.open(tmp_path / "none.png").size      # as tall as its table
    assert width == 1100 and 600 < height < 800
