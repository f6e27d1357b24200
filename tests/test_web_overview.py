"""The web overview a teacher reads at 1280x720 (issue 32, items 6 and 8) and an empty room's
grid (Chromium): "needs attention" scrolls to its last names; the room in words, the numbers in
a tooltip; students at one point drawn as one dot with their count, inside the map; a region's
label moved off the dots under it; the sparkline's time axis; an empty room says so."""

from __future__ import annotations

import asyncio
from io import BytesIO
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from benchmarks.browser import chromium
from emolink.sender import Sender

from .helpers import running_hub
from .test_web_browser import js_until, open_page, run


async def room_of(hub: Any, spots: dict[str, tuple[float, float]]) -> list[Sender]:
    senders = [Sender(hub.url, "class", n) for n in spots]
    for s in senders:
        s.start()
    await asyncio.gather(*(s.wait_connected() for s in senders))
    for s, p in zip(senders, spots.values(), strict=True):
        s.set_point(*p)
    return senders


def test_needs_attention_scrolls_to_its_last_names_at_1280x720(tmp_path: Path) -> None:
    spots = {f"Student with a rather long name number {i:02d}": (-0.7 + i / 200, -0.6)
             for i in range(20)}
    spots |= {f"Happy student {i:02d}": (0.7, 0.3 + i / 50) for i in range(10)}

    async def main() -> None:
        async with running_hub() as hub, chromium() as ctx:
            senders = await room_of(hub, spots)
            try:
                page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/view?room=class"
                                       "&mood=1&alert=sadness:0.4:0", 1280, 720)
                await js_until(page, "window.emolinkView.mood.fired >= 1", what="the alert")
                await js_until(page, "document.getElementById('mood-attention').textContent"
                               ".startsWith('needs attention')", what="attention")
                text = await page.text_content("#mood-attention")
                assert text.endswith("and 8 more"), text               # 12 named of 20

                async def bottom() -> float:
                    return float(await page.evaluate(
                        "document.getElementById('mood-attention').getBoundingClientRect()"
                        ".bottom"))
                assert await bottom() > 720                      # below the window at first
                box = await page.evaluate("document.getElementById('mood')"
                                          ".getBoundingClientRect().toJSON()")
                await page.mouse.move(box["x"] + box["width"] / 2, box["y"] + 200)
                for _ in range(10):                                # as a person scrolls
                    await page.mouse.wheel(0, 400)
                    await asyncio.sleep(0.05)
                await js_until(page, "document.getElementById('mood-attention')"
                               ".getBoundingClientRect().bottom <= window.innerHeight",
                               what="the end of the list in view")
                top = await page.evaluate("document.getElementById('mood-attention')"
                                          ".getBoundingClientRect().top")
                assert 28 <= top < 720
                await page.screenshot(path=str(tmp_path / "attention.png"))
                assert page.emolink_errors == []
            finally:
                await asyncio.gather(*(s.close() for s in senders))
    run(main(), 120)


def test_the_overview_speaks_in_words_and_draws_three_at_one_point_as_three(
        tmp_path: Path) -> None:
    spots = {"Aiko": (-1.0, -1.0), "Ben": (-1.0, -1.0), "Chloé": (-1.0, -1.0),
             "Dmitri": (0.0, 0.0), "Eli": (0.7, 0.6), "Fay": (0.6, 0.7)}

    async def main() -> None:
        async with running_hub() as hub, chromium() as ctx:
            senders = await room_of(hub, spots)
            try:
                page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/view?room=class"
                                       "&mood=1", 1280, 720)
                await js_until(page, "window.emolinkView.mood.summary && "
                               "window.emolinkView.mood.summary.nActive === 6 && "
                               "window.emolinkView.moodPanel && "
                               "window.emolinkView.moodPanel.dots && "
                               "window.emolinkView.moodPanel.dots.length === 4", what="the dots")
                await asyncio.sleep(0.4)
                title = await page.text_content("#mood-title")
                assert title == ("mood  |  6 active, 0 stale  |  most of the class is sad; "
                                 "split into two groups: sad and happy"), title
                assert "mean" not in title and "spread" not in title
                tip = await page.get_attribute("#mood-title", "title")
                assert tip.startswith("mean ") and "spread" in tip, tip
                panel = await page.evaluate("""(() => { const m = window.emolinkView.moodPanel;
                    return {dots: m.dots, labels: m.labelRects, size: m.mapSize,
                            axis: m.sparkAxis}; })()""")
                three = [d for d in panel["dots"] if d["n"] == 3]
                assert len(three) == 1, panel["dots"]
                d, size = three[0], panel["size"]
                assert d["r"] > 6                                    # larger than one dot
                inset = 5                                            # the map's (dpr 1)
                assert d["cx"] - d["r"] >= inset and d["cy"] + d["r"] <= size - 1 - inset
                # No region label under a dot: neutral's moved off Dmitri's.
                for x, y, w, h in panel["labels"]:
                    for g in panel["dots"]:
                        inside = (x - g["r"] < g["cx"] < x + w + g["r"] and
                                  y - g["r"] < g["cy"] < y + h + g["r"])
                        assert not inside, (x, y, w, h, g)
                assert panel["axis"] == ["5 min ago", "now", 6]
                # On the screen: the dot of three is whole and white, its "3" dark inside it.
                box = await page.evaluate("document.getElementById('mood-map')"
                                          ".getBoundingClientRect().toJSON()")
                png = await page.screenshot(path=str(tmp_path / "overview.png"))
                img = np.asarray(Image.open(BytesIO(png)).convert("RGB")).astype(int)
                cx, cy = int(box["x"] + d["cx"]), int(box["y"] + d["cy"])
                r = int(d["r"])
                disc = img[cy - r + 2:cy + r - 1, cx - r + 2:cx + r - 1]
                white = (disc.min(axis=2) > 220).mean()
                dark = (disc.max(axis=2) < 90).mean()
                assert white > 0.35 and dark > 0.03, (white, dark)
                # The sparkline's axis words are drawn under it.
                spark = await page.evaluate("document.getElementById('mood-spark')"
                                            ".getBoundingClientRect().toJSON()")
                strip = img[int(spark["y"] + spark["height"] - 11):
                            int(spark["y"] + spark["height"]),
                            int(spark["x"]):int(spark["x"] + 60)]
                assert (strip.max(axis=2) > 150).sum() > 15
                assert page.emolink_errors == []
            finally:
                await asyncio.gather(*(s.close() for s in senders))
    run(main(), 120)


def test_an_empty_rooms_grid_and_list_say_no_one_has_joined_yet() -> None:
    async def main() -> None:
        async with running_hub() as hub, chromium() as ctx:
            page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/view?room=nobody",
                                   1280, 720)
            await js_until(page, "window.emolinkView.state === 'joined'", what="joined")
            await page.wait_for_selector("#empty", state="visible")
            assert await page.text_content("#empty") == "no one has joined yet"
            await page.keyboard.press("l")
            await js_until(page, "window.emolinkView.listShown", what="the list")
            await js_until(page, "document.getElementById('list-body').textContent === "
                           "'no one has joined yet'", what="the list says so")
            assert await page.is_visible("#list-body td")
            # Someone joins: the words go.
            async with Sender(hub.url, "nobody", "Aiko") as s:
                await s.wait_connected()
                await page.keyboard.press("l")
                await page.wait_for_selector("#empty", state="hidden")
            assert page.emolink_errors == []
    run(main(), 60)
