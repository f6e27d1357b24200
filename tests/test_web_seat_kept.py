"""A departed student keeps their seat on the grid, dimmed, for the resume grace, and a reload
brings back seat, place and point (issue 32, item 11; the browser's resume is issue 28's,
tests/test_web_resume.py). Debian's Chromium: three students' map pages and the teacher's grid
against a real private hub with a 4 s grace; a Python Receiver reads the points the hub holds."""

from __future__ import annotations

import asyncio
from typing import Any

from benchmarks.browser import chromium
from emolink.hub.auth import mint_token
from emolink.receiver import Receiver

from .helpers import running_hub, until
from .test_web_browser import SECRET, js_until, open_page, run

GRACE_S = 4.0
NEUTRAL_Q = bytes((127, 127))


def _token(name: str, role: str) -> str:
    return mint_token(SECRET, "c", name, role)


async def labels(grid: Any) -> list[str]:
    return list(await grid.evaluate("window.emolinkView.labels"))


def test_a_reload_keeps_seat_place_and_point_and_a_closed_tab_stays_dimmed_for_the_grace(
) -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET, resume_grace=GRACE_S) as hub, chromium() as ctx, \
                Receiver(hub.url, "c", token=_token("rx", "viewer")) as rx:
            await rx.wait_connected()
            base = f"http://127.0.0.1:{hub.port}"
            pages = {n: await open_page(ctx, f"{base}/?token={_token(n, 'sender')}")
                     for n in ("Aiko", "Ben", "Cai")}
            grid = await open_page(ctx, f"{base}/view?token={_token('T', 'host')}")
            await js_until(grid, "window.emolinkView.faces === 3", what="three faces")
            for page in pages.values():
                await js_until(page, "window.emolinkMap.state === 'joined'", what="joined")
            aiko = pages["Aiko"]
            pid = await aiko.evaluate("window.emolinkMap.participantId")
            await aiko.focus("#map")
            await aiko.keyboard.press("1")                  # the first teaching face
            await until(lambda: rx.table.point_of(pid) not in (None, NEUTRAL_Q),
                        what="Aiko's point")
            shown = await aiko.evaluate("window.emolinkMap.point")
            q = rx.table.point_of(pid)
            order = await labels(grid)
            assert sorted(order) == ["Aiko", "Ben", "Cai"], order
            # A reload: the same id, the same place on the grid, the point it showed.
            await aiko.reload()
            await js_until(aiko, "window.emolinkMap.state === 'joined'", what="joined again")
            assert await aiko.evaluate("window.emolinkMap.participantId") == pid
            back = await aiko.evaluate("window.emolinkMap.point")
            assert all(abs(a - b) < 0.01 for a, b in zip(back, shown, strict=True)), back
            assert "neutral" not in await aiko.evaluate(
                "document.getElementById('showing').textContent")
            await asyncio.sleep(1.5)            # its first points have reached everyone
            assert rx.table.point_of(pid) == q, "the reloaded page came back neutral"
            assert await labels(grid) == order, "the seat moved on the grid"
            assert await grid.evaluate("window.emolinkView.dimmed") == 0
            # A closed tab: its face stays, dimmed, in its place, for the grace; then it goes.
            await pages["Ben"].close()
            await js_until(grid, "window.emolinkView.dimmed === 1", what="Ben dimmed")
            assert await labels(grid) == order
            await asyncio.sleep(GRACE_S / 2)
            assert await grid.evaluate("window.emolinkView.faces") == 3
            await js_until(grid, "window.emolinkView.faces === 2", timeout=GRACE_S + 5,
                           what="Ben's seat goes after the grace")
            assert await labels(grid) == [n for n in order if n != "Ben"]
            assert await grid.evaluate("window.emolinkView.dimmed") == 0
            for page in (aiko, pages["Cai"], grid):
                assert not page.emolink_errors, page.emolink_errors
    run(main(), timeout=120)
