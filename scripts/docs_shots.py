"""Make the README's pictures of the web pages and the report, on purpose (tests write theirs to
a temporary folder). Run by ``scripts/docs_shots``; look at each picture before committing it.

- docs/web-join-phone.png: the join page of a class link on a 390x844 phone, a name typed
- docs/web-map.png: the emotion map after pressing 1 (happy)
- docs/web-grid.png: the class grid of 30, long names among them, at 1280x720
- docs/web-mood.png: the grid with the overview, the sadness region opened (clicked)
- docs/report.png: the report of a 45-minute lesson (a synthetic class of 30)
- docs/mood-overview.png: the desktop mood overview of a room of 24 wandering participants
- docs/web-join-phone-ja.png: the join page of a class link made with --lang ja, on a phone
- docs/web-map-ar.png: the emotion map in Arabic, right to left, after pressing 4 (sadness)
- docs/web-mood-ja.png: the grid with the overview in Japanese, the sadness region opened

``--only i18n`` makes only the last three (the pages in other languages).
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.browser import chromium  # noqa: E402
from emolink.hub import Hub, HubConfig  # noqa: E402
from emolink.hub.auth import mint_class_token  # noqa: E402
from emolink.sender import Sender  # noqa: E402
from emolink.sender.motion import Wander  # noqa: E402
from emolink.web.links import class_url  # noqa: E402

DOCS = ROOT / "docs"
SECRET = "a-secret-for-the-pictures-only-0123456789"
NAMES = ["Valentina Schwarzenberger-Hohenlohe", "Umar", "Aiko Tanaka", "Ben", "Chloé Dubois",
         "Dmitri Ivanov", "Emeka Okafor", "Fatima Zahra", "Gabriel", "山田 花子",
         "Ines", "Jonas Müller", "Kenji", "Leila Haddad", "Maximilian Alexander von Habsburg",
         "Nadia", "Omar", "Priya Ramanathan", "Quinn", "Rosa", "Sven", "Tamar",
         "Guadalupe Fernández de Córdoba y Mendoza", "Viktor", "Wen", "Yusuf", "Zoe",
         "Kwame Nkrumah-Asante Mensah", "김민준", "Li"]


async def until(page: object, expr: str, timeout: float = 20.0) -> None:
    """Poll ``expr`` in the page (the page's CSP forbids playwright's wait_for_function)."""
    for _ in range(int(timeout / 0.05)):
        if await page.evaluate(expr):  # type: ignore[attr-defined]
            return
        await asyncio.sleep(0.05)
    raise TimeoutError(expr)


async def class_7b(hub: Hub) -> list[Sender]:
    """The class 7b of the pictures: 30 students joined, 13 of them sad, the rest wandering."""
    senders = [Sender(hub.url, "7b", n) for n in NAMES]
    for s in senders:
        s.start()
    await asyncio.gather(*(s.wait_connected() for s in senders))
    walks = [Wander(seed=i) for i in range(len(senders))]
    for i, (s, w) in enumerate(zip(senders, walks, strict=True)):
        sad = (-0.45 - 0.1 * (i % 5), -0.4 - 0.12 * (i // 5))      # 13 of 30 in sadness
        s.set_point(*(sad if i < 13 else w.at(3.0 + i)))
    return senders


async def pages() -> None:
    hub = Hub(HubConfig(host="127.0.0.1", port=0))
    async with hub.running(), chromium() as ctx:
        base = f"http://127.0.0.1:{hub.port}"
        senders = await class_7b(hub)
        try:
            page = await ctx.new_page()
            await page.set_viewport_size({"width": 1280, "height": 720})
            await page.goto(f"{base}/view?room=7b")
            await until(page, "window.emolinkView.faces === 30")
            await asyncio.sleep(1.0)
            await page.screenshot(path=str(DOCS / "web-grid.png"))
            await page.keyboard.press("m")
            await until(page, "window.emolinkView.mood.draws >= 1")
            box = await page.evaluate("document.getElementById('mood-map')"
                                      ".getBoundingClientRect().toJSON()")
            await page.mouse.click(box["x"] + 0.2 * box["width"], box["y"] + 0.8 * box["height"])
            await asyncio.sleep(0.5)
            await page.screenshot(path=str(DOCS / "web-mood.png"))
            me = await ctx.new_page()
            await me.set_viewport_size({"width": 900, "height": 600})
            await me.goto(f"{base}/?room=7b&name=Webby")
            await until(me, "window.emolinkMap.modelId")
            await me.focus("#map")
            await me.keyboard.press("1")
            await asyncio.sleep(0.8)
            await me.screenshot(path=str(DOCS / "web-map.png"))
        finally:
            await asyncio.gather(*(s.close() for s in senders))
    private = Hub(HubConfig(host="127.0.0.1", port=0, secret=SECRET))
    async with private.running(), chromium(has_touch=True, is_mobile=True) as ctx:
        link = class_url(f"http://127.0.0.1:{private.port}", "7b",
                         mint_class_token(SECRET, "7b", 30))
        phone = await ctx.new_page()
        await phone.set_viewport_size({"width": 390, "height": 844})
        await phone.goto(link)
        await phone.fill("#name", "山田 花子")
        await phone.screenshot(path=str(DOCS / "web-join-phone.png"))


async def other_languages() -> None:
    """The join page of a Japanese class link on a phone, the map in Arabic, the teacher's
    grid with the overview in Japanese (the sadness region opened)."""
    private = Hub(HubConfig(host="127.0.0.1", port=0, secret=SECRET))
    async with private.running(), chromium(has_touch=True, is_mobile=True,
                                           locale="ja-JP") as ctx:
        link = class_url(f"http://127.0.0.1:{private.port}", "7b",
                         mint_class_token(SECRET, "7b", 30), lang="ja")
        phone = await ctx.new_page()
        await phone.set_viewport_size({"width": 390, "height": 844})
        await phone.goto(link)
        await until(phone, "document.documentElement.lang === 'ja' && "
                    "!document.getElementById('join').hidden")
        await phone.fill("#name", "山田 花子")
        await phone.screenshot(path=str(DOCS / "web-join-phone-ja.png"))
    hub = Hub(HubConfig(host="127.0.0.1", port=0))
    async with hub.running(), chromium() as ctx:
        base = f"http://127.0.0.1:{hub.port}"
        senders = await class_7b(hub)
        try:
            me = await ctx.new_page()
            await me.set_viewport_size({"width": 900, "height": 600})
            await me.goto(f"{base}/?room=7b&name=سارا&lang=ar")
            await until(me, "window.emolinkMap && window.emolinkMap.modelId")
            await me.focus("#map")
            await me.keyboard.press("4")
            await asyncio.sleep(0.8)
            await me.screenshot(path=str(DOCS / "web-map-ar.png"))
            await me.click("#leave")             # she leaves: the grid shows the 30
            await me.close()
            page = await ctx.new_page()
            await page.set_viewport_size({"width": 1280, "height": 720})
            await page.goto(f"{base}/view?room=7b&mood=1&lang=ja")
            await until(page, "window.emolinkView && window.emolinkView.faces === 30 && "
                        "window.emolinkView.mood.draws >= 1")
            box = await page.evaluate("document.getElementById('mood-map')"
                                      ".getBoundingClientRect().toJSON()")
            await page.mouse.click(box["x"] + 0.2 * box["width"], box["y"] + 0.8 * box["height"])
            await asyncio.sleep(0.5)
            await page.screenshot(path=str(DOCS / "web-mood-ja.png"))
        finally:
            await asyncio.gather(*(s.close() for s in senders))


def report() -> None:
    from emolink.mood.alerts import default_rule
    from emolink.mood.regions import Regions
    from emolink.record.mcapio import read_recording
    from emolink.record.report import report_data
    from emolink.record.reportplot import render
    from emolink.record.synth import MoodTurn, synth_recording
    from emolink.record.timeline import build_timeline

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "lesson.mcap"
        synth_recording(path, 30, 45 * 60, turn=MoodTurn(1260.0, 1800.0, 0.45), seed=3,
                        names=NAMES)
        tl = build_timeline(read_recording(path))
        rule = default_rule(Regions.builtin().labels)
        assert rule is not None
        render(report_data(tl, rules=(rule,)), DOCS / "report.png", "room 7b")


async def room_of_24() -> tuple[object, object]:
    """The points and stale marks of 24 wandering senders, as a Receiver holds them."""
    from emolink.receiver import Receiver

    hub = Hub(HubConfig(host="127.0.0.1", port=0))
    async with hub.running(), Receiver(hub.url, "c") as r:
        senders = [Sender(hub.url, "c", f"s{i}") for i in range(24)]
        for s in senders:
            s.start()
        await asyncio.gather(*(s.wait_connected() for s in senders))
        walks = [Wander(seed=40 + i) for i in range(24)]
        for step in range(50):
            for s, wk in zip(senders, walks, strict=True):
                s.set_point(*wk.at(step * 0.1 + 3.0))
            await asyncio.sleep(0.02)
        await asyncio.sleep(1.0)
        _, _, points, stale, _ = r.copy_state()
        await asyncio.gather(*(s.close() for s in senders))
    return points, stale


def desktop_overview() -> None:
    from emolink.face.capture import save_png
    from emolink.mood import AlertRule
    from emolink.receiver.moodpanel import overview_picture

    points, stale = asyncio.run(asyncio.wait_for(room_of_24(), 60))
    img, _ = overview_picture(points, stale, 460, 600,  # type: ignore[arg-type]
                              [AlertRule("sadness", 0.2, 0.0)])
    save_png(img, DOCS / "mood-overview.png")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", choices=("i18n",), default=None,
                    help="make only the pictures of the pages in other languages")
    args = ap.parse_args()
    t0 = time.monotonic()
    made = ["web-join-phone-ja", "web-map-ar", "web-mood-ja"]
    if args.only is None:
        asyncio.run(asyncio.wait_for(pages(), 180))
        report()
        desktop_overview()
        made = ["web-join-phone", "web-map", "web-grid", "web-mood", "report",
                "mood-overview", *made]
    asyncio.run(asyncio.wait_for(other_languages(), 180))
    for name in made:
        print(f"wrote docs/{name}.png")
    print(f"in {time.monotonic() - t0:.0f} s: look at each before committing it")
    return 0


if __name__ == "__main__":
    sys.exit(main())
