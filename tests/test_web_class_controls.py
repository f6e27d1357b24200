"""The teacher acts from the grid, and the class's pages say what the hub says (issue 32: item 9,
a kick from the grid and a way back in; item 10, the class is recorded and by whom; item 1, a
link about to expire). Debian's Chromium against a real private hub: the teacher's grid with a
host link, a student's map page, the real ``Recorder``."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

from benchmarks.browser import chromium
from emolink.hub.auth import mint_token
from emolink.record.recorder import Recorder

from .helpers import running_hub
from .test_web_browser import SECRET, js_until, open_page, run


def _token(name: str, role: str, ttl: float = 3600) -> str:
    return mint_token(SECRET, "c", name, role, ttl=ttl)


async def text(page: Any, sel: str) -> str:
    return str(await page.evaluate(
        "(s) => { const e = document.querySelector(s); return e && !e.hidden ? e.textContent"
        " : ''; }", sel))


async def click_first_face(grid: Any) -> None:
    """A click on the one face of the grid (a room of one: it sits in the middle)."""
    box = await grid.evaluate("(() => { const r = document.getElementById('labels')"
                              ".getBoundingClientRect(); "
                              "return [r.x, r.y, r.width, r.height]; })()")
    await grid.mouse.click(box[0] + box[2] / 2, box[1] + box[3] / 2)


def test_the_teacher_removes_a_student_from_the_grid_and_lets_them_back_in(
        tmp_path: Path) -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub, chromium() as ctx:
            base = f"http://127.0.0.1:{hub.port}"
            student_url = f"{base}/?token={_token('Aiko', 'sender')}"
            student = await open_page(ctx, student_url)
            grid_url = f"{base}/view?token={_token('T', 'host')}"
            grid = await open_page(ctx, grid_url)
            await js_until(grid, "window.emolinkView.faces === 1", what="the student's face")
            await js_until(student, "window.emolinkMap.state === 'joined'", what="joined")
            # A viewer's grid has no menu: only a host's click opens one.
            await click_first_face(grid)
            await js_until(grid, "!document.getElementById('face-menu').hidden",
                           what="the face's menu")
            assert "Aiko" in await text(grid, "#face-menu")
            await grid.screenshot(path=str(tmp_path / "menu.png"))
            asked: list[str] = []

            async def accept(d: Any) -> None:
                asked.append(d.message)
                await d.accept()
            grid.on("dialog", lambda d: asyncio.ensure_future(accept(d)))
            await grid.click("#face-remove")
            await js_until(student, "window.emolinkMap.state === 'closed'", what="it stops")
            assert asked and "Aiko" in asked[0] and "let them back in" in asked[0], asked
            banner = await text(student, "#banner")
            assert "Your teacher removed you" in banner and "let you back in" in banner, banner
            await js_until(grid, "!document.getElementById('removed').hidden", what="the list")
            assert "Aiko" in await text(grid, "#removed")
            await student.screenshot(path=str(tmp_path / "removed.png"))
            # A reload of the student's page does not undo it.
            await student.reload()
            await js_until(student, "['refused', 'closed'].includes(window.emolinkMap.state)",
                           what="the reloaded page is refused")
            assert "Your teacher removed you" in await text(student, "#banner")
            # A reloaded grid still lists the removed (the hub tells every host's connection).
            await grid.reload()
            await js_until(grid, "!document.getElementById('removed').hidden",
                           what="the list after a reload")
            await grid.screenshot(path=str(tmp_path / "removed-list.png"))
            await grid.click("#removed button")
            await js_until(grid, "document.getElementById('removed').hidden", what="let back in")
            await student.goto(student_url)
            await js_until(student, "window.emolinkMap.state === 'joined'", what="back in")
            await js_until(grid, "window.emolinkView.faces === 1", what="the face again")
            for page in (student, grid):
                assert not page.emolink_errors, page.emolink_errors
    run(main())


def test_a_viewers_grid_offers_no_remove() -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub, chromium() as ctx:
            base = f"http://127.0.0.1:{hub.port}"
            student = await open_page(ctx, f"{base}/?token={_token('Aiko', 'sender')}")
            grid = await open_page(ctx, f"{base}/view?token={_token('V', 'viewer')}")
            await js_until(grid, "window.emolinkView.faces === 1", what="the student's face")
            await click_first_face(grid)
            await asyncio.sleep(0.3)
            assert await grid.evaluate("document.getElementById('face-menu').hidden")
            assert await student.evaluate("window.emolinkMap.state") == "joined"
    run(main())


def test_the_map_and_the_grid_say_who_records_the_class_and_when_a_link_expires(
        tmp_path: Path) -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub, chromium() as ctx:
            base = f"http://127.0.0.1:{hub.port}"
            student = await open_page(ctx, f"{base}/?token={_token('Aiko', 'sender', 200)}",
                                      375, 667)
            grid = await open_page(ctx, f"{base}/view?token={_token('T', 'host')}")
            await js_until(student, "window.emolinkMap.state === 'joined'", what="joined")
            # A link with less than 5 minutes left is warned at once, in words.
            await js_until(student, "!document.getElementById('expiring').hidden",
                           what="the expiry warning")
            assert "expires in 4 minutes" in await text(student, "#expiring")
            assert "ask your teacher" in await text(student, "#expiring")
            assert await text(student, "#recorded") == ""
            rec = Recorder(hub.url, "c", tmp_path / "c.mcap", name="Ms Sato",
                           token=_token("Ms Sato", "viewer"))
            rec.start()
            try:
                await rec.wait_connected(5)
                for page in (student, grid):
                    await js_until(page, "!document.getElementById('recorded').hidden",
                                   what="the recorded line")
                    assert await text(page, "#recorded") == "This class is recorded by Ms Sato."
                await student.screenshot(path=str(tmp_path / "recorded-phone.png"))
                # A student who joins while it records is told too.
                ben = await open_page(ctx, f"{base}/?token={_token('Ben', 'sender')}")
                await js_until(ben, "!document.getElementById('recorded').hidden",
                               what="the newcomer's recorded line")
            finally:
                await rec.close()
            for page in (student, grid, ben):
                await js_until(page, "document.getElementById('recorded').hidden",
                               what="no longer recorded")
    run(main())


def test_the_list_view_removes_by_keyboard_too() -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub, chromium() as ctx:
            base = f"http://127.0.0.1:{hub.port}"
            student = await open_page(ctx, f"{base}/?token={_token('Aiko', 'sender')}")
            grid = await open_page(ctx, f"{base}/view?list=1&token={_token('T', 'host')}")
            await js_until(grid, "document.querySelector('#list-body .list-remove') !== null",
                           what="the list's remove button")
            grid.on("dialog", lambda d: asyncio.ensure_future(d.accept()))
            await grid.focus("#list-body .list-remove")
            await grid.keyboard.press("Enter")
            await js_until(student, "window.emolinkMap.state === 'closed'", what="it stops")
            assert "Your teacher removed you" in await text(student, "#banner")
    run(main())


def test_axe_finds_nothing_on_a_hosts_grid_with_its_controls_shown(tmp_path: Path) -> None:
    from .test_web_class import AXE, AXE_RUN

    async def main() -> None:
        async with running_hub(secret=SECRET) as hub, chromium(bypass_csp=True) as ctx:
            base = f"http://127.0.0.1:{hub.port}"
            aiko = await open_page(ctx, f"{base}/?token={_token('Aiko', 'sender', 200)}")
            await open_page(ctx, f"{base}/?token={_token('Ben', 'sender')}")
            grid = await open_page(ctx, f"{base}/view?list=1&token={_token('T', 'host', 200)}")
            await js_until(grid, "document.querySelectorAll('#list-body .list-remove')"
                           ".length === 2", what="two rows with their buttons")
            await js_until(aiko, "!document.getElementById('expiring').hidden", what="expiry")
            await aiko.add_script_tag(path=str(AXE))        # the student's page, warned
            assert await aiko.evaluate(AXE_RUN) == []
            grid.on("dialog", lambda d: asyncio.ensure_future(d.accept()))
            await grid.click("#list-body .list-remove")       # a removed name, listed
            await js_until(grid, "!document.getElementById('removed').hidden", what="the list")
            await js_until(grid, "!document.getElementById('expiring').hidden", what="expiry")
            await grid.screenshot(path=str(tmp_path / "host-grid.png"))
            await grid.add_script_tag(path=str(AXE))
            assert await grid.evaluate(AXE_RUN) == []
    run(main())
