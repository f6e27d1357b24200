"""Shared test helpers: an in-memory room harness, and a real hub on 127.0.0.1 port 0."""

from __future__ import annotations

import asyncio
import contextlib
import os
import select
import subprocess
import sys
import time
from collections.abc import AsyncIterator, Callable, Iterator
from typing import Any

from emolink.aio import LoopThread
from emolink.hub import Hub, HubConfig, Room
from emolink.model import EmotionModel
from emolink.protocol import Frame, Hello, HubMessage, parse_hub
from emolink.receiver.table import ParticipantTable

MODEL = EmotionModel.builtin()


def make_room(**kw: Any) -> Room:
    return Room("r", model_id=MODEL.id, model_data=MODEL.data, dims=2, epoch=1, tick_hz=20.0,
                **kw)


class MemoryViewer:
    """A viewer wired to a Room through memory: it parses what it is sent into a table."""

    def __init__(self, room: Room, key: str, now: float = 0.0) -> None:
        self.room, self.key = room, key
        self.table = ParticipantTable(2)
        self.messages: list[HubMessage] = []
        self.blocked = False
        for data in room.join(key, Hello("r", key, 2, MODEL.id), now):
            self.receive(data)

    def receive(self, data: bytes) -> None:
        msg = parse_hub(data, 2)
        self.messages.append(msg)
        if isinstance(msg, Frame):
            self.table.apply(msg, 0.0)

    def frames(self) -> list[Frame]:
        return [m for m in self.messages if isinstance(m, Frame)]


def tick(room: Room, viewers: list[MemoryViewer], now: float) -> list[Any]:
    """Run one tick, deliver its frames in memory; return the keys the room asked to close."""
    by_key = {v.key: v for v in viewers}
    out = room.tick(now, lambda k: by_key[k].blocked if k in by_key else False)
    for data, keys in out.sends:
        for k in keys:
            if k in by_key:
                by_key[k].receive(data)
    return out.close


@contextlib.asynccontextmanager
async def running_hub(**config: Any) -> AsyncIterator[Hub]:
    hub = Hub(HubConfig(host="127.0.0.1", port=0, **config))
    async with hub.running():
        yield hub


async def member(url: str, hello: Hello) -> tuple[Any, list[HubMessage]]:
    """A raw websocket connection that sent ``hello`` and is welcomed, and the list the hub's
    messages go into as they come (parsed)."""
    from websockets.asyncio.client import connect

    from emolink.protocol import Welcome

    ws = await connect(url, compression=None)
    await ws.send(hello.serialize())
    got: list[HubMessage] = []

    async def read() -> None:
        async for data in ws:
            assert isinstance(data, bytes)
            got.append(parse_hub(data, 2))
    asyncio.get_running_loop().create_task(read())
    await until(lambda: any(isinstance(m, Welcome) for m in got), what=f"{hello.name}'s WELCOME")
    return ws, got


def run(coro: Any, timeout: float = 60.0) -> None:
    """Run a test's coroutine on a fresh event loop, failing after ``timeout`` seconds."""
    asyncio.run(asyncio.wait_for(coro, timeout))


async def until(cond: Callable[[], bool], timeout: float = 5.0, what: str = "condition") -> float:
    """Poll ``cond`` every 10 ms; return the seconds it took; fail after ``timeout``."""
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"timed out waiting for {what}")
        await asyncio.sleep(0.01)
    return time.monotonic() - t0


BackgroundLoop = LoopThread


@contextlib.contextmanager
def xvfb(screen: str = "1400x900x24") -> Iterator[str]:
    """A fresh Xvfb for the block; yields its display name. Xvfb picks a free display number
    itself (``-displayfd``) and writes it once it accepts clients, so test processes running
    side by side never race for one."""
    read_end, write_end = os.pipe()
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(write_end), "-screen", "0", screen,
                             "-nolisten", "tcp"], pass_fds=(write_end,),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write_end)
    try:
        ready, _, _ = select.select([read_end], [], [], 20.0)
        number = os.read(read_end, 64).decode().strip() if ready else ""
        assert number.isdigit(), "Xvfb did not start"
        yield f":{number}"
    finally:
        os.close(read_end)
        proc.terminate()
        proc.wait(10)


class WindowApp:
    """An ``emolink`` window process (``python -m emolink ARGS``) on X display ``display``,
    read and driven as a user would: the lines it logs (``line_with``), keys and clicks through
    xdotool, and its window found by title (``window_id``). ``await start()`` first."""

    def __init__(self, display: str, *args: str) -> None:
        self.env = {**os.environ, "DISPLAY": display}
        self.args = args
        self.log: list[str] = []
        self.proc: asyncio.subprocess.Process | None = None

    async def start(self) -> asyncio.subprocess.Process:
        self.proc = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "emolink", *self.args, env=self.env,
            stderr=asyncio.subprocess.PIPE)
        return self.proc

    async def line_with(self, text: str, timeout: float = 30.0) -> str:
        """The first line logged (before or to come) holding ``text``; fails if it exits."""
        assert self.proc is not None and self.proc.stderr is not None
        stderr = self.proc.stderr

        async def read() -> str:
            while True:
                for seen in self.log:
                    if text in seen:
                        return seen
                raw = await stderr.readline()
                assert raw, "the window exited: " + "".join(self.log)
                self.log.append(raw.decode())
        return await asyncio.wait_for(read(), timeout)

    async def xdotool(self, *args: str) -> str:
        p = await asyncio.create_subprocess_exec("xdotool", *args, env=self.env,
                                                 stdout=asyncio.subprocess.PIPE)
        out, _ = await p.communicate()
        return out.decode().strip()

    async def window_id(self, title: str, timeout: float = 10.0) -> str:
        """The X window id of the visible window named ``title``."""
        deadline = time.monotonic() + timeout
        while not (found := await self.xdotool("search", "--onlyvisible", "--name", title)):
            assert time.monotonic() < deadline, f"no window {title!r}: " + "".join(self.log)
            await asyncio.sleep(0.2)
        return found.splitlines()[0]

    async def stop(self) -> None:
        """Kill the process if it is still running (a test's ``finally``)."""
        if self.proc is not None and self.proc.returncode is None:
            self.proc.kill()
            await self.proc.wait()
