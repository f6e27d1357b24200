"""The student's map page once the student has left (state closed): what is still on the page
stays readable (axe-core finds nothing). The face buttons and the map are dimmed as inactive
there, but the dimming took the 'Pick a face' legend below 4.5:1 with them."""

from __future__ import annotations

from benchmarks.browser import chromium

from .helpers import running_hub
from .test_web_browser import js_until, open_page, run
from .test_web_study import axe


def test_a_left_map_page_is_still_readable() -> None:
    async def main() -> None:
        # The hub's CSP allows scripts from itself only; axe is injected by the test.
        async with running_hub() as hub, chromium(bypass_csp=True) as ctx:
            page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/?room=r&name=Aiko")
            await js_until(page, "window.emolinkMap.state === 'joined'", what="joined")
            await axe(page, "joined")
            await page.click("#leave")
            await js_until(page, "window.emolinkMap.state === 'closed'", what="left")
            await page.wait_for_timeout(300)
            await axe(page, "left")
    run(main())
