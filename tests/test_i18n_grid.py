"""The teacher's grid and its mood overview in Japanese and Arabic, in real headless Chromium
against a real hub: no English word outside names and keys, <html lang dir>, the overview's
words in the paper's words (悲しみ), the alert and "needs attention" in Japanese, axe clean."""

from __future__ import annotations

import asyncio

from benchmarks.browser import chromium
from emolink.sender import Sender

from .helpers import running_hub
from .test_i18n_web import english_left, html_lang
from .test_web_browser import js_until, open_page, run

VIEW = "window.emolinkView && "
KEYS = {"PageUp", "PageDown", "Home", "End"}        # the names of keys on a keyboard
POINTS = {"Aiko": (-0.8, -0.8), "山田 花子": (-0.7, -0.8), "سارا": (0.8, 0.8), "Ben": (0.9, 0.7)}


async def class_of_four(url: str) -> list[Sender]:
    senders = [Sender(url, "7b", n) for n in POINTS]
    for s in senders:
        s.start()
    await asyncio.gather(*(s.wait_connected() for s in senders))
    for s, p in zip(senders, POINTS.values(), strict=True):
        s.set_point(*p)
    return senders


def test_the_grid_and_the_overview_in_japanese() -> None:
    async def main() -> None:
        async with running_hub() as hub, chromium(locale="ja-JP") as ctx:
            senders = await class_of_four(hub.url)
            try:
                page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/view?room=7b&mood=1"
                                       "&alert=sadness:0.4:1", 1280, 720)
                await js_until(page, VIEW + "window.emolinkView.faces === 4", what="faces")
                await js_until(page, "document.getElementById('mood-status').textContent"
                               ".startsWith('アラート 悲しみ 50%')", what="the alert")
                assert await html_lang(page) == ("ja", "ltr")
                attention = await page.text_content("#mood-attention") or ""
                want = "要注意: 悲しみ: \u2068Aiko\u2069、\u2068山田 花子\u2069"
                assert attention == want, attention
                title = await page.text_content("#mood-title") or ""
                assert title.startswith("気持ち  |  活動中4人、反応なし0人  |  "), title
                status = await page.text_content("#status") or ""
                assert "接続済み" in status and "4人" in status, status
                assert "アラート 悲しみ 50%" in status, status
                await js_until(page, "document.getElementById('summary').textContent"
                               ".includes('悲しみ 2人')", what="the summary")
                names = set(POINTS) | {"Aiko", "Ben", "b"}
                assert await english_left(page, KEYS | names) == []
                await page.keyboard.press("l")                  # the list, in Japanese too
                await js_until(page, "document.querySelectorAll('#list-body tr').length === 4",
                               what="the list")
                assert await english_left(page, KEYS | names) == []
                assert page.emolink_errors == []
            finally:
                await asyncio.gather(*(s.close() for s in senders))
    run(main())


def test_the_arabic_grid_is_right_to_left_and_axe_finds_nothing() -> None:
    from .test_web_class import AXE, AXE_RUN

    async def main() -> None:
        async with running_hub() as hub, chromium(bypass_csp=True) as ctx:
            senders = await class_of_four(hub.url)
            try:
                for lang in ("ar", "ja"):
                    page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/view?room=7b"
                                           f"&mood=1&lang={lang}", 1280, 720)
                    await js_until(page, VIEW + "window.emolinkView.mood.draws >= 1",
                                   what="the overview")
                    assert await html_lang(page) == (lang, "rtl" if lang == "ar" else "ltr")
                    if lang == "ar":
                        box = await page.evaluate("""(() => {
                          const r = (id) => document.getElementById(id).getBoundingClientRect();
                          return { mood: r('mood').left, stage: r('stage').left,
                                   tools: r('lang').left };
                        })()""")
                        assert box["mood"] < box["stage"], box     # the panel on the left
                        assert box["tools"] < 640, box
                        title = await page.text_content("#mood-title") or ""
                        assert title.startswith("المزاج  |  "), title
                    await page.add_script_tag(path=str(AXE))
                    assert await page.evaluate(AXE_RUN) == [], lang
                    await page.close()
            finally:
                await asyncio.gather(*(s.close() for s in senders))
    run(main())
