"""The hub's own pages' client (client.js) in real headless Chromium against a real hub: the
same private link opened in two tabs (issue #20, bug 1)."""

from __future__ import annotations

import asyncio
from urllib.parse import urlencode

from benchmarks.browser import chromium
from emolink.hub.auth import mint_token
from emolink.receiver import Receiver

from .helpers import running_hub, until
from .test_web_browser import SECRET, js_until, open_page, run


def test_the_same_link_in_two_tabs_stops_the_first_instead_of_fighting() -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub, chromium() as ctx:
            host = mint_token(SECRET, "two", "teacher", "host")
            async with Receiver(hub.url, "two", token=host) as rx:
                await rx.wait_connected()
                token = mint_token(SECRET, "two", "Aiko", "sender")
                link = f"http://127.0.0.1:{hub.port}/?{urlencode({'token': token})}"
                tab1 = await open_page(ctx, link)
                await js_until(tab1, "window.emolinkMap.state === 'joined'", what="tab 1")
                await until(lambda: rx.table.names == ["Aiko"], what="Aiko joins")
                first = int(rx.table.ids[0])
                tab2 = await open_page(ctx, link)
                await js_until(tab2, "window.emolinkMap.state === 'joined'", what="tab 2")
                await js_until(tab1, "window.emolinkMap.state === 'refused'", what="tab 1 stops")
                connects = await tab1.evaluate("window.emolinkMap.connects")
                await asyncio.sleep(3.0)        # the old page came back in 0.25 s, forever
                assert await tab1.evaluate("window.emolinkMap.connects") == connects
                assert await tab1.evaluate("window.emolinkMap.state") == "refused"
                assert await tab2.evaluate("window.emolinkMap.state") == "joined"
                assert await tab2.evaluate("window.emolinkMap.connects") == 1
                banner = await tab1.text_content("#banner")
                assert "open in another tab" in banner, banner
                assert rx.table.names == ["Aiko"] and int(rx.table.ids[0]) == first + 1
                assert tab1.emolink_errors == [] and tab2.emolink_errors == []
    run(main())
