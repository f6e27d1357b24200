"""The real windows on a real X display (Xvfb), driven by xdotool like a person would."""

from __future__ import annotations

import asyncio
import contextlib
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator

import numpy as np
import pytest

from emolink.protocol import quantise
from emolink.receiver import Receiver
from emolink.sender import Sender
from emolink.sender.map_window import MAP_SIZE, MAP_X, MAP_Y

from .helpers import until, xvfb


@pytest.fixture()
def display() -> Iterator[str]:
    """A fresh Xvfb on a display of its own."""
    assert shutil.which("Xvfb") and shutil.which("xdotool"), \
        "scripts/test installs xvfb and xdotool"
    with xvfb() as name:
        yield name


def xdotool(display: str, *args: str) -> str:
    return subprocess.run(["xdotool", *args], env={**os.environ, "DISPLAY": display},
                          capture_output=True, text=True, timeout=20).stdout.strip()


def find_window(display: str, name: str, app: subprocess.Popen[str],
                timeout: float = 20.0) -> str:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if app.poll() is not None:
            raise AssertionError(f"the window's program exited on {display} "
                                 f"({os.listdir('/tmp/.X11-unix')}): {app.communicate()[1]}")
        wid = xdotool(display, "search", "--onlyvisible", "--name", name)
        if wid:
            return wid.splitlines()[0]
        time.sleep(0.2)
    raise AssertionError(f"no window named {name!r}")


def press_until_exit(display: str, app: subprocess.Popen[str], *windows: str) -> int:
    """Press Escape in each window (again, if a press is missed) until the program exits."""
    for _ in range(10):
        for wid in windows:
            xdotool(display, "key", "--window", wid, "Escape")
        try:
            return app.wait(3)
        except subprocess.TimeoutExpired:
            continue
    raise AssertionError("the program did not exit on Escape")


def start_hub() -> tuple[subprocess.Popen[str], str]:
    hub = subprocess.Popen([sys.executable, "-m", "emolink", "hub", "--port", "0", "--quiet"],
                           stdout=subprocess.PIPE, text=True)
    assert hub.stdout is not None
    return hub, hub.stdout.readline().split()[4]


def test_map_window_sends_what_a_person_clicks(display: str) -> None:
    hub, url = start_hub()
    env = {**os.environ, "DISPLAY": display}
    app = subprocess.Popen([sys.executable, "-m", "emolink", "map", "--url", url, "--room", "r",
                            "--name", "clicker"], env=env, stderr=subprocess.PIPE, text=True)
    try:
        wid = find_window(display, "emolink map", app)

        async def watch() -> None:
            async with Receiver(url, "r") as r:
                await until(lambda: "clicker" in r.table.names, timeout=15)
                pid = int(r.table.ids[r.table.names.index("clicker")])
                # X11 y grows downward: just past the map's top left corner is surprise (-1, 1).
                for _ in range(20):       # the window may still be mapping: click till it takes
                    xdotool(display, "mousemove", "--window", wid, str(MAP_X - 3),
                            str(560 - MAP_Y - MAP_SIZE - 3), "click", "1")
                    with contextlib.suppress(AssertionError):
                        await until(lambda: r.table.point_of(pid) == quantise([-1, 1]),
                                    timeout=0.5)
                        break
                assert r.table.point_of(pid) == quantise([-1, 1]), "the click did not arrive"
                xdotool(display, "key", "--window", wid, "3")         # anger
                await until(lambda: r.table.point_of(pid) == quantise([1, -1]), timeout=10,
                            what="the key's point")
        asyncio.run(asyncio.wait_for(watch(), 60))
        assert press_until_exit(display, app, wid) == 0
    finally:
        app.kill()
        hub.terminate()
        hub.wait(10)


def test_grid_window_draws_the_room(display: str) -> None:
    from PIL import ImageGrab

    hub, url = start_hub()
    env = {**os.environ, "DISPLAY": display}
    app = subprocess.Popen([sys.executable, "-m", "emolink", "view", "--url", url, "--room", "r"],
                           env=env, stderr=subprocess.PIPE, text=True)
    try:
        async def main() -> str:
            async with Sender(url, "r", "Aiko") as s:
                await s.wait_connected()
                s.set_point(1, 1)
                wid = find_window(display, "emolink - r", app)
                skin = 0.0
                for _ in range(50):
                    await asyncio.sleep(0.2)
                    img = np.asarray(ImageGrab.grab(xdisplay=display).convert("RGB"))
                    img = img[:720, :1280].astype(int)
                    r, g, b = img[..., 0], img[..., 1], img[..., 2]
                    skin = float(((r > 150) & (g > 0.65 * r) & (b < 0.6 * g)).mean())
                    if skin > 0.05:
                        break
                assert skin > 0.05, "no face on the screen"
                return wid
        wid = asyncio.run(asyncio.wait_for(main(), 60))
        assert press_until_exit(display, app, wid) == 0
    finally:
        app.kill()
        hub.terminate()
        hub.wait(10)


def test_demo_opens_the_grid_and_the_map(display: str) -> None:
    from PIL import ImageGrab

    env = {**os.environ, "DISPLAY": display}
    app = subprocess.Popen([sys.executable, "-m", "emolink", "demo", "--participants", "4"],
                           env=env, stderr=subprocess.PIPE, text=True)
    try:
        grid = find_window(display, "emolink - demo", app)
        mapw = find_window(display, "emolink map - you", app)
        skin = 0.0
        for _ in range(50):
            time.sleep(0.2)
            img = np.asarray(ImageGrab.grab(xdisplay=display).convert("RGB")).astype(int)
            r, g, b = img[..., 0], img[..., 1], img[..., 2]
            skin = float(((r > 150) & (g > 0.65 * r) & (b < 0.6 * g)).mean())
            if skin > 0.05:
                break
        assert skin > 0.05, "no faces on the screen"
        assert press_until_exit(display, app, mapw, grid) == 0
    finally:
        app.kill()


def test_grid_window_draws_a_still_room_only_when_it_changes(display: str) -> None:
    hub, url = start_hub()
    env = {**os.environ, "DISPLAY": display}
    app = subprocess.Popen([sys.executable, "-m", "emolink", "view", "--url", url, "--room", "r",
                            "-v"], env=env, stderr=subprocess.PIPE, text=True)
    try:
        async def main() -> str:
            senders = [Sender(url, "r", n) for n in ("Aiko", "Ben", "Chloe")]
            for s in senders:
                s.start()
                await s.wait_connected()
                s.set_point(0.5, 0.5)
            wid = find_window(display, "emolink - r", app)
            await asyncio.sleep(5.0)           # a still room: at 30 Hz, 150 frames if redrawn
            for s in senders:
                await s.close()
            return wid
        wid = asyncio.run(asyncio.wait_for(main(), 60))
        assert press_until_exit(display, app, wid) == 0
        _, err = app.communicate(timeout=10)
        line = next(ln for ln in err.splitlines() if "drew" in ln and "frames in" in ln)
        drawn = int(line.split("drew ")[1].split()[0])
        # Joins, the status line's rates settling, the leaves: a handful of frames, not 150+.
        assert 1 <= drawn <= 30, line
    finally:
        app.kill()
        hub.terminate()
        hub.wait(10)


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_both_windows_stop_on_a_signal_when_started_in_the_background(display: str,
                                                                      sig: str) -> None:
    """As a shell starts ``emolink view &``: SIGINT ignored. Either signal closes the window,
    the program leaving the room and exiting 0 (SIGINT did nothing, SIGTERM killed it: -15)."""
    import signal

    hub, url = start_hub()
    env = {**os.environ, "DISPLAY": display}

    def background(*args: str) -> subprocess.Popen[str]:
        return subprocess.Popen([sys.executable, "-X", "faulthandler", "-m", "emolink", *args,
                                 "--url", url,
                                 "--room", "r"], env=env, stderr=subprocess.PIPE, text=True,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    apps = {"emolink - r": background("view"),
            "emolink map": background("map", "--name", "Aiko")}
    try:
        for name, app in apps.items():
            find_window(display, name, app)
        async def joined() -> None:
            async with Receiver(url, "r") as rx:
                await rx.wait_connected()
                await until(lambda: rx.table.names == ["Aiko"], timeout=20, what="the map")
        asyncio.run(joined())
        for app in apps.values():
            app.send_signal(getattr(signal, sig))
        for name, app in apps.items():
            try:
                code = app.wait(15)
            except subprocess.TimeoutExpired:
                app.send_signal(signal.SIGABRT)       # faulthandler: where it was
                raise AssertionError(f"{name} did not stop on {sig}: "
                                     f"{app.communicate(timeout=10)[1]}") from None
            assert code == 0, (name, code, app.stderr.read() if app.stderr else "")
            assert not xdotool(display, "search", "--onlyvisible", "--name", name)
    finally:
        for app in apps.values():
            app.kill()
        hub.terminate()
        hub.wait(10)
