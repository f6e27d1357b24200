"""The picture of the example chat in the README: a hub, the chat's own server on another port,
three Python senders with messages, one browser tab of a fourth person; headless Chromium.

    python examples/chat/screenshot.py docs/example-chat.png
"""

from __future__ import annotations

import asyncio
import json
import sys
import threading
import urllib.request
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
sys.path[:0] = [str(ROOT), str(HERE)]

from server import make_server  # noqa: E402

from benchmarks.browser import chromium  # noqa: E402
from emolink.hub import Hub, HubConfig  # noqa: E402
from emolink.sender import Sender  # noqa: E402

PEOPLE = {"Ben": (0.9, 0.8), "Cleo": (-0.8, -0.7), "Dara": (-0.7, 0.9)}
MESSAGES = [("Ben", "That proof finally clicked, thanks!"),
            ("Cleo", "I'm lost since the second lemma..."),
            ("Dara", "Wait, why is the sum finite?"),
            ("Aiko", "Cleo, want to go over it after class?")]


def post(origin: str, name: str, text: str) -> None:
    request = urllib.request.Request(f"{origin}/messages", method="POST",
                                     data=json.dumps({"name": name, "text": text}).encode(),
                                     headers={"Content-Type": "application/json"})
    urllib.request.urlopen(request, timeout=5).read()


async def shoot(out: Path) -> None:
    chat = make_server("127.0.0.1", 0)
    threading.Thread(target=chat.serve_forever, daemon=True).start()
    origin = f"http://127.0.0.1:{chat.server_address[1]}"
    hub = Hub(HubConfig(host="127.0.0.1", port=0))
    async with hub.running(), chromium() as ctx:
        senders = [Sender(f"ws://127.0.0.1:{hub.port}", "maths-2", name) for name in PEOPLE]
        for s, point in zip(senders, PEOPLE.values(), strict=True):
            s.set_point(*point)
            await s.__aenter__()
            await s.wait_connected()
        for name, text in MESSAGES:
            post(origin, name, text)
        page = await ctx.new_page()
        await page.set_viewport_size({"width": 1000, "height": 620})
        await page.goto(f"{origin}/?hub=http://127.0.0.1:{hub.port}&room=maths-2&name=Aiko")
        await page.wait_for_function("window.chat && window.chat.shown === 4 && "
                                     "window.chat.receiver.participants().length === 4")
        box = await page.evaluate("(() => { const r = window.chat.map.getBoundingClientRect();"
                                  " return [r.left, r.top, r.width, r.height]; })()")
        await page.mouse.click(box[0] + 0.62 * box[2], box[1] + 0.38 * box[3])
        await asyncio.sleep(1.5)
        out.parent.mkdir(parents=True, exist_ok=True)
        await page.screenshot(path=str(out))
        for s in senders:
            await s.__aexit__(None, None, None)
    chat.shutdown()


if __name__ == "__main__":
    asyncio.run(shoot(Path(sys.argv[1] if len(sys.argv) > 1 else "example-chat.png")))
