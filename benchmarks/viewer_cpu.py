"""The viewer process's CPU under Xvfb: what watching a room costs a weak laptop.

A real ``emolink view`` window on its own Xvfb display watches a hub on 127.0.0.1 fed by senders
in this process; the viewer's user + system CPU is read from /proc (Linux only, like Xvfb)
while the room is still, and while 3 of 30 participants move each second.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import random
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator

from emolink.hub import Hub, HubConfig
from emolink.sender import Sender
from emolink.sender.motion import WAYPOINTS
from emolink.simulate import cpu_seconds

# (participants, movers a second, target % of one core)
SCENARIOS = ((5, 0, 2.0), (30, 3, 10.0))
SETTLE_S = 3.0                 # after the window shows its room, before measuring


@contextlib.contextmanager
def xvfb() -> Iterator[str]:
    """A private Xvfb display for the length of the block."""
    if not (shutil.which("Xvfb") and shutil.which("xdotool")):
        raise RuntimeError("the viewer CPU benchmark needs Xvfb and xdotool (scripts/test "
                           "installs them)")
    number = next(n for n in range(900 + os.getpid() % 90, 10_000)
                  if not os.path.exists(f"/tmp/.X{n}-lock"))
    name = f":{number}"
    proc = subprocess.Popen(["Xvfb", name, "-screen", "0", "1400x900x24", "-nolisten", "tcp"],
                            stderr=subprocess.DEVNULL)
    try:
        for _ in range(200):
            if os.path.exists(f"/tmp/.X11-unix/X{number}"):
                break
            time.sleep(0.05)
        yield name
    finally:
        proc.terminate()
        proc.wait(10)


def wait_window(display: str, title: str, app: subprocess.Popen[bytes],
                timeout: float = 30.0) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if app.poll() is not None:
            raise RuntimeError("the viewer exited before its window showed")
        found = subprocess.run(["xdotool", "search", "--onlyvisible", "--name", title],
                               env={**os.environ, "DISPLAY": display}, capture_output=True,
                               text=True, timeout=10).stdout.strip()
        if found:
            return
        time.sleep(0.2)
    raise RuntimeError(f"no window named {title!r}")


async def scenario(display: str, n: int, movers: int, seconds: float) -> float:
    """% of one core the viewer process used over ``seconds`` of this room."""
    rng = random.Random(n)
    async with Hub(HubConfig(host="127.0.0.1", port=0)).running() as hub:
        senders = [Sender(hub.url, "bench", f"p{i:02d}") for i in range(n)]
        for s in senders:
            s.start()
        await asyncio.gather(*(s.wait_connected(15) for s in senders))
        for s in senders:
            s.set_point(*rng.choice(WAYPOINTS))
        app = subprocess.Popen([sys.executable, "-m", "emolink", "view", "--url", hub.url,
                                "--room", "bench"], env={**os.environ, "DISPLAY": display},
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            await asyncio.to_thread(wait_window, display, "emolink - bench", app)
            await asyncio.sleep(SETTLE_S)
            cpu0, t0 = cpu_seconds(app.pid), time.monotonic()
            while time.monotonic() - t0 < seconds:
                for s in rng.sample(senders, movers):
                    s.set_point(*rng.choice(WAYPOINTS))
                await asyncio.sleep(1.0)
            cpu = cpu_seconds(app.pid) - cpu0
            return 100.0 * cpu / (time.monotonic() - t0)
        finally:
            app.terminate()
            app.wait(10)
            await asyncio.gather(*(s.close() for s in senders))


def table(quick: bool) -> str:
    seconds = 3.0 if quick else 20.0
    rows = []
    with xvfb() as display:
        for n, movers, target in SCENARIOS:
            pct = asyncio.run(scenario(display, n, movers, seconds))
            room = "still" if movers == 0 else f"{movers} move each second"
            rows.append(f"| {n} | {room} | {pct:.1f} | <= {target:g} | "
                        f"{'yes' if pct <= target else '**no**'} |")
    return "\n".join([
        "## Viewer CPU",
        "",
        f"`emolink view` (1280x720 window) on Xvfb, software GL; the viewer process's user + "
        f"system CPU over {seconds:g} s, in % of one core (`benchmarks/viewer_cpu.py`). The "
        "window draws only when something changed: a frame arrived, a face is still gliding, "
        "the status line or the size changed.",
        "",
        "| participants | room | CPU % of a core | target | met |",
        "|---|---|---|---|---|",
        *rows,
    ])


if __name__ == "__main__":
    print(table("--quick" in sys.argv))
