"""The mood overview's pixels: dots where the points are, hollow when stale, the alert tint; and
a real room drawn from a Receiver (the README's picture)."""

from __future__ import annotations

import asyncio
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from emolink.face.capture import offscreen_window, save_png
from emolink.model import EmotionModel
from emolink.mood import AlertRule, MoodTracker, Regions, density_grid
from emolink.mood.raster import DOT, STALE, map_image, map_pixel, region_map
from emolink.receiver import Receiver
from emolink.sender import Sender
from emolink.sender.motion import Wander

from .helpers import running_hub, until

PTS = np.array([[-0.6, -0.7], [0.5, 0.5], [0.8, -0.3], [-0.4, 0.6], [0.0, 0.0]], np.float32)
STALE_MASK = np.array([False, False, False, True, False])


def near(px: NDArray[np.uint8], colour: tuple[int, int, int], tol: int = 12) -> bool:
    return bool(np.abs(px[:3].astype(int) - np.array(colour)).max() <= tol)


def test_map_image_stamps_dots_rings_and_the_alert_region() -> None:
    size = 200
    regions = Regions.builtin()
    sad = regions.index("sadness")
    img = map_image(size, PTS, STALE_MASK, density_grid(PTS), region_map(regions, size), (sad,))
    cells = map_pixel(PTS, size)
    for (c, r), stale in zip(cells, STALE_MASK, strict=True):
        if stale:      # hollow: the ring is drawn, the centre is not
            assert near(img[r, c + 4], STALE) and not near(img[r, c], STALE)
        else:
            assert near(img[r, c], DOT) and near(img[r + 2, c - 2], DOT)
    assert (c, r) == (100, 100)
    # Only the sadness quadrant is tinted red: compare an empty spot in it and in anger.
    in_sad, in_anger = img[190, 30, :3].astype(int), img[190, 170, :3].astype(int)
    assert in_sad[0] - in_sad[2] > 40 and in_anger[0] - in_anger[2] < 40
    # No dot where there is no point.
    assert not (np.abs(img[20:60, 20:60, :3].astype(int) - DOT).max(axis=2) < 12).any()


def test_overview_frame_shows_the_points_where_they_are() -> None:
    w, h = 420, 560
    window = offscreen_window(w, h)
    try:
        from emolink.face.renderer import clear, read_pixels
        from emolink.receiver.moodpanel import MoodOverview

        ov = MoodOverview(MoodTracker(rules=[AlertRule("sadness", 0.2, 0.0)]))
        clear()
        s = ov.draw(PTS, STALE_MASK, (0, 0, w, h), (w, h), EmotionModel.builtin(), now=1.0)
        img = read_pixels(w, h)
    finally:
        window.close()
    assert s.n_active == 4 and s.count_of("sadness") == 1 and s.alerts == ("sadness",)
    mx, my, side = ov.map_rect
    cells = map_pixel(PTS, side)
    for (c, r), stale in zip(cells, STALE_MASK, strict=True):
        col, row = mx + c, (h - (my + side)) + r           # texture rows are top-down
        if stale:
            assert not near(img[row, col], DOT)
        else:
            assert near(img[row, col], DOT, 20), (col, row, img[row, col])
    # The mean face: skin-coloured pixels in the bottom-left corner.
    corner = img[h - 90:h - 20, 5:80, :3].astype(int)
    assert ((corner[..., 0] > 180) & (corner[..., 1] > 120) & (corner[..., 2] < 110)).sum() > 300


def test_overview_of_a_real_room_from_a_receiver(tmp_path: Path) -> None:
    n = 24

    async def main() -> tuple[list[str], NDArray[np.float32], NDArray[np.bool_]]:
        async with running_hub() as hub, Receiver(hub.url, "c") as r:
            senders = [Sender(hub.url, "c", f"s{i}") for i in range(n)]
            for s in senders:
                s.start()
            await asyncio.gather(*(s.wait_connected() for s in senders))
            walks = [Wander(seed=40 + i) for i in range(n)]
            for step in range(50):
                for s, wk in zip(senders, walks, strict=True):
                    s.set_point(*wk.at(step * 0.1 + 3.0))
                await asyncio.sleep(0.02)
            await until(lambda: r.table.updates >= n and len(r.table) == n, timeout=10)
            await asyncio.sleep(0.5)
            tracker = MoodTracker()
            summaries = []
            async for m in r.moods(tracker, interval=0.05):      # the program hook
                summaries.append(m)
                if len(summaries) == 3:
                    break
            assert summaries[-1].n == n and summaries[-1].counts.sum() == n
            ids, names, points, stale, _ = r.copy_state()
            await asyncio.gather(*(s.close() for s in senders))
            return names, points, stale  # type: ignore[return-value]
    names, points, stale = asyncio.run(main())
    from emolink.receiver.moodpanel import overview_picture

    w, h = 460, 600
    img, (mx, my, side) = overview_picture(points, stale, w, h, [AlertRule("sadness", 0.2, 0.0)])
    cells = map_pixel(points, side)
    hits = sum(near(img[(h - (my + side)) + r, mx + c], DOT, 20) for c, r in cells)
    assert hits >= n - 2          # a neighbour's ring may cover a dot's centre pixel
    save_png(img, tmp_path / "mood-overview.png")     # docs/'s copy: scripts/docs_shots


def test_view_command_headless_draws_the_overview_beside_the_grid(tmp_path: Path) -> None:
    import subprocess
    import sys

    from PIL import Image

    out = tmp_path / "g.png"

    async def main() -> subprocess.CompletedProcess[str]:
        async with running_hub() as hub, Sender(hub.url, "v", "Aiko") as s:
            s.set_point(-0.8, -0.8)
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "emolink", "view", "--url", hub.url, "--room", "v",
                "--headless", "--seconds", "2", "--mood", "--size", "400x300", "--snapshot",
                str(out), stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
            so, se = await asyncio.wait_for(proc.communicate(), 60)
            return subprocess.CompletedProcess([], proc.returncode or 0, so.decode(), se.decode())
    res = asyncio.run(main())
    assert res.returncode == 0, res.stderr
    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape == (300, 800, 3)                 # the grid (400) and the overview beside it
    # The one participant's dot, in the sadness quadrant of the overview's map.
    right = img[:, 400:]
    white = (np.abs(right.astype(int) - DOT).max(axis=2) < 20)
    rows, cols = np.nonzero(white[40:240])
    assert len(rows) > 10 and cols.mean() < 200 and rows.mean() > 100
