"""A lecture in the browser (issue 30, items 2 and 3): the grid and the overview of a room past
the hub's full-view limit (Chromium against a real hub with 1,200 cheap senders, benchmarks/
rawclient.py). The page gets only its window's participants (every FRAME it received, read back
from the websocket and parsed here), pages with the keys and the buttons (the faces and the
live text change), its overview shows the hub's summary counts (checked against the points the
senders sent), and a click on a region lists that region's members a page at a time."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator
from typing import Any

import numpy as np

from benchmarks.browser import chromium
from benchmarks.rawclient import RawPeer, open_peers, point_frame
from emolink.mood.regions import Regions
from emolink.protocol import ROLE_SEND, Frame, Summary, Welcome, dequantise, parse_hub

from .helpers import running_hub
from .test_web_browser import js_until, run
from .test_web_class import AXE, AXE_RUN

N = 1200                     # past the hub's full-view limit (1000)
ROOM = "lecture"


def spots(n: int = N) -> np.ndarray:
    """Each sender's quantised point (seeded): names p00000.. in seat order."""
    return np.random.default_rng(30).integers(0, 255, (n, 2)).astype(np.uint8)


@contextlib.asynccontextmanager
async def lecture(hub: Any, moving: bool) -> AsyncIterator[list[RawPeer]]:
    """N senders at their spots, each sending its point again every 4 s as a Sender does (none
    goes quiet); ``moving``: 60 of them move every 0.1 s (so points flow)."""
    peers = await open_peers("127.0.0.1", hub.port, N, ROOM, ROLE_SEND, None)
    q = spots()
    rng = np.random.default_rng(1)

    async def send() -> None:
        at = 0.0
        while True:
            if at <= 0:
                for p, point in zip(peers, q, strict=True):
                    p.send(point_frame(bytes(point)))
                at = 4.0
            await asyncio.sleep(0.1)
            at -= 0.1
            if moving:
                for i in rng.choice(N, 60, replace=False):
                    q[i] = rng.integers(0, 255, 2)
                    peers[i].send(point_frame(bytes(q[i])))
    task = asyncio.get_running_loop().create_task(send())
    await asyncio.sleep(0)
    try:
        yield peers
    finally:
        task.cancel()
        for p in peers:
            if p.transport is not None:
                p.transport.close()


def received(page: Any) -> list[Any]:
    """The hub's messages to ``page``, parsed (filled as they arrive)."""
    got: list[Any] = []

    def on_ws(ws: Any) -> None:
        ws.on("framereceived", lambda payload: got.append(
            parse_hub(payload, 2) if isinstance(payload, bytes) else None))
    page.on("websocket", on_ws)
    return got


async def open_tracked(ctx: Any, url: str) -> tuple[Any, list[Any]]:
    page = await ctx.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.emolink_errors = errors
    got = received(page)
    await page.set_viewport_size({"width": 1280, "height": 720})
    await page.goto(url)
    return page, got


def test_the_grid_of_a_lecture_gets_its_window_only_and_pages() -> None:
    async def main() -> None:
        async with running_hub() as hub, lecture(hub, moving=True), chromium() as ctx:
            page, got = await open_tracked(ctx, f"http://127.0.0.1:{hub.port}/view?room={ROOM}")
            paging = await js_until(page, "(() => { const p = window.emolinkView.paging; "
                                    "return p.paged && p.total === 1200 && p.held.offset === 0 "
                                    "&& window.emolinkView.faces === p.size && p; })()",
                                    timeout=30, what="the first page")
            size = paging["size"]
            assert 50 <= size <= 400, paging            # faces of 28 px at 1280x720
            labels = await page.evaluate("window.emolinkView.names")
            assert labels[:3] == ["p00000", "p00001", "p00002"] and len(labels) == size
            text = await page.text_content("#status")
            assert f"1,200 participants, 0 quiet  |  faces 1 to {size} of 1,200" in text, text
            await asyncio.sleep(1.0)                    # points flow for a second

            await page.keyboard.press("PageDown")
            await js_until(page, f"window.emolinkView.names[0] === 'p{size:05d}'",
                           what="the second page")
            live = await page.text_content("#page-announce")
            assert live == f"faces {size + 1} to {2 * size} of 1,200", live
            await page.keyboard.press("End")
            await js_until(page, "window.emolinkView.names.at(-1) === 'p01199' && "
                           "window.emolinkView.paging.held.offset > 0", timeout=10,
                           what="the last page, subscribed")
            await asyncio.sleep(1.0)
            await page.click("#page-prev")              # the button, as PageUp
            await js_until(page, f"window.emolinkView.paging.offset === {N - 2 * size}",
                           what="a page back")
            # A lost connection: the page comes back on the same page and subscribes again.
            room = hub.rooms[ROOM]
            (conn,) = room.viewers
            sent = await page.evaluate("window.emolinkView.hub.subscribes")
            transport = hub.connections[conn].transport
            assert transport is not None
            transport.abort()
            await js_until(page, "window.emolinkView.state === 'joined' && "
                           f"window.emolinkView.hub.subscribes > {sent} && "
                           f"window.emolinkView.names[0] === 'p{N - 2 * size:05d}' && "
                           f"window.emolinkView.paging.held.offset === {N - 3 * size}",
                           timeout=20, what="the same page after a reconnect")
            assert conn not in room.viewers and len(room.subs.of) == 1
            await page.keyboard.press("Home")
            await js_until(page, "window.emolinkView.names[0] === 'p00000' && "
                           "window.emolinkView.paging.held.offset === 0", what="the first page")
            await asyncio.sleep(0.5)

            # What the page received: past the limit, the join's snapshot is empty, and every
            # participant it was told of is a seat of a window it asked for (at most a page
            # either side of the page shown: never the whole room).
            frames = [m for m in got if isinstance(m, Frame)]
            joined = {name for f in frames for _, name in f.joins}
            seats = {int(name[1:]) for name in joined}
            assert 0 in seats and N - 1 in seats
            windows = await page.evaluate("window.emolinkView.hub.subscribes")
            assert 3 <= windows <= 12, windows
            assert len(joined) < N and len(joined) <= 3 * size + 2 * size + 3 * size, len(joined)
            assert not any(size * 3 < s < N - 3 * size for s in seats), sorted(seats)
            # Points: only of participants the page was told of, from each connection's first
            # subscribed FULL frame on. (A viewer joining past the limit gets none before it:
            # test_viewer_lecture's test of the first tick.)
            after, fulls = [], 0
            for m in got:
                if isinstance(m, Welcome):
                    fulls = 0
                elif isinstance(m, Frame):
                    fulls += m.full
                    if fulls >= 2:                      # the join's snapshot, then the window
                        after.append(m)
            records = sum(len(f.points) // 4 for f in after)
            ids = {int.from_bytes(f.points[i:i + 2], "big") for f in after
                   for i in range(0, len(f.points), 4)}
            told = {pid for f in frames for pid, _ in f.joins}
            assert records > 100 and ids <= told, (records, len(ids - told))
            assert any(isinstance(m, Summary) and m.participants == N for m in got)
            assert page.emolink_errors == []
    run(main(), 150)


def test_the_overview_of_a_lecture_draws_the_summary_and_lists_a_regions_members() -> None:
    regions = Regions.builtin("paper")
    q = spots()
    region_of = regions.classify(dequantise(q))
    names = [f"p{i:05d}" for i in range(N)]

    async def main() -> None:
        async with running_hub() as hub, lecture(hub, moving=False), \
                chromium(bypass_csp=True) as ctx:      # axe is injected by the test
            page, got = await open_tracked(
                ctx, f"http://127.0.0.1:{hub.port}/view?room={ROOM}&mood=1")
            await js_until(page, "(() => { const s = window.emolinkView.mood.summary; "
                           "return s && s.hub && s.n === 1200 && s.nActive === 1200; })()",
                           timeout=30, what="the hub's summary in the overview")
            await asyncio.sleep(1.2)                    # the last points counted
            counts = await page.evaluate("window.emolinkView.mood.summary.counts")
            labels = await page.evaluate("window.emolinkView.mood.summary.labels")
            want = [int((region_of == regions.index(lb)).sum()) for lb in labels]
            assert counts == want, (counts, want)
            title = await page.text_content("#mood-title")
            assert title.startswith("mood  |  1,200 active, 0 stale  |  "), title   # CLDR
            await js_until(page, "window.emolinkView.moodPanel.meanAt", what="the mean drawn")

            sad = regions.index("sadness")
            members = [n for n, r in zip(names, region_of, strict=True) if r == sad]
            box = await page.evaluate("document.getElementById('mood-map')"
                                      ".getBoundingClientRect().toJSON()")
            side = min(box["width"], box["height"])
            await page.mouse.click(box["x"] + 0.2 * side, box["y"] + 0.8 * side)   # (-0.6, -0.6)
            await js_until(page, "document.getElementById('mood-region').textContent"
                           ".includes(' to 50 of ')", what="the first page of members")
            text = await page.text_content("#mood-region")
            assert text.startswith("sadness: ") and \
                text.endswith(f"(1 to 50 of {len(members):,})"), text
            listed = text[len("sadness: "):text.rindex(" (")].split(", ")
            assert [n.strip("\u2068\u2069") for n in listed] == members[:50]
            await page.click("#members-next")
            await js_until(page, "document.getElementById('mood-region').textContent"
                           ".includes('(51 to 100 of ')", what="the next page of members")
            text = await page.text_content("#mood-region")
            assert members[50] in text and members[49] not in text
            assert await page.is_disabled("#members-prev") is False
            await page.add_script_tag(path=str(AXE))        # the paged grid and overview
            assert await page.evaluate(AXE_RUN) == []

            frames = [m for m in got if isinstance(m, Frame)]
            joined = {name for f in frames for _, name in f.joins}
            assert len(joined) < N, len(joined)       # the grid's window, not the room
            assert page.emolink_errors == []
    run(main(), 150)


def test_the_grid_component_of_the_embed_page_pages_a_lecture() -> None:
    grid = "document.querySelector('emolink-grid')"

    async def main() -> None:
        async with running_hub() as hub, lecture(hub, moving=True), chromium() as ctx:
            page, got = await open_tracked(ctx, f"http://127.0.0.1:{hub.port}/embed/grid"
                                           f"?room={ROOM}")
            paging = await js_until(page, f"(() => {{ const g = {grid}; const p = g.paging; "
                                    "return p.paged && p.total === 1200 && p.held.offset === 0 "
                                    "&& g.shownNames.length === p.size && p; })()",
                                    timeout=30, what="the component's first page")
            size = paging["size"]
            assert await page.evaluate(f"{grid}.shownNames[0]") == "p00000"
            line = await page.evaluate(f"{grid}.shadowRoot.querySelector('.page').textContent")
            assert line == f"faces 1 to {size} of 1,200, 0 quiet", line
            label = await page.evaluate(f"{grid}.shadowRoot.querySelector('[role=img]')"
                                        ".getAttribute('aria-label')")
            assert label.startswith(f"faces 1 to {size} of 1,200: \u2068p00000\u2069, "), label
            await page.focus("emolink-grid")
            await page.keyboard.press("PageDown")
            await js_until(page, f"{grid}.shownNames[0] === 'p{size:05d}'", what="page two")
            live = await page.evaluate(f"{grid}.shadowRoot.querySelector('[aria-live]')"
                                       ".textContent")
            assert live == f"faces {size + 1} to {2 * size} of 1,200", live
            await page.keyboard.press("End")
            await js_until(page, f"{grid}.shownNames.at(-1) === 'p01199' && "
                           f"{grid}.paging.held.offset > 0", what="the last page, subscribed")
            frames = [m for m in got if isinstance(m, Frame)]
            joined = {name for f in frames for _, name in f.joins}
            assert len(joined) <= 6 * size < N, len(joined)
            assert page.emolink_errors == []
    run(main(), 150)


def test_the_pages_seat_order_is_the_hubs() -> None:
    """pager.js sorts a window's rows as the hub seats them (case fold, name, id, by code
    point): names that fold, a final sigma, astral and private-use characters, equal names."""
    import json
    import shutil
    import subprocess
    from pathlib import Path

    from emolink.hub.subscriptions import seat_key

    node = shutil.which("node")
    assert node is not None, "node is needed (scripts/test installs it)"
    names = ["Straße", "STRASSE", "strasse", "ﬁne", "Fine", "ΟΔΟΣ", "οδοσ", "οδοσα", "ΟΔΟΣ~",
             "οδοσa", "İz", "iz", "Zoë", "zoe", "😀 Ali", "\ue000 Ali", "ali", "Ali", "Ali", "ÄB",
             "ab", "a b", "ǅemal", "Dzemal", "ﬀ", "ff", "Ω", "ω", "Ꭰ", "ꭰ"]
    ids = list(range(len(names), 0, -1))
    want = [pid for name, pid in sorted(zip(names, ids, strict=True),
                                        key=lambda t: seat_key(t[0], t[1]))]
    static = Path(__file__).resolve().parent.parent / "emolink" / "web" / "static"
    script = (f"import {{ seatCompare }} from {json.dumps((static / 'pager.js').as_uri())};"
              f"const rows = {json.dumps([[i, n] for i, n in zip(ids, names, strict=True)])};"
              "rows.sort(seatCompare); console.log(JSON.stringify(rows.map((r) => r[0])));")
    out = subprocess.run([node, "--input-type=module", "-e", script], capture_output=True,
                         text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    assert got == want, [names[len(names) - i] for i in got]
