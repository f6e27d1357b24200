"""A browser student keeps their seat (issue 28): the map page, the module and the embed ask for
a resume secret and present it on reconnect, in real headless Chromium against a real hub, with
a Python Receiver watching the room: through a link that stalls 20 s, a reload inside the
grace, a second tab of the same class link, and a seat taken over with the tab's secret."""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import urlencode

from websockets.asyncio.client import connect

from benchmarks.browser import chromium
from emolink.hub import Hub
from emolink.hub.auth import mint_class_token, mint_token
from emolink.protocol import (
    ROLE_SEND,
    Frame,
    Hello,
    HelloOptions,
    Welcome,
    parse_client,
    parse_hub,
)
from emolink.receiver import Receiver

from .helpers import running_hub, until
from .test_client_life import PausableProxy
from .test_web_browser import SECRET, js_until, open_page, run

STALL_S = 20.0


@dataclass
class Watched:
    """What a viewer of the room saw: every leave and join, and its table."""

    rx: Receiver
    leaves: list[int] = field(default_factory=list)
    joins: list[tuple[int, str]] = field(default_factory=list)

    def frame(self, f: Frame, now: float) -> None:
        self.leaves.extend(f.leaves)
        self.joins.extend(f.joins)


@contextlib.asynccontextmanager
async def watching(hub: Hub, room: str, private: bool = True) -> AsyncIterator[Watched]:
    host = mint_token(SECRET, room, "teacher", "host") if private else None
    seen: Watched | None = None
    rx = Receiver(hub.url, room, token=host, on_frame=lambda f, now: seen and seen.frame(f, now))
    seen = Watched(rx)
    async with rx:
        await rx.wait_connected()
        yield seen


def class_link(port: int, room: str, name: str) -> str:
    token = mint_class_token(SECRET, room, 30)
    return f"http://127.0.0.1:{port}/?{urlencode({'room': room, 'token': token, 'name': name})}"


class Frames:
    """The page's websocket frames, both ways, parsed (the test reads the secrets from them)."""

    def __init__(self, page: Any) -> None:
        self.sent: list[Any] = []
        self.received: list[Any] = []
        page.on("websocket", self.socket)

    def socket(self, ws: Any) -> None:
        ws.on("framesent", lambda p: self.sent.append(parse_client(p)))
        ws.on("framereceived", lambda p: self.received.append(parse_hub(p, 2)))

    def welcomes(self) -> list[Welcome]:
        return [m for m in self.received if isinstance(m, Welcome)]

    def hellos(self) -> list[Hello]:
        return [m for m in self.sent if isinstance(m, Hello)]


async def storage(page: Any) -> dict[str, Any]:
    return dict(await page.evaluate("""() => ({
      session: Object.keys(sessionStorage), local: localStorage.length, cookie: document.cookie,
      url: location.href, visible: document.visibilityState })"""))


def test_a_student_keeps_their_id_through_a_20_s_stall() -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub, PausableProxy(hub.port) as proxy, \
                watching(hub, "7b") as seen, chromium() as ctx:
            port = proxy.server.sockets[0].getsockname()[1] if proxy.server else 0
            page = await open_page(ctx, class_link(port, "7b", "Aiko"), 390, 844)
            await js_until(page, "window.emolinkMap.state === 'joined'", what="joined")
            pid = await page.evaluate("window.emolinkMap.participantId")
            await until(lambda: seen.rx.table.names == ["Aiko"], what="Aiko in the room")
            connects = await page.evaluate("window.emolinkMap.connects")
            joins = len(seen.joins)
            await page.evaluate("""(() => {
              const el = document.getElementById('status');
              window.seen = [];
              new MutationObserver(() => window.seen.push(el.textContent))
                .observe(el, { childList: true, characterData: true, subtree: true });
            })()""")
            proxy.pause()                      # a tunnel: nothing either way, sockets open
            t0 = time.monotonic()
            await asyncio.sleep(STALL_S)
            assert seen.rx.table.names == ["Aiko"]            # held, stale: never gone
            proxy.resume()
            await js_until(page, "window.emolinkMap.state === 'joined'", timeout=15,
                           what="back")
            back = time.monotonic() - t0 - STALL_S
            assert await page.evaluate("window.emolinkMap.participantId") == pid
            assert await page.evaluate("window.emolinkMap.resumes") == 1
            tries = await page.evaluate("window.emolinkMap.connects") - connects
            table = seen.rx.table
            await until(lambda: not table.stale[table.row_of[pid]], timeout=5,
                        what="Aiko's point again (no longer stale)")
            await asyncio.sleep(1.0)
            said = [w for w in ("connected", "link stalled", "reconnecting", "connecting...")
                    if any(w in t for t in await page.evaluate("window.seen"))]
            print(f"\n20 s stall: the page said {said}, {tries} attempts, back {back:.1f} s "
                  "after the link came back, the same id")
            assert said == ["connected", "link stalled", "reconnecting", "connecting..."], said
            assert pid not in seen.leaves and seen.joins[joins:] == []   # no leave, no join
            assert table.names == ["Aiko"] and table.ids[:table.n].tolist() == [pid]
            assert page.emolink_errors == []
    run(main(), timeout=120)


def test_a_reload_inside_the_grace_keeps_the_seat_and_the_secret_stays_in_the_tab() -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub, watching(hub, "7b") as seen, \
                chromium() as ctx:
            page = await ctx.new_page()
            frames = Frames(page)
            logs: list[str] = []
            page.on("console", lambda m: logs.append(m.text))
            page.emolink_errors = []
            page.on("pageerror", lambda e: page.emolink_errors.append(str(e)))
            await page.goto(class_link(hub.port, "7b", "Aiko"))
            await js_until(page, "window.emolinkMap.state === 'joined'", what="joined")
            pid = await page.evaluate("window.emolinkMap.participantId")
            await until(lambda: seen.rx.table.names == ["Aiko"], what="Aiko in the room")
            (first,) = frames.welcomes()
            assert first.options is not None and first.options.resume is not None
            assert frames.hellos()[0].options == HelloOptions(resume=None)   # asks
            shown = await storage(page)
            assert shown["visible"] == "visible"
            assert not [k for k in shown["session"] if k.startswith("emolink.seat")]
            t0 = time.monotonic()
            await page.reload()
            await js_until(page, "window.emolinkMap.state === 'joined'", what="joined again")
            took = time.monotonic() - t0
            assert await page.evaluate("window.emolinkMap.participantId") == pid
            assert await page.evaluate("window.emolinkMap.resumes") == 1
            # The reloaded page presented the secret of the WELCOME before the reload.
            assert frames.hellos()[1].options == HelloOptions(resume=first.options.resume)
            second = frames.welcomes()[1]
            assert second.participant_id == pid and second.options is not None
            assert second.options.resumed and second.options.resume != first.options.resume
            await asyncio.sleep(1.0)
            print(f"\nreload: the same id {pid}, joined again {took:.2f} s after the reload")
            assert pid not in seen.leaves and seen.rx.table.names == ["Aiko"]
            # Never in a URL, a log, localStorage or a cookie; sessionStorage only while the
            # page is away (the reload read it and took it out).
            after = await storage(page)
            assert after["local"] == 0 and after["cookie"] == ""
            assert not [k for k in after["session"] if k.startswith("emolink.seat")]
            for secret in (first.options.resume, second.options.resume):
                for text in [after["url"], *logs]:
                    assert secret.hex() not in text
            assert page.emolink_errors == []
    run(main(), timeout=90)


def test_a_second_tab_of_the_class_link_never_shares_the_seat_and_says_why() -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub, watching(hub, "7b") as seen, \
                chromium() as ctx:
            link = class_link(hub.port, "7b", "Aiko")
            first = await open_page(ctx, link)
            await js_until(first, "window.emolinkMap.state === 'joined'", what="joined")
            pid = await first.evaluate("window.emolinkMap.participantId")
            connects = await first.evaluate("window.emolinkMap.connects")
            # window.open copies the opener's sessionStorage into the new tab, as "duplicate
            # tab" does: the secret must not be there while the page is on screen.
            async with ctx.expect_page() as opened:
                await first.evaluate("window.open(location.href)")
            dup = await opened.value
            dup.emolink_errors = []
            await js_until(dup, "window.emolinkMap && window.emolinkMap.state === 'refused'",
                           what="the duplicate refused")
            other = await open_page(ctx, link)                  # a second tab, typed again
            await js_until(other, "window.emolinkMap.state === 'refused'", what="refused")
            for tab in (dup, other):
                banner = await tab.text_content("#banner") or ""
                assert "already has that name" in banner, banner
                assert "type another" in banner and "token" not in banner, banner
            await asyncio.sleep(1.0)
            assert await first.evaluate("window.emolinkMap.state") == "joined"
            assert await first.evaluate("window.emolinkMap.participantId") == pid
            assert await first.evaluate("window.emolinkMap.connects") == connects
            assert seen.rx.table.names == ["Aiko"] and pid not in seen.leaves
    run(main(), timeout=90)


def test_a_tab_whose_seat_is_taken_with_its_secret_stops_and_says_so() -> None:
    """Another connection presents this tab's secret (a tab duplicated while hidden carries
    it): the hub moves the seat and closes the tab's connection "resumed on a newer
    connection"; the tab stops instead of joining again as a second participant."""
    async def main() -> None:
        async with running_hub() as hub, watching(hub, "r", private=False) as seen, \
                chromium() as ctx:
            page = await ctx.new_page()
            frames = Frames(page)
            await page.goto(f"http://127.0.0.1:{hub.port}/?room=r&name=Aiko")
            await js_until(page, "window.emolinkMap.state === 'joined'", what="joined")
            pid = await page.evaluate("window.emolinkMap.participantId")
            (welcome,) = frames.welcomes()
            assert welcome.options is not None and welcome.options.resume is not None
            async with connect(hub.url) as ws:
                await ws.send(Hello("r", "Aiko", ROLE_SEND, options=HelloOptions(
                    resume=welcome.options.resume)).serialize())
                took = parse_hub(await ws.recv())      # type: ignore[arg-type]
                assert isinstance(took, Welcome) and took.participant_id == pid
                await js_until(page, "window.emolinkMap.state === 'refused'", what="stops")
                connects = await page.evaluate("window.emolinkMap.connects")
                await asyncio.sleep(1.5)
                assert await page.evaluate("window.emolinkMap.connects") == connects == 1
                assert "open in another tab" in (await page.text_content("#banner") or "")
                assert seen.rx.table.names == ["Aiko"] and pid not in seen.leaves
    run(main(), timeout=60)


def test_the_embed_keeps_its_participant_through_a_stall_and_tells_its_host() -> None:
    async def main() -> None:
        from .test_web_embed import chat_host, embed_messages, frame_src, open_chat

        async with chat_host() as host, running_hub(embed_origins=[host]) as hub, \
                PausableProxy(hub.port) as proxy, watching(hub, "e", private=False) as seen, \
                chromium() as ctx:
            port = proxy.server.sockets[0].getsockname()[1] if proxy.server else 0
            page = await open_chat(ctx, host, hub, "chat-room", "Host")
            proxied = f"http://127.0.0.1:{port}"
            await frame_src(page, f"{proxied}/embed/map?room=e&name=Framed&parent={host}", proxied)
            await js_until(page, "window.embedMessages.some((m) => m.type === 'joined')",
                           what="the embed joins")
            (joined,) = [m for m in await embed_messages(page) if m["type"] == "joined"]
            pid = joined["participantId"]
            assert joined["resumed"] is False
            await until(lambda: seen.rx.table.names == ["Framed"], what="Framed in the room")
            proxy.pause()
            await js_until(page, "window.embedMessages.some((m) => m.type === 'state' && "
                                 "m.state === 'backoff')", timeout=8, what="dropped")
            await asyncio.sleep(2.0)
            proxy.resume()
            await js_until(page, "window.embedMessages.filter((m) => m.type === 'joined')"
                                 ".length === 2", timeout=15, what="joined again")
            again = [m for m in await embed_messages(page) if m["type"] == "joined"][1]
            assert again["participantId"] == pid and again["resumed"] is True
            await asyncio.sleep(0.5)
            assert pid not in seen.leaves and seen.rx.table.names == ["Framed"]
            assert page.emolink_errors == []
    run(main(), timeout=90)
