"""A student's phone, 375x667 (issue 32, item 12), in Chromium: the face buttons on the first
screen of the map, a Join button that is not a danger's red, and a class link's join page that
does not send students to a grid a private hub refuses them."""

from __future__ import annotations

import re

from benchmarks.browser import chromium
from emolink.hub.auth import mint_class_token

from .helpers import running_hub
from .test_web_browser import SECRET, js_until, open_page, run

W, H = 375, 667


def test_the_face_buttons_are_on_the_first_screen_of_a_phone() -> None:
    async def main() -> None:
        async with running_hub() as hub, chromium() as ctx:
            page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/?room=7b&name=Aiko", W, H)
            await js_until(page, "window.emolinkMap.state === 'joined'", what="joined")
            await js_until(page, "document.querySelectorAll('#faces label').length === 5",
                           what="the buttons")
            boxes = await page.evaluate("""[...document.querySelectorAll('#faces label')]
                .map((l) => l.getBoundingClientRect().toJSON())""")
            assert await page.evaluate("window.scrollY") == 0
            for b in boxes:                                 # every button whole, unscrolled
                assert b["top"] >= 0 and b["bottom"] <= H and b["right"] <= W, b
                assert b["height"] >= 44                    # still a finger's target
            for sel in ("#map", "#showing"):
                r = await page.evaluate(f"document.querySelector('{sel}')"
                                        ".getBoundingClientRect().toJSON()")
                assert r["bottom"] <= H, (sel, r)
            # The preview is still there, after the buttons.
            preview = await page.evaluate("document.getElementById('preview')"
                                          ".getBoundingClientRect().toJSON()")
            assert preview["width"] >= 100 and preview["top"] >= max(b["bottom"] for b in boxes)
            assert page.emolink_errors == []
    run(main(), 60)


def test_join_is_not_red_and_a_class_link_does_not_offer_the_grid() -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub, chromium() as ctx:
            token = mint_class_token(SECRET, "7b", 30)
            page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/?room=7b&token={token}",
                                   W, H)
            await page.wait_for_selector("#join", state="visible")
            await js_until(page, "document.getElementById('room').readOnly", what="class link")
            colour = await page.evaluate("getComputedStyle(document.querySelector("
                                         "'#join button')).backgroundColor")
            r, g, b = (int(v) for v in re.findall(r"\d+", colour)[:3])
            assert b > r and not (r > 150 and g < 90), colour          # blue, not a red
            text = await page.evaluate("document.getElementById('join').innerText")
            assert "/view?room" not in text and "To watch" not in text, text
            assert "A teacher's link fills these in." in text
            # The open join page (no link) still says how to watch a room.
            plain = await open_page(ctx, f"http://127.0.0.1:{hub.port}/", W, H)
            await plain.wait_for_selector("#join", state="visible")
            assert "/view?room=CODE" in await plain.evaluate(
                "document.getElementById('join').innerText")
            assert page.emolink_errors == [] and plain.emolink_errors == []
    run(main(), 60)
