"""The web client in real headless Chromium (Debian's package, driven by playwright) against a
real hub on 127.0.0.1 with real Python senders and receivers."""

from __future__ import annotations

import asyncio
import os
import subprocess
import sys
import tempfile
from collections.abc import Awaitable, Callable
from io import BytesIO
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray
from PIL import Image

from benchmarks.browser import chromium
from emolink.hub import Hub, HubConfig
from emolink.hub.auth import mint_token
from emolink.model import EmotionModel
from emolink.protocol import quantise
from emolink.receiver import Receiver
from emolink.reconnect import RESTART_JITTER_S
from emolink.sender import Sender

from .helpers import running_hub, until

ROOT = Path(__file__).resolve().parent.parent
# Pictures go to a temporary folder: docs/ images are made on purpose by scripts/docs_shots.
DOCS = Path(tempfile.gettempdir()) / "emolink-test-shots"
SECRET = "a-test-secret-that-is-long-enough-0123456789"


def run(coro: Awaitable[None], timeout: float = 90) -> None:
    asyncio.run(asyncio.wait_for(coro, timeout))  # type: ignore[arg-type]


async def js_until(page: Any, expr: str, timeout: float = 10.0, what: str = "") -> Any:
    """Poll a JS expression every 50 ms until it is truthy; fail after ``timeout`` s."""
    for _ in range(int(timeout / 0.05)):
        value = await page.evaluate(expr)
        if value:
            return value
        await asyncio.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what or expr}")


async def open_page(ctx: Any, url: str, width: int = 900, height: int = 600) -> Any:
    page = await ctx.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.emolink_errors = errors
    await page.set_viewport_size({"width": width, "height": height})
    await page.goto(url)
    return page


async def screenshot(page: Any, path: Path | None = None) -> NDArray[np.uint8]:
    png = await page.screenshot(path=str(path) if path else None)
    return np.asarray(Image.open(BytesIO(png)).convert("RGB"))


def mouth_rows(img: NDArray[np.uint8]) -> tuple[float, float]:
    """Mean row of the (single) face's mouth at its centre column and at its two ends: the
    seed's red mouth (v1), or the v2 face's dark lip line and opening in the lower face."""
    rgb = img.astype(np.float32)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    skin = (r > 150) & (g > 0.65 * r) & (b < 0.6 * g)
    ys, xs = np.nonzero(skin)
    assert len(xs) > 500, "no face on screen"
    cx, cy = (xs.min() + xs.max()) / 2, (ys.min() + ys.max()) / 2
    rad = (xs.max() - xs.min()) / 2
    rows, cols = np.mgrid[0:img.shape[0], 0:img.shape[1]]
    lower = (np.hypot(cols - cx, rows - cy) < 0.85 * rad) & (rows > cy + 0.1 * rad)
    ink = (r < 140) & (r > 1.3 * g) & (g > 1.2 * b) & (r + g + b < 300)      # v2: dark brown
    mouth = ((r > 60) & (g < 0.35 * r) & (b < 0.45 * r) | ink) & lower
    mouth[:, : int(xs.min())] = False
    mouth[:, int(xs.max()):] = False
    my, mx = np.nonzero(mouth)
    assert len(mx) > 30, "no mouth found"
    centre = my[np.abs(mx - cx) < 4].mean()
    ends = my[(mx < mx.min() + 5) | (mx > mx.max() - 5)].mean()
    return float(centre), float(ends)


def test_js_model_equals_python_model_in_chromium() -> None:
    async def main() -> None:
        async with running_hub() as hub, chromium() as ctx:
            page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/view")
            g = np.linspace(-1.0, 1.0, 21)
            grid2 = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
            for name, pts in (("paper", grid2), ("paper-v2", grid2),
                              ("ekman3d", np.stack(np.meshgrid(g[::4], g[::4], g[::4]), -1)
                               .reshape(-1, 3))):
                model = EmotionModel.builtin(name)
                pts = np.vstack([pts, [[1.7] * model.dims, [-3.0] * model.dims]])  # clamped
                got = await page.evaluate(
                    """async ([hex, pts, d]) => {
                      const { EmotionModel } = await import('/app/model.js');
                      const bytes = Uint8Array.from(hex.match(/../g), (h) => parseInt(h, 16));
                      const m = new EmotionModel(bytes);
                      const f = Float32Array.from(pts.flat());
                      return { id: m.id, dims: m.dims, face: m.face,
                               out: Array.from(m.normalised(f, pts.length)),
                               rows: Array.from(m.physical(f, pts.length)) };
                    }""", [model.data.hex(), pts.tolist(), model.dims])
                assert got["id"] == model.id and got["dims"] == model.dims
                assert got["face"] == model.face
                want = model.normalised(pts.astype(np.float32))
                js = np.array(got["out"]).reshape(-1, model.outputs)
                assert js.shape == want.shape
                assert np.abs(js - want).max() < 1e-4, name
                assert (np.ptp(want, axis=0) > 0.05).sum() >= 5   # the grid really varies
                rows = model(pts.astype(np.float32))               # the face's rows, 6 or 12
                np.testing.assert_allclose(np.array(got["rows"]).reshape(rows.shape), rows,
                                           atol=1e-4)
            refused = await page.evaluate(
                """async (hex) => {
                  const { EmotionModel } = await import('/app/model.js');
                  const bytes = Uint8Array.from(hex.match(/../g), (h) => parseInt(h, 16));
                  try { new EmotionModel(bytes, '000000000000'); return 'accepted'; }
                  catch (e) { return e.constructor.name; }
                }""", EmotionModel.builtin().data.hex())
            assert refused == "WeightsError"           # an id that does not match is refused
            assert page.emolink_errors == []
    run(main())


def test_a_click_and_keys_on_the_web_map_reach_a_python_receiver() -> None:
    async def main() -> None:
        async with running_hub() as hub, Receiver(hub.url, "r") as rx, chromium() as ctx:
            await rx.wait_connected()
            page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/?room=r&name=Webby")
            await js_until(page, "window.emolinkMap.state === 'joined'", what="map joins")
            await js_until(page, "window.emolinkMap.modelId", what="preview model")
            await until(lambda: "Webby" in rx.table.names, what="web participant joins")
            pid = int(rx.table.ids[rx.table.names.index("Webby")])
            box = await page.evaluate("(() => { const r = document.getElementById('map')"
                                      ".getBoundingClientRect(); return [r.left, r.top, "
                                      "r.width, r.height]; })()")
            pad = await page.evaluate("window.emolinkMap.pad")     # canvas edge to map square
            left, top, w, h = box
            cx, cy = int(left + 0.8 * w), int(top + 0.3 * h)
            await page.mouse.click(cx, cy)
            want = quantise([(cx - left - pad) / (w - 2 * pad) * 2 - 1,
                             1 - (cy - top - pad) / (h - 2 * pad) * 2])
            await until(lambda: rx.table.point_of(pid) == want, what=f"click point {want!r}")
            assert want[0] > 200 and want[1] > 160          # right and up: a happy quarter
            await page.keyboard.press("4")                   # sadness (-1, -1)
            await until(lambda: rx.table.point_of(pid) == bytes([0, 0]), what="key 4")
            await page.keyboard.press("0")
            await until(lambda: rx.table.point_of(pid) == bytes([127, 127]), what="key 0")
            await page.keyboard.press("ArrowRight")
            await page.keyboard.press("ArrowUp")
            await until(lambda: rx.table.point_of(pid) == quantise([0.05, 0.05]), what="nudge")
            # A fast drag: at most 10 points a second, and the final point arrives.
            sent0 = await page.evaluate("window.emolinkMap.sent")
            points0 = await page.evaluate("window.emolinkMap.pointsSent || 0")
            t0 = asyncio.get_running_loop().time()
            await page.mouse.move(left + 5, top + 5)
            await page.mouse.down()
            for i in range(60):
                await page.mouse.move(left + 5 + i * (w - 10) / 59, top + h / 2 + (i % 7))
                await asyncio.sleep(0.01)
            await page.mouse.up()
            end = await page.evaluate("window.emolinkMap.point")
            await until(lambda: rx.table.point_of(pid) == quantise(end), what="final point")
            elapsed = asyncio.get_running_loop().time() - t0
            sent = await page.evaluate("window.emolinkMap.sent") - sent0
            points = await page.evaluate("window.emolinkMap.pointsSent") - points0
            assert sent >= 50 and points <= 10 * (elapsed + 0.3) + 1, (sent, points, elapsed)
            await page.keyboard.press("1")
            await until(lambda: rx.table.point_of(pid) == bytes([254, 254]), what="key 1")
            await asyncio.sleep(0.5)                          # the preview glides to happy
            DOCS.mkdir(parents=True, exist_ok=True)
            await page.screenshot(path=str(DOCS / "web-map.png"))
            status = await page.text_content("#status")
            assert "connected as Webby" in status and "1 watching" in status
            # Phone width: nothing wider than the screen, the map still a square.
            await page.set_viewport_size({"width": 360, "height": 740})
            await asyncio.sleep(0.2)
            scroll_w, map_w, map_h = await page.evaluate(
                "[document.documentElement.scrollWidth, "
                "document.getElementById('map').getBoundingClientRect().width, "
                "document.getElementById('map').getBoundingClientRect().height]")
            assert scroll_w <= 360 and 300 <= map_w <= 340 and abs(map_w - map_h) < 1
            assert page.emolink_errors == []
    run(main())


def test_a_python_senders_point_changes_the_face_on_the_web_grid() -> None:
    async def main() -> None:
        async with running_hub() as hub, Sender(hub.url, "r", "Aiko") as s, \
                chromium() as ctx:
            await s.wait_connected()
            s.set_point(1.0, 1.0)
            page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/view?room=r", 480, 400)
            await js_until(page, "window.emolinkView.faces === 1", what="one face drawn")
            assert await page.evaluate("window.emolinkView.renderer") == "webgl"
            assert await page.evaluate("window.emolinkView.offscreen")   # drawn in a worker
            await js_until(page, "window.emolinkView.drawn > 0", what="the worker's frame")
            await asyncio.sleep(0.6)                    # smoothing settles (tau 80 ms)
            centre, ends = mouth_rows(await screenshot(page))
            assert ends < centre - 5, (centre, ends)    # happy: corners up (rows grow down)
            s.set_point(-1.0, -1.0)
            await js_until(page, "window.emolinkView.hubFrames >= 3", what="the new point")
            await asyncio.sleep(0.8)
            centre, ends = mouth_rows(await screenshot(page))
            assert ends > centre + 5, (centre, ends)    # sadness: corners down
            # The canvas-2D fallback draws the same expression.
            page2 = await open_page(ctx, f"http://127.0.0.1:{hub.port}/view?room=r&render=2d",
                                    480, 400)
            await js_until(page2, "window.emolinkView.faces === 1", what="2d face")
            assert await page2.evaluate("window.emolinkView.renderer") == "2d"
            await asyncio.sleep(0.3)
            centre, ends = mouth_rows(await screenshot(page2))
            assert ends > centre + 5, (centre, ends)
            assert page.emolink_errors == [] and page2.emolink_errors == []
    run(main())


@pytest.mark.parametrize("worker", ["missing", "silent"])
def test_the_grid_draws_on_the_main_thread_when_its_worker_cannot(worker: str) -> None:
    """The faces' worker script does not load (a proxy that drops it, a browser without module
    workers), or loads and never answers: the page says why on the console and draws the same
    face itself, in a still room too (the face was sent before the worker was given up)."""
    async def main() -> None:
        async with running_hub() as hub, Sender(hub.url, "r", "Aiko") as s, \
                chromium() as ctx:
            await s.wait_connected()
            s.set_point(1.0, 1.0)
            if worker == "missing":
                await ctx.route("**/renderer-worker.js", lambda route: route.abort())
            else:
                await ctx.route("**/renderer-worker.js", lambda route: route.fulfill(
                    body="self.onmessage = () => {};", content_type="text/javascript"))
            page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/view?room=r", 480, 400)
            warnings: list[str] = []
            page.on("console", lambda m: warnings.append(m.text) if m.type == "warning" else None)
            await js_until(page, "window.emolinkView.faces === 1 && !window.emolinkView.offscreen",
                           what="a face, drawn on the main thread", timeout=15)
            assert await page.evaluate("window.emolinkView.renderer") == "webgl"
            await js_until(page, "window.emolinkView.drawn > 0", what="a frame drawn")
            await asyncio.sleep(0.6)
            centre, ends = mouth_rows(await screenshot(page))
            assert ends < centre - 5, (centre, ends)    # the happy face, corners up
            if worker == "silent":
                assert any("did not answer" in w for w in warnings), warnings
    run(main())


def test_web_grid_of_a_room_reflows_and_dims_stale_faces() -> None:
    names = ["Aiko", "Ben", "Chloé", "Dmitri", "Emeka", "Fatima", "Gabriel", "Hana"]
    spots = [(1, 1), (-1, 1), (1, -1), (-1, -1), (0, 0), (0.6, 0.2), (-0.4, 0.7), (0.3, -0.6)]

    async def main() -> None:
        async with running_hub(stale_after=1.5) as hub, chromium() as ctx:
            senders = [Sender(hub.url, "class", n) for n in names]
            for s in senders:
                s.start()
            try:
                await asyncio.gather(*(s.wait_connected() for s in senders))
                for s, (x, y) in zip(senders, spots, strict=True):
                    s.set_point(x, y)
                page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/view?room=class",
                                       960, 560)
                await js_until(page, "window.emolinkView.faces === 8", what="eight faces")
                key0 = await page.evaluate("window.emolinkView.layoutKey")
                await page.set_viewport_size({"width": 600, "height": 800})
                await js_until(page, f"window.emolinkView.layoutKey !== {key0!r}",
                               what="re-flow on resize")
                await page.set_viewport_size({"width": 960, "height": 560})
                # Fresh points: on a loaded machine the first ones can be older than stale_after
                # by now (senders refresh every 5 s), and dimmed faces are not the bright ones;
                # taken again if they went stale while the screenshot was taken.
                DOCS.mkdir(parents=True, exist_ok=True)
                for attempt in range(3):
                    # Every point moves (the one at (0, 0) too: a point equal to the last one
                    # sent is not sent again, and it would go stale while the rest are fresh).
                    f, d = 0.95 - 0.05 * attempt, 0.03 * (attempt + 1)
                    for s, (x, y) in zip(senders, spots, strict=True):
                        s.set_point(f * x + d, f * y + d)
                    await js_until(page, "window.emolinkView.dimmed === 0", what="bright faces")
                    await asyncio.sleep(0.5)                      # the faces settle
                    img = await screenshot(page, DOCS / "web-grid.png")
                    for _ in range(20):       # the worker's frame can lag on a loaded machine
                        if (img[..., 0] > 150).mean() > 0.1:
                            break
                        await asyncio.sleep(0.25)
                        img = await screenshot(page, DOCS / "web-grid.png")
                    if await page.evaluate("window.emolinkView.dimmed === 0"):
                        break
                assert (img[..., 0] > 150).mean() > 0.1          # faces cover the canvas
                status = await page.text_content("#status")
                assert "connected" in status and "8 participants" in status
                # One sender closes: the grid re-flows to 7; the rest go quiet and turn stale.
                await senders[-1].close()
                await js_until(page, "window.emolinkView.faces === 7", what="a leave")
                # Fresh points for the seven (the first ones may be stale by now: senders
                # refresh every 5 s), so the next screenshot is of bright faces.
                for s, (x, y) in zip(senders[:7], spots[:7], strict=True):
                    s.set_point(0.9 * x + 0.05, 0.9 * y + 0.05)   # every one moves
                await js_until(page, "window.emolinkView.dimmed === 0", what="fresh faces")
                await asyncio.sleep(0.5)                          # the faces settle
                bright = (await screenshot(page))[..., 0].astype(np.float32).mean()
                # Senders refresh only every 5 s, so all seven go stale (> stale_after): dimmed.
                await js_until(page, "window.emolinkView.dimmed === 7", what="stale faces",
                               timeout=10)
                await asyncio.sleep(0.2)                          # dimmed in the last draw
                dim = (await screenshot(page))[..., 0].astype(np.float32).mean()
                assert dim < 0.75 * bright, (bright, dim)
            finally:
                await asyncio.gather(*(s.close() for s in senders))
    run(main())


def _token_link(role: str, port: int, name: str) -> str:
    r = subprocess.run([sys.executable, "-m", "emolink", "token", "--room", "priv", "--name",
                        name, "--role", role, "--link", "--hub-url", f"http://127.0.0.1:{port}"],
                       capture_output=True, text=True, timeout=30,
                       env={**os.environ, "EMOLINK_SECRET": SECRET})
    assert r.returncode == 0, r.stderr
    return r.stdout.strip()


def test_a_private_hub_refuses_the_page_without_a_token_and_admits_a_link() -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub, chromium() as ctx:
            host = mint_token(SECRET, "priv", "teacher", "host")
            async with Receiver(hub.url, "priv", token=host) as rx:
                await rx.wait_connected()
                base = f"http://127.0.0.1:{hub.port}"
                page = await open_page(ctx, f"{base}/?room=priv&name=Eve")
                await js_until(page, "window.emolinkMap.state === 'refused'", what="refusal")
                status = await page.text_content("#status")
                assert "not joined" in status and "token" not in status, status
                banner = await page.text_content("#banner") or ""
                assert "needs your own link" in banner and "has expired" not in banner, banner
                grid = await open_page(ctx, f"{base}/view?room=priv")
                await js_until(grid, "window.emolinkView.state === 'refused'", what="grid no")
                await asyncio.sleep(0.3)
                assert len(rx.table) == 0
                link = _token_link("sender", hub.port, "Aiko")
                page = await open_page(ctx, link)
                await js_until(page, "window.emolinkMap.state === 'joined'", what="admitted")
                await until(lambda: rx.table.names == ["Aiko"], what="Aiko in the room")
                await page.keyboard.press("1")
                await until(lambda: list(rx.table.snapshot().values()) == [bytes([254, 254])],
                            what="Aiko's point")
                viewer = await open_page(ctx, _token_link("viewer", hub.port, "parent"))
                await js_until(viewer, "window.emolinkView.faces === 1", what="private grid")
                assert await viewer.evaluate("window.emolinkView.modelId") == hub.model.id
    run(main())


def test_the_page_reconnects_to_a_restarted_hub_and_resends_its_point() -> None:
    async def restart(port: int, check: Callable[[Hub], Awaitable[None]]) -> None:
        hub = Hub(HubConfig(host="127.0.0.1", port=port))
        async with hub.running():
            await check(hub)

    async def main() -> None:
        hub = Hub(HubConfig(host="127.0.0.1", port=0))
        async with chromium() as ctx:
            async with hub.running():
                port = hub.port
                page = await open_page(ctx, f"http://127.0.0.1:{port}/?room=r&name=Back")
                await js_until(page, "window.emolinkMap.state === 'joined'", what="join")
                await page.keyboard.press("2")                        # surprise (-1, 1)
                await js_until(page, "window.emolinkMap.pointsSent >= 1", what="sent")
            # Read the state and the words together: the next attempt follows within 0.25 s.
            await js_until(page, "window.emolinkMap.state === 'backoff' && document"
                                 ".querySelector('#status').textContent.includes('reconnecting')",
                           what="noticed, and said so")

            async def check(hub2: Hub) -> None:
                async with Receiver(hub2.url, "r") as rx:
                    await until(lambda: list(rx.table.snapshot().values()) == [bytes([0, 254])],
                                timeout=15, what="the point again on the new hub")
                    assert rx.table.names == ["Back"]
            await restart(port, check)
    run(main())


# -- the mood overview of the web grid -------------------------------------------------------

MOOD_JS = """async ([teach, pts, stale, d, times]) => {
  const m = await import('/app/mood.js');
  const { TEACHING } = await import('/app/teach.js');
  const regions = m.regionsFromTeaching(TEACHING[teach]);
  const flat = Float64Array.from(pts.flat());
  const s = m.summarise(flat, stale, pts.length, d, regions);
  const tracker = new m.MoodTracker(regions, [m.parseRule('sadness:0.25:2')]);
  const fired = [];
  for (const [t, k] of times) {       // the first k points at time t
    tracker.update(flat, stale.map((st, i) => st || i >= k), pts.length, d, t);
    fired.push(...tracker.fired.map((e) => [e.t, e.since]));
  }
  return { labels: regions.labels, mode: regions.mode,
           cls: Array.from(m.classify(regions, flat, pts.length, d)), counts: s.counts,
           shares: s.shares, mean: s.mean, density: Array.from(s.density), nActive: s.nActive,
           fired };
}"""


def test_js_mood_regions_counts_and_mean_equal_the_python_ones() -> None:
    from emolink.mood import AlertMonitor, Regions, parse_rule, summarise

    rng = np.random.default_rng(7)

    async def main() -> None:
        async with running_hub() as hub, chromium() as ctx:
            page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/view")
            for name, d in (("paper", 2), ("ekman3d", 3)):
                pts = rng.uniform(-1, 1, (300, d))
                # Edges: the axes (ties go up and right), just inside and outside the neutral
                # disc, the teaching corners, past the map's edge.
                edges = [[0, 0.5], [-0.5, 0], [0, 0], [0.2999, 0], [0.3001, 0], [0, -0.2999],
                         [1, 1], [-1, -1], [1.5, -1.2], [-0.21, 0.21], [0.22, -0.22]]
                pts = np.vstack([pts, [e + [0.1] * (d - 2) for e in edges]])
                stale = rng.random(len(pts)) < 0.2
                times = [[0.0, 300], [1.0, 300], [2.5, 300], [3.0, 20], [4.0, 311], [7.0, 311]]
                got = await page.evaluate(MOOD_JS, [d, pts.tolist(), stale.tolist(), d, times])
                regions = Regions.builtin(name)
                want = summarise(pts, stale, regions)
                assert tuple(got["labels"]) == regions.labels
                assert got["mode"] == regions.mode == ("quadrants" if d == 2 else "nearest")
                assert got["cls"] == regions.classify(pts).tolist(), name
                assert got["counts"] == want.counts.tolist(), name
                assert got["nActive"] == want.n_active == int((~stale).sum())
                assert np.abs(np.array(got["shares"]) - want.shares).max() < 1e-12
                assert np.abs(np.array(got["mean"]) - want.mean).max() < 1e-12
                dens = np.array(got["density"]).reshape(want.density.shape)
                assert np.abs(dens - want.density).max() < 1e-12
                assert min(want.counts) > 10                      # every region is populated
                monitor = AlertMonitor([parse_rule("sadness:0.25:2")])
                fired = []
                for t, k in times:
                    s = summarise(pts, stale | (np.arange(len(pts)) >= k), regions, t)
                    fired += [[e.t, e.since] for e in monitor.update(s)]
                assert got["fired"] == fired, (name, got["fired"], fired)
            # Stale dots are hollow, active ones filled: the overview's map drawn by the page.
            hollow = await page.evaluate("""async () => {
              const { MoodTracker, regionsFromTeaching } = await import('/app/mood.js');
              const { MoodView, mapInset, mapPixel } = await import('/app/moodview.js');
              const { TEACHING } = await import('/app/teach.js');
              const els = {};
              for (const k of ['title', 'map', 'face', 'spark', 'status', 'region',
                               'attention']) {
                els[k] = document.createElement(['map', 'face', 'spark'].includes(k)
                                                ? 'canvas' : 'div');
                els[k].style.cssText = 'width: 200px; height: 200px; display: block';
                document.body.appendChild(els[k]);
              }
              const tr = new MoodTracker(regionsFromTeaching(TEACHING[2]));
              const pts = [0.5, 0.5, -0.5, -0.5], stale = [false, true];
              const v = new MoodView(els);
              const rows = { ids: [1, 2], names: ['a', 'b'], stale, points: pts };
              v.draw(tr, tr.update(pts, stale, 2, 2, 0), rows, 2, null);
              const ctx = els.map.getContext('2d');
              const px = (x, y) => Array.from(ctx.getImageData(x, y, 1, 1).data.slice(0, 3));
              const m = mapInset(window.devicePixelRatio || 1);
              const [ax, ay] = mapPixel(0.5, 0.5, 200, m), [sx, sy] = mapPixel(-0.5, -0.5, 200, m);
              return { size: els.map.width, active: px(ax, ay), staleCentre: px(sx, sy),
                       staleRing: px(sx + 3, sy), title: els.title.textContent };
            }""")
            assert hollow["size"] == 200
            assert min(hollow["active"]) > 235, hollow            # a white disc
            assert max(hollow["staleCentre"]) < 120, hollow       # hollow: the map shows through
            assert 120 < min(hollow["staleRing"]) and max(hollow["staleRing"]) < 200, hollow
            assert "1 active, 1 stale" in hollow["title"]
            assert page.emolink_errors == []
    run(main())


def _dot_at(img: NDArray[np.uint8], col: int, row: int) -> bool:
    """A white dot (the overview's active participant) covers the 3x3 pixels at (col, row)."""
    return bool((img[row - 1:row + 2, col - 1:col + 2] > 225).all())


async def _map_box(page: Any) -> tuple[float, float, int]:
    left, top, size = await page.evaluate(
        "(() => { const c = document.getElementById('mood-map'); "
        "const r = c.getBoundingClientRect(); return [r.left, r.top, c.width]; })()")
    return left, top, int(size)


def test_mood_overview_shows_python_senders_as_dots_where_their_points_are() -> None:
    from emolink.mood import Regions, summarise
    from emolink.protocol import dequantise

    spots = [(0.7, 0.6), (-0.5, 0.8), (0.4, -0.7), (-0.8, -0.3), (0.1, 0.15), (-0.3, -0.7)]

    async def main() -> None:
        async with running_hub() as hub, chromium() as ctx:
            senders = [Sender(hub.url, "class", f"s{i}") for i in range(len(spots))]
            for s in senders:
                s.start()
            try:
                await asyncio.gather(*(s.wait_connected() for s in senders))
                for s, (x, y) in zip(senders, spots, strict=True):
                    s.set_point(x, y)
                page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/view?room=class",
                                       1000, 620)
                await js_until(page, "window.emolinkView.faces === 6", what="six faces")
                assert await page.evaluate("window.emolinkView.mood.shown") is False
                assert await page.is_hidden("#mood")
                await page.keyboard.press("m")                          # key M shows it
                await js_until(page, "window.emolinkView.mood.shown && "
                               "window.emolinkView.mood.summary.nActive === 6", what="six dots")
                await js_until(page, "window.emolinkView.mood.draws >= 1", what="overview drawn")
                left, top, size = await _map_box(page)
                m = await page.evaluate("(async () => (await import('/app/moodview.js'))"
                                        ".mapInset(window.devicePixelRatio || 1))()")
                assert size >= 300
                img = await screenshot(page)
                q = [dequantise(bytes(quantise(p))) for p in spots]    # what the hub relays
                for x, y in q:
                    span = size - 1 - 2 * m                     # the map inset by m px
                    col = int(left) + m + int(round((x + 1) * 0.5 * span))
                    row = int(top) + m + int(round((1 - (y + 1) * 0.5) * span))
                    assert _dot_at(img, col, row), (x, y, img[row, col])
                    # Nothing at the mirrored point (no participant there).
                    mcol, mrow = int(left) + size - 1 - (col - int(left)), \
                        int(top) + size - 1 - (row - int(top))
                    assert not _dot_at(img, mcol, mrow), (x, y)
                # The page's counts and mean are the Python ones for the same table.
                summary = await page.evaluate("window.emolinkView.mood.summary")
                want = summarise(np.array(q), np.zeros(len(q), bool), Regions.builtin())
                assert summary["counts"] == want.counts.tolist()
                assert np.abs(np.array(summary["mean"]) - want.mean).max() < 1e-6
                title = await page.text_content("#mood-title")
                assert "6 active, 0 stale" in title
                # The button hides it, and the grid takes the whole width again.
                grid_w = await page.evaluate("document.getElementById('faces').clientWidth")
                await page.click("#mood-toggle")
                await js_until(page, "!window.emolinkView.mood.shown", what="hidden")
                assert await page.is_hidden("#mood")
                await js_until(page, f"document.getElementById('faces').clientWidth > {grid_w}",
                               what="the grid widens")
                assert page.emolink_errors == []
            finally:
                await asyncio.gather(*(s.close() for s in senders))
    run(main())


def test_mood_alert_fires_after_its_hold_and_the_status_line_says_so() -> None:
    names = ["Aiko", "Ben", "Chloé", "Dmitri", "Emeka", "Fatima", "Gabriel", "Hana", "Ines",
             "Jun"]
    calm = [(0.8, 0.7), (0.5, 0.9), (-0.6, 0.6), (0.1, 0.2), (0.7, -0.5), (0.3, 0.5),
            (-0.7, 0.3), (0.6, 0.2), (-0.3, 0.8), (0.9, 0.4)]
    sad = [(-0.7, -0.6), (-0.5, -0.8), (-0.8, -0.4), (-0.6, -0.75), (-0.4, -0.5), (-0.65, -0.5)]

    async def main() -> None:
        async with running_hub() as hub, chromium() as ctx:
            senders = [Sender(hub.url, "class", n) for n in names]
            for s in senders:
                s.start()
            try:
                await asyncio.gather(*(s.wait_connected() for s in senders))
                for s, p in zip(senders, calm, strict=True):
                    s.set_point(*p)
                page = await open_page(
                    ctx, f"http://127.0.0.1:{hub.port}/view?room=class&mood=1"
                    "&alert=sadness:0.5:1", 1180, 640)
                await js_until(page, "window.emolinkView.mood.summary && "
                               "window.emolinkView.mood.summary.nActive === 10", what="room")
                assert await page.evaluate("window.emolinkView.mood.rule") == {
                    "region": "sadness", "share": 0.5, "hold": 1}
                await asyncio.sleep(1.5)                 # calm: longer than the hold, no alert
                assert await page.evaluate("window.emolinkView.mood.fired") == 0
                assert "ALERT" not in await page.text_content("#status")
                assert await page.text_content("#mood-status") == "no alerts"
                t0 = asyncio.get_running_loop().time()
                for s, p in zip(senders[:6], sad, strict=True):    # 6 of 10 turn sad
                    s.set_point(*p)
                await js_until(page, "window.emolinkView.mood.summary.counts["
                               "window.emolinkView.mood.summary.labels.indexOf('sadness')] "
                               "=== 6", what="six in sadness")
                t_sad = asyncio.get_running_loop().time()
                await js_until(page, "window.emolinkView.mood.fired === 1", what="the alert")
                held = asyncio.get_running_loop().time() - t_sad
                assert 0.8 <= held <= 3.0, held                   # after the 1 s hold, not before
                status = await page.text_content("#status")
                assert "ALERT sadness 60% (>= 50% for 1 s)" in status, status
                assert await page.evaluate(
                    "document.getElementById('status').classList.contains('alert')")
                assert "ALERT sadness 60%" in await page.text_content("#mood-status")
                await asyncio.sleep(2.5)                  # a few sparkline samples
                left, top, size = await _map_box(page)
                DOCS.mkdir(parents=True, exist_ok=True)
                img = await screenshot(page, DOCS / "web-mood.png")

                m = await page.evaluate("(async () => (await import('/app/moodview.js'))"
                                        ".mapInset(window.devicePixelRatio || 1))()")
                span = size - 1 - 2 * m                          # the map, inset by m px

                def px(x: float, y: float) -> NDArray[np.uint8]:
                    return img[int(top + m + (1 - (y + 1) / 2) * span),
                               int(left + m + (x + 1) / 2 * span)].astype(int)
                # The sadness region is tinted red; the anger region beside it is not.
                sadness, anger = px(-0.9, -0.08), px(0.9, -0.08)
                assert sadness[0] > anger[0] + 40 and sadness[0] > sadness[2] + 40, (sadness,
                                                                                      anger)
                # The mean face is drawn (skin colour in its canvas).
                face = await page.evaluate(
                    "(() => { const r = document.getElementById('mood-face')"
                    ".getBoundingClientRect(); return [r.left, r.top, r.width, r.height]; })()")
                fl, ft, fw, fh = (int(v) for v in face)
                patch = img[ft:ft + fh, fl:fl + fw].astype(int)
                skin = (patch[..., 0] > 150) & (patch[..., 1] > 0.65 * patch[..., 0]) & \
                    (patch[..., 2] < 0.6 * patch[..., 1])
                assert skin.mean() > 0.2, skin.mean()
                # Back to calm: the alert ends.
                for s, p in zip(senders[:6], calm[:6], strict=True):
                    s.set_point(*p)
                await js_until(page, "window.emolinkView.mood.alert === ''", what="alert ends")
                assert "ALERT" not in await page.text_content("#status")
                assert asyncio.get_running_loop().time() - t0 < 30
                assert page.emolink_errors == []
            finally:
                await asyncio.gather(*(s.close() for s in senders))
    run(main())


def test_a_draining_hub_sends_the_page_to_the_restarted_hub_at_once_with_its_point() -> None:
    """1012 (the hub drains for a restart): the page reconnects within its restart jitter
    (RESTART_JITTER_S, 1 s), not after a backoff, and sends its point again."""

    async def main() -> None:
        old = Hub(HubConfig(host="127.0.0.1", port=0))
        async with chromium() as ctx:
            async with old.running():
                port = old.port
                page = await open_page(ctx, f"http://127.0.0.1:{port}/?room=r&name=Back")
                await js_until(page, "window.emolinkMap.state === 'joined'", what="join")
                await page.keyboard.press("2")                        # surprise (-1, 1)
                await js_until(page, "window.emolinkMap.pointsSent >= 1", what="sent")
                async with Receiver(old.url, "r") as rx:
                    await until(lambda: list(rx.table.snapshot().values()) == [bytes([0, 254])],
                                what="the point on the first hub")
                await page.evaluate("""(() => {
                  const el = document.getElementById('status');
                  window.seen = [];
                  // The status line in words, and the hub's own words kept beside it.
                  new MutationObserver(() => window.seen.push(
                    [el.textContent, window.emolinkMap.reason]))
                    .observe(el, { childList: true, characterData: true, subtree: true });
                })()""")
                connects = await page.evaluate("window.emolinkMap.connects")
                t0 = asyncio.get_running_loop().time()
                report = await old.ops.drain(2.0)
                assert report.closed == 1 and old.ops.health()[0] == 503
            new = Hub(HubConfig(host="127.0.0.1", port=port))       # the restarted hub
            async with new.running(), Receiver(new.url, "r") as rx:
                await until(lambda: list(rx.table.snapshot().values()) == [bytes([0, 254])],
                            timeout=10, what="the point again on the restarted hub")
                took = asyncio.get_running_loop().time() - t0
                assert rx.table.names == ["Back"]
                await js_until(page, "window.emolinkMap.state === 'joined'", what="back")
                restarts = await page.evaluate("window.emolinkMap.restarts")
                tries = await page.evaluate("window.emolinkMap.connects") - connects
                seen = await page.evaluate("window.seen")
                print(f"\ndrained page: back on the restarted hub with its point after "
                      f"{took:.2f} s, {tries} connection attempt(s)")
                assert restarts == 1                          # the close was taken as 1012
                assert any("reconnecting" in text and "the hub is restarting" in why
                           for text, why in seen), seen
                # At once with jitter: the jitter (<= 1 s), the restart, and at most a few
                # short retries while the old hub still answered 503 or the port was closed;
                # a backoff after repeated failures would take far longer (up to 10 s).
                assert took < RESTART_JITTER_S + 2.0, took
                assert tries <= 4, tries
                assert page.emolink_errors == []
    run(main())
