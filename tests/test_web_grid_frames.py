"""What a moving grid costs the page's main thread per frame (issue 30: the teacher's page of a
large room on a weak laptop): while faces glide, the worker draws them (OffscreenCanvas) and the
main thread neither redraws the names nor asks for display frames of its own (each costs a slow
CPU the page's whole lifecycle: style, layout, paint, commit). Chromium against a real hub with
raw senders whose points change ten times a second; the page's canvas calls are counted by a
script injected before the page's own."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.browser import chromium
from benchmarks.rawclient import open_peers, point_frame
from emolink.protocol import ROLE_SEND

from .helpers import running_hub
from .test_web_browser import js_until, run

N = 30
ROOM = "frames"
# Counts the names' fillText calls and the page's requestAnimationFrame calls.
COUNT = """
window.__names = 0; window.__rafs = 0;
const fill = CanvasRenderingContext2D.prototype.fillText;
CanvasRenderingContext2D.prototype.fillText = function (...args) {
  if (this.canvas && this.canvas.id === "labels") window.__names += 1;
  return fill.apply(this, args);
};
const raf = window.requestAnimationFrame.bind(window);
window.requestAnimationFrame = (cb) => { window.__rafs += 1; return raf(cb); };
"""


async def moving_grid(ctx: Any, port: int, seconds: float = 2.0) -> dict[str, Any]:
    """Open the grid of the moving room; the counts over ``seconds`` once it shows every face."""
    page = await ctx.new_page()
    await page.add_init_script(COUNT)
    await page.set_viewport_size({"width": 1280, "height": 720})
    await page.goto(f"http://127.0.0.1:{port}/view?room={ROOM}")
    await js_until(page, f"window.emolinkView.faces === {N}", timeout=20, what="every face")
    await asyncio.sleep(0.5)
    counts = "({ names: window.__names, rafs: window.__rafs, drawn: window.emolinkView.drawn, " \
             "offscreen: window.emolinkView.offscreen, labels: window.emolinkView.labels })"
    a = await page.evaluate(counts)
    await asyncio.sleep(seconds)
    b = await page.evaluate(counts)
    for _ in range(40):            # a loaded machine draws fewer a second: measure on to 10 draws
        if b["drawn"] - a["drawn"] >= 10:
            break
        await asyncio.sleep(0.2)
        b = await page.evaluate(counts)
    await page.close()
    return {"names": b["names"] - a["names"], "rafs": b["rafs"] - a["rafs"],
            "drawn": b["drawn"] - a["drawn"], "offscreen": b["offscreen"], "labels": b["labels"]}


async def measured(old_view: str | None = None) -> dict[str, Any]:
    async with running_hub() as hub, chromium() as ctx:
        if old_view is not None:        # (how the test was seen failing before the change)
            await ctx.route("**/view.js", lambda route: route.fulfill(
                body=old_view, content_type="text/javascript"))
        peers = await open_peers("127.0.0.1", hub.port, N, ROOM, ROLE_SEND, None)
        rng = np.random.default_rng(5)
        q = rng.integers(40, 215, (N, 2))

        async def move() -> None:
            while True:                 # every face moves a little, ten times a second
                q[:] = np.clip(q + rng.integers(-6, 7, q.shape), 0, 254)
                for p, point in zip(peers, q.astype(np.uint8), strict=True):
                    p.send(point_frame(bytes(point)))
                await asyncio.sleep(0.1)
        task = asyncio.get_running_loop().create_task(move())
        try:
            return await moving_grid(ctx, hub.port)
        finally:
            task.cancel()
            for p in peers:
                if p.transport is not None:
                    p.transport.close()


def check(got: dict[str, Any]) -> None:
    assert got["offscreen"], "the faces are drawn in a worker here"
    assert len(got["labels"]) == N and got["drawn"] >= 10, got     # the faces glide
    # Before: every frame cleared the names' canvas and wrote all 30 again (30 x frames),
    # and asked for a display frame (one a draw).
    assert got["names"] <= N, got
    assert got["rafs"] <= 2, got


def test_moving_faces_neither_redraw_the_names_nor_ask_for_display_frames() -> None:
    got: dict[str, Any] = {}

    async def main() -> None:
        got.update(await measured())
    run(main(), timeout=60)
    check(got)


if __name__ == "__main__":      # python -m tests.test_web_grid_frames OLD_VIEW_JS: the old file
    import sys

    old = measured(Path(sys.argv[1]).read_text()) if len(sys.argv) > 1 else measured()
    print(asyncio.run(old))


HIDE = """(hidden) => {
  Object.defineProperty(document, "hidden", { configurable: true, get: () => hidden });
  Object.defineProperty(document, "visibilityState", { configurable: true,
    get: () => (hidden ? "hidden" : "visible") });
  document.dispatchEvent(new Event("visibilitychange"));
}"""


def test_a_hidden_tab_draws_nothing_and_draws_again_when_shown() -> None:
    """The draws as tasks of their own went on in a hidden tab (a display frame would not have
    come), spending a laptop's battery on faces nobody sees."""
    got: list[int] = []

    async def main() -> None:
        async with running_hub() as hub, chromium() as ctx:
            peers = await open_peers("127.0.0.1", hub.port, 4, ROOM, ROLE_SEND, None)
            page = await ctx.new_page()
            await page.goto(f"http://127.0.0.1:{hub.port}/view?room={ROOM}")
            await js_until(page, "window.emolinkView.faces === 4", timeout=20, what="faces")
            rng = np.random.default_rng(7)

            async def moving(seconds: float, enough: int = 0) -> int:
                """Draws while the faces move for ``seconds`` (longer, up to 8 s, until
                ``enough``: a loaded machine draws fewer a second)."""
                before = await page.evaluate("window.emolinkView.drawn")
                t0 = asyncio.get_running_loop().time()
                while True:
                    for p in peers:
                        p.send(point_frame(bytes(rng.integers(0, 255, 2, dtype=np.uint8))))
                    await asyncio.sleep(0.1)
                    n = int(await page.evaluate("window.emolinkView.drawn")) - before
                    t = asyncio.get_running_loop().time() - t0
                    if t >= seconds and (n >= enough or t >= 8.0):
                        return n
            got.append(await moving(1.0, 5))
            await page.evaluate(HIDE, True)
            await asyncio.sleep(0.3)                 # a draw under way ends
            got.append(await moving(1.5))
            await page.evaluate(HIDE, False)
            got.append(await moving(1.0, 5))
            for p in peers:
                if p.transport is not None:
                    p.transport.close()
    run(main(), timeout=60)
    shown, hidden, again = got
    assert shown >= 5 and again >= 5 and hidden == 0, got
