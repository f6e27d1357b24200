"""emolink inside another site, in real headless Chromium: the example chat host
(examples/chat, its own server on its own port: another origin than the hub) loads the module
and the components from a real hub; real Python senders and receivers on the other side."""

from __future__ import annotations

import asyncio
import contextlib
import importlib.util
import threading
from collections.abc import AsyncIterator
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from benchmarks.browser import chromium
from emolink.hub import Hub
from emolink.protocol import quantise
from emolink.receiver import Receiver
from emolink.sender import Sender

from .helpers import running_hub, until
from .test_web_browser import js_until, mouth_rows, open_page, run, screenshot

ROOT = Path(__file__).resolve().parent.parent
CHAT = ROOT / "examples" / "chat" / "server.py"


def chat_module() -> ModuleType:
    spec = importlib.util.spec_from_file_location("example_chat_server", CHAT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@contextlib.asynccontextmanager
async def chat_host() -> AsyncIterator[str]:
    """The example chat's own server on a free port; yields its origin."""
    server = chat_module().make_server("127.0.0.1", 0)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()
        thread.join(5)


class PausingProxy:
    """A TCP proxy to a port on 127.0.0.1: while ``paused`` the connections it carries forward
    nothing (and drop what comes), every socket left open: a link gone silent without a close.
    A connection made while paused is a new link and is carried (a client that reconnects at
    once does not race the test's unpausing)."""

    def __init__(self, port: int) -> None:
        self.port_to, self.paused, self.connections = port, False, 0
        self.server: asyncio.Server | None = None

    async def __aenter__(self) -> PausingProxy:
        self.server = await asyncio.start_server(self.accept, "127.0.0.1", 0)
        self.port = self.server.sockets[0].getsockname()[1]
        return self

    async def __aexit__(self, *exc: object) -> None:
        assert self.server is not None
        self.server.close()

    async def accept(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.connections += 1
        made_paused = self.paused
        up_reader, up_writer = await asyncio.open_connection("127.0.0.1", self.port_to)

        async def pipe(src: asyncio.StreamReader, dst: asyncio.StreamWriter) -> None:
            with contextlib.suppress(OSError):
                while data := await src.read(65536):
                    if made_paused or not self.paused:
                        dst.write(data)
                        await dst.drain()
            dst.close()

        await asyncio.gather(pipe(reader, up_writer), pipe(up_reader, writer))


def hub_http(hub: Hub) -> str:
    return f"http://127.0.0.1:{hub.port}"


async def open_chat(ctx: Any, host: str, hub: Hub, room: str, name: str,
                    width: int = 1000, height: int = 640) -> Any:
    page = await open_page(ctx, f"{host}/?hub={hub_http(hub)}&room={room}&name={name}",
                           width, height)
    await js_until(page, "window.chat && window.chat.map.sender && "
                         "window.chat.map.sender.state === 'joined'", what="chat joins")
    return page


async def add_element(page: Any, html: str, size: int = 240) -> None:
    """An element at the top left of the host page, `size` CSS pixels square."""
    await page.evaluate("""([html, size]) => {
      const box = document.createElement('div');
      box.id = 'probe';
      box.style.cssText = `position:fixed;left:0;top:0;width:${size}px;height:${size}px;` +
        'z-index:10;background:#000';
      box.innerHTML = html;
      const el = box.firstElementChild;
      el.style.width = '100%'; el.style.height = '100%';
      document.body.append(box);
    }""", [html, size])


async def probe_shot(page: Any, size: int = 240) -> Any:
    await asyncio.sleep(0.4)
    img = await screenshot(page)
    return img[:size, :size]


def test_emolink_face_on_another_origin_smiles_for_1_1_and_frowns_for_minus_1() -> None:
    async def main() -> None:
        async with running_hub() as hub, chat_host() as host, chromium() as ctx:
            page = await open_chat(ctx, host, hub, "f", "Ana")
            rows = {}
            for point in ("1,1", "-1,-1"):
                await add_element(page, f'<emolink-face point="{point}"></emolink-face>')
                centre, ends = mouth_rows(await probe_shot(page))
                rows[point] = (centre, ends)
                await page.evaluate("document.getElementById('probe').remove()")
            # Rows grow downwards: corners up means the ends sit above (smaller row than) the
            # centre of the mouth.
            assert rows["1,1"][1] < rows["1,1"][0] - 3, rows
            assert rows["-1,-1"][1] > rows["-1,-1"][0] + 3, rows
            # The `point` property, too.
            await add_element(page, '<emolink-face point="-1,-1"></emolink-face>')
            await page.evaluate("document.querySelector('#probe emolink-face').point = [1, 1]")
            centre, ends = mouth_rows(await probe_shot(page))
            assert ends < centre - 3
            await page.evaluate("document.getElementById('probe').remove()")
            # drawFace itself, with the canvas-2D renderer: the same smile.
            kind = await page.evaluate("""async (hub) => {
              const { drawFace } = await import(hub + '/app/emolink.js');
              const box = document.createElement('div');
              box.id = 'probe';
              box.style.cssText = 'position:fixed;left:0;top:0;z-index:10';
              const canvas = document.createElement('canvas');
              canvas.width = canvas.height = 240;
              box.append(canvas);
              document.body.append(box);
              return drawFace(canvas, [1, 1], { force2d: true });
            }""", hub_http(hub))
            assert kind == "2d"
            centre, ends = mouth_rows(await probe_shot(page))
            assert ends < centre - 3
            assert page.emolink_errors == []
    run(main())


def test_the_map_component_sends_the_exact_quantised_point_to_a_python_receiver() -> None:
    async def main() -> None:
        async with running_hub() as hub, Receiver(hub.url, "m") as rx, chat_host() as host, \
                chromium() as ctx:
            await rx.wait_connected()
            page = await open_chat(ctx, host, hub, "m", "Mika")
            await until(lambda: "Mika" in rx.table.names, what="Mika joins")
            pid = int(rx.table.ids[rx.table.names.index("Mika")])
            # It starts at neutral, sent at once (never touched is not stale).
            await until(lambda: rx.table.point_of(pid) == bytes([127, 127]), what="neutral")
            left, top, w, h = await page.evaluate(
                "(() => { const r = window.chat.map.getBoundingClientRect();"
                " return [r.left, r.top, r.width, r.height]; })()")
            pad = await page.evaluate("window.chat.map.pad")
            cx, cy = left + 0.27 * w, top + 0.81 * h
            await page.mouse.click(cx, cy)
            want = quantise([(cx - left - pad) / (w - 2 * pad) * 2 - 1,
                             1 - (cy - top - pad) / (h - 2 * pad) * 2])
            await until(lambda: rx.table.point_of(pid) == want, what=f"click {want!r}")
            assert want[0] < 100 and want[1] < 60                 # left and down
            shown = await page.evaluate("window.chat.map.point")
            assert quantise(shown) == want
            await page.keyboard.press("1")                         # the first teaching face
            await until(lambda: rx.table.point_of(pid) == bytes([254, 254]), what="key 1")
            assert page.emolink_errors == []
    run(main())


def test_the_grid_component_shows_a_python_senders_face() -> None:
    async def main() -> None:
        async with running_hub() as hub, Sender(hub.url, "g", "Pia") as pia, \
                chat_host() as host, chromium() as ctx:
            pia.set_point(1.0, 1.0)
            await pia.wait_connected()
            page = await open_chat(ctx, host, hub, "other-room", "Host")
            await add_element(page, f'<emolink-grid hub="{hub_http(hub)}" room="g">'
                                    '</emolink-grid>', 300)
            await js_until(page, "(() => { const g = document.querySelector('emolink-grid');"
                                 " return g.receiver && g.receiver.participants().length === 1"
                                 " && g.receiver.participants()[0].point[0] === 1; })()",
                           what="the grid sees Pia")
            centre, ends = mouth_rows(await probe_shot(page, 300))
            assert ends < centre - 3                              # happy
            pia.set_point(-1.0, -1.0)
            await js_until(page, "document.querySelector('emolink-grid').receiver"
                                 ".participants()[0].point[1] === -1", what="Pia moves")
            centre, ends = mouth_rows(await probe_shot(page, 300))
            assert ends > centre + 3                              # sad
            await asyncio.sleep(1.0)                              # the glide has ended
            draws = await page.evaluate("document.querySelector('emolink-grid').draws")
            await asyncio.sleep(1.0)                              # nothing arrives: no draws
            assert await page.evaluate("document.querySelector('emolink-grid').draws") == draws
            assert await page.evaluate(
                "document.querySelector('emolink-grid').shadowRoot.querySelector('[role=img]')"
                ".getAttribute('aria-label')") == "1 participant in the room: \u2068Pia\u2069"
            assert page.emolink_errors == []
    run(main())


def test_removing_a_component_closes_its_socket_and_the_hub_sees_the_leave() -> None:
    async def main() -> None:
        async with running_hub() as hub, Sender(hub.url, "x", "Watcher") as watched, \
                Receiver(hub.url, "x") as rx, chat_host() as host, chromium() as ctx:
            watched.set_point(0.0, 0.0)
            await watched.wait_connected()
            await rx.wait_connected()
            page = await open_chat(ctx, host, hub, "elsewhere", "Host")
            await add_element(page, f'<emolink-map hub="{hub_http(hub)}" room="x" '
                                    'name="Temp"></emolink-map>')
            await until(lambda: "Temp" in rx.table.names, what="the map joins")
            await page.evaluate("document.getElementById('probe').remove()")
            await until(lambda: "Temp" not in rx.table.names, what="the map's leave")
            watchers = watched.watchers                           # rx, and now a grid
            await add_element(page, f'<emolink-grid hub="{hub_http(hub)}" room="x">'
                                    '</emolink-grid>')
            await until(lambda: watched.watchers == watchers + 1, what="the grid watches")
            lost = await page.evaluate("""() => {
              const g = document.querySelector('emolink-grid');
              const canvas = g.shadowRoot.querySelector('canvas');
              const gl = canvas.getContext('webgl');
              document.getElementById('probe').remove();
              return gl ? gl.isContextLost() : 'no webgl';
            }""")
            await until(lambda: watched.watchers == watchers, what="the grid's leave")
            assert lost is True                                   # its GL context given back
            assert page.emolink_errors == []
    run(main())


async def embed_messages(page: Any) -> list[dict[str, Any]]:
    return list(await page.evaluate("window.embedMessages"))


async def frame_src(page: Any, src: str, origin: str, style: str = "") -> None:
    """An <iframe id=embed> of ``src`` on the host page, recording in ``window.embedMessages``
    what it posts from ``origin``."""
    await page.evaluate("""([src, origin, style]) => {
      window.embedMessages = [];
      window.addEventListener('message', (ev) => {
        if (ev.origin === origin) window.embedMessages.push(ev.data);
      });
      const f = document.createElement('iframe');
      f.id = 'embed';
      f.src = src;
      f.style.cssText = style;
      document.body.append(f);
    }""", [src, origin, style])


async def frame_embed(page: Any, hub: Hub, host: str, room: str, name: str) -> None:
    """An <iframe> of the hub's /embed/map on the host page, recording what it posts."""
    await frame_src(page, f"{hub_http(hub)}/embed/map?room={room}&name={name}&parent={host}",
                    hub_http(hub), "position:fixed;left:0;top:0;width:260px;height:260px;border:0")


def test_an_embed_works_framed_by_an_allowed_origin_and_is_refused_elsewhere() -> None:
    async def main() -> None:
        async with chat_host() as host, chat_host() as other:
            async with running_hub(embed_origins=[host]) as hub, \
                    Receiver(hub.url, "e") as rx, chromium() as ctx:
                await rx.wait_connected()
                page = await open_chat(ctx, host, hub, "chat-room", "Host")
                await frame_embed(page, hub, host, "e", "Framed")
                await until(lambda: "Framed" in rx.table.names, what="the embed joins")
                pid = int(rx.table.ids[rx.table.names.index("Framed")])
                await js_until(page, "window.embedMessages.some((m) => m.type === 'joined')",
                               what="'joined' posted to the host")
                msgs = await embed_messages(page)
                assert msgs[0] == {"emolink": 1, "type": "ready", "kind": "map"}
                joined = [m for m in msgs if m["type"] == "joined"]
                assert joined == [{"emolink": 1, "type": "joined", "participantId": pid,
                                   "resumed": False}]
                # The host sets the point; the embed says which point it chose.
                await page.evaluate("document.getElementById('embed').contentWindow"
                                    ".postMessage({emolink: 1, type: 'set-point', "
                                    "point: [0.5, -0.25]}, '*')")
                await until(lambda: rx.table.point_of(pid) == quantise([0.5, -0.25]),
                            what="the host's point")
                await js_until(page, "window.embedMessages.some((m) => m.type === 'point')",
                               what="'point' posted")
                point = [m for m in await embed_messages(page) if m["type"] == "point"][-1]
                assert quantise(point["point"]) == quantise([0.5, -0.25])
                # A click inside the frame is a point too.
                await page.mouse.click(200, 60)
                await until(lambda: (rx.table.point_of(pid) or b"\0")[0] > 180,
                            what="a click in the frame")
                img = await screenshot(page)
                assert np.ptp(img[20:240, 20:240].reshape(-1, 3), axis=0).max() > 100  # drawn
                # The host says leave: the embed closes its link, the hub sees the leave.
                await page.evaluate("document.getElementById('embed').contentWindow"
                                    ".postMessage({emolink: 1, type: 'leave'}, '*')")
                await until(lambda: "Framed" not in rx.table.names, what="the embed leaves")
                # Another origin: the browser refuses to show the frame; nothing joins.
                page2 = await open_chat(ctx, other, hub, "chat-room", "Other")
                await frame_embed(page2, hub, other, "e", "Intruder")
                await asyncio.sleep(2.0)
                assert await embed_messages(page2) == []
                assert "Intruder" not in rx.table.names
                frames = [f.url for f in page2.frames if "/embed/" in f.url]
                assert frames == []                   # blocked: an error page, not the embed
                assert page.emolink_errors == [] and page2.emolink_errors == []
            # By default (no --embed-origins) nobody may frame it.
            async with running_hub() as hub, Receiver(hub.url, "e") as rx, \
                    chromium() as ctx:
                await rx.wait_connected()
                page = await open_chat(ctx, host, hub, "chat-room", "Host")
                await frame_embed(page, hub, host, "e", "Framed")
                await asyncio.sleep(2.0)
                assert await embed_messages(page) == []
                assert "Framed" not in rx.table.names
    run(main())


def test_the_embed_ignores_messages_from_other_origins() -> None:
    async def main() -> None:
        async with chat_host() as host, running_hub(embed_origins=[host]) as hub, \
                Receiver(hub.url, "o") as rx, chromium() as ctx:
            await rx.wait_connected()
            page = await open_chat(ctx, host, hub, "chat-room", "Host")
            # The embed names another parent than the page that frames it: it posts to that
            # origin only (the browser drops it here) and reads only messages from it.
            await page.evaluate("""(src) => {
              window.embedMessages = [];
              window.addEventListener('message', (ev) => window.embedMessages.push(ev.data));
              const f = document.createElement('iframe');
              f.id = 'embed'; f.src = src;
              document.body.append(f);
            }""", f"{hub_http(hub)}/embed/map?room=o&name=Wrong&parent=http://127.0.0.1:9")
            await until(lambda: "Wrong" in rx.table.names, what="the embed joins")
            pid = int(rx.table.ids[rx.table.names.index("Wrong")])
            await until(lambda: rx.table.point_of(pid) == bytes([127, 127]), what="neutral")
            await page.evaluate("document.getElementById('embed').contentWindow.postMessage("
                                "{emolink: 1, type: 'set-point', point: [1, 1]}, '*')")
            await asyncio.sleep(1.0)
            assert rx.table.point_of(pid) == bytes([127, 127])   # not obeyed
            assert await embed_messages(page) == []              # nothing reached this page
    run(main())


def test_components_size_to_their_box_and_follow_reduced_motion() -> None:
    async def main() -> None:
        async with running_hub() as hub, chat_host() as host, chromium() as ctx:
            page = await open_chat(ctx, host, hub, "s", "Sol")
            await add_element(page, '<emolink-face point="0,0"></emolink-face>', 120)
            size_js = ("(() => { const c = document.querySelector('#probe emolink-face')"
                       ".shadowRoot.querySelector('canvas'); return [c.width, c.height]; })()")
            await asyncio.sleep(0.2)
            dpr = await page.evaluate("window.devicePixelRatio")
            assert await page.evaluate(size_js) == [round(120 * dpr)] * 2
            await page.evaluate("document.getElementById('probe').style.width = '200px'")
            await asyncio.sleep(0.3)
            assert await page.evaluate(size_js) == [round(200 * dpr), round(120 * dpr)]
            # One frame after a new point: gliding (part of the way), or with reduced motion
            # there at once.
            step_js = """async () => {
              const f = document.querySelector('#probe emolink-face');
              f.point = [0, 0];
              await new Promise((r) => setTimeout(r, 300));
              f.point = [1, 1];
              await new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)));
              return f.shown[0];
            }"""
            gliding = await page.evaluate(step_js)
            assert 0 < gliding < 0.9, gliding
            await page.emulate_media(reduced_motion="reduce")
            assert await page.evaluate(step_js) == 1
            assert page.emolink_errors == []
    run(main())


def test_a_silent_link_is_stalled_then_made_again_and_the_embed_tells_its_host() -> None:
    async def main() -> None:
        async with chat_host() as host, running_hub(embed_origins=[host]) as hub, \
                PausingProxy(hub.port) as proxy, Sender(hub.url, "st", "Mover") as mover, \
                chromium() as ctx:
            mover.set_point(0.0, 0.0)
            await mover.wait_connected()
            page = await open_chat(ctx, host, hub, "chat-room", "Host")
            # The grid embed, served through the proxy (so its websocket goes through it too),
            # watching for silence from the start (today's hub sends nothing in a still room).
            proxied = f"http://127.0.0.1:{proxy.port}"
            await frame_src(page, f"{proxied}/embed/grid?room=st&parent={host}&liveness=on"
                            "&stall-after=1&reconnect-after=2", proxied)
            await js_until(page, "window.embedMessages.some((m) => m.type === 'room' && "
                                 "m.participants === 1)", what="the grid sees Mover")
            (frame,) = [f for f in page.frames if "/embed/grid" in f.url]
            proxy.paused = True
            await js_until(page, "window.embedMessages.some((m) => m.type === 'stalled')",
                           timeout=3.0, what="'stalled' posted")
            status = await frame.evaluate(
                "document.getElementById('embedded').shadowRoot.querySelector('.status')"
                ".textContent")
            assert status.startswith("link stalled"), status
            await js_until(page, "window.embedMessages.filter((m) => m.type === 'state' && "
                                 "m.state === 'backoff').length === 1", timeout=3.0,
                           what="dropped after 2 s of silence")
            proxy.paused = False
            await js_until(page, "window.embedMessages.filter((m) => m.type === 'joined')"
                                 ".length === 2", what="joined again")
            assert proxy.connections >= 3           # the page, its module, the new socket ...
            states = [m["state"] for m in await embed_messages(page) if m["type"] == "state"]
            i = states.index("stalled")
            assert states[i - 1:i + 4] == ["joined", "stalled", "backoff", "connecting",
                                           "joined"], states
            assert page.emolink_errors == []
    run(main())
