"""The hub under attack, round four, on its links: viewers that never read but speak, what a
dropped connection leaves in the kernel, and what idle connections cost a tick. Real hubs on
127.0.0.1 port 0, raw sockets; every loop bounded in count and time."""

from __future__ import annotations

import asyncio
import contextlib
import socket
import time

from benchmarks.hostile import UPGRADE, frame, hub_messages
from benchmarks.rawclient import RawPeer, open_peers, point_frame
from emolink.hub.link import LinkMeter, LinkSample
from emolink.protocol import ROLE_SEND, ROLE_VIEW, CloseCode, Hello, HelloOptions

from .helpers import run, running_hub, until

PONG = frame(b"hi", opcode=10)          # an unsolicited 2-byte pong (RFC 6455 5.5.3)


async def busy_room(port: int, room: str, n: int = 20) -> tuple[list[RawPeer], asyncio.Task[None]]:
    """``n`` raw senders whose points move every 50 ms (about 2 KB/s of frames to a viewer),
    until the task is cancelled."""
    peers = await open_peers("127.0.0.1", port, n, room, ROLE_SEND, None, "s")

    async def move() -> None:
        k = 0
        while True:
            k += 1
            for i, p in enumerate(peers):
                p.send(point_frame(bytes(((k + i) % 250, (k * 3 + i) % 250))))
            await asyncio.sleep(0.05)
    return peers, asyncio.ensure_future(move())


async def raw_viewer(port: int, room: str, name: str, rcvbuf: int) -> socket.socket:
    """A viewer on a raw socket with a small receive buffer; it reads nothing yet."""
    loop = asyncio.get_running_loop()
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    s.setblocking(False)
    await loop.sock_connect(s, ("127.0.0.1", port))
    await loop.sock_sendall(s, UPGRADE + frame(Hello(room, name, ROLE_VIEW).serialize()))
    return s


async def ponging(s: socket.socket, every: float, seconds: float) -> None:
    """Never read; send an unsolicited pong every ``every`` s, for ``seconds`` or until the
    hub cuts the connection."""
    loop = asyncio.get_running_loop()
    end = time.monotonic() + seconds
    with contextlib.suppress(OSError):
        while time.monotonic() < end:
            await asyncio.wait_for(loop.sock_sendall(s, PONG), 1.0)
            await asyncio.sleep(every)


async def reading(s: socket.socket, rate_bps: int, seconds: float) -> bytes:
    """Take ``rate_bps`` bytes a second off ``s`` for ``seconds`` (or until it ends)."""
    loop = asyncio.get_running_loop()
    data = b""
    end = loop.time() + seconds
    while loop.time() < end:
        try:
            chunk = s.recv(max(1, rate_bps // 10))
            if not chunk:
                break
            data += chunk
        except BlockingIOError:
            pass
        except OSError:
            break
        await asyncio.sleep(0.1)
    return data


def test_viewers_that_never_read_but_pong_are_dropped_and_slow_readers_stay() -> None:
    """Attack 4: viewers whose receive window is shut and who send a pong every half second
    were never dropped (hearing from a peer counted as its link's progress). Only bytes the
    peer acknowledges count for a blocked viewer: they go like the silent ones, while a slow
    reader stays served: it takes 1.5 KB/s off a 2 KB receive buffer, so the hub's frames wait
    for it (it is paced) but its kernel acknowledges as it reads. (A reader whose window opens
    less often than the patience allows acknowledges nothing meanwhile: the hub cannot tell it
    from a stuck one.)"""
    async def main() -> None:
        async with running_hub(slow_close=2.0, socket_send_buffer=4096) as hub:
            senders, mover = await busy_room(hub.port, "r")
            try:
                stuck = [await raw_viewer(hub.port, "r", f"stuck{i}", 4096) for i in range(5)]
                slow = await raw_viewer(hub.port, "r", "slow", 2048)
                await until(lambda: "r" in hub.rooms and len(hub.rooms["r"].viewers) == 6,
                            what="the viewers joined")
                slow_conn = next(c for c in hub.rooms["r"].viewers
                                 if hub.connections[c].session.hello.name == "slow")  # type: ignore[union-attr]
                pongs = [asyncio.ensure_future(ponging(s, 0.5, 20.0)) for s in stuck]
                reader = asyncio.ensure_future(reading(slow, 1500, 14.0))
                t0 = time.monotonic()
                while hub.stats.closed_slow < 5 and time.monotonic() - t0 < 14.0:
                    await asyncio.sleep(0.1)
                took = time.monotonic() - t0
                assert hub.stats.closed_slow == 5, (hub.stats.closed_slow, took)
                assert took < 12.0, took              # blocked in ~1-3 s, then 2 s of patience
                assert slow_conn in hub.rooms["r"].viewers    # the slow reader is served ...
                got = await reader
                assert slow_conn in hub.rooms["r"].viewers    # ... all along
                assert len(hub_messages(got[got.find(b"\r\n\r\n") + 4:])[0]) >= 3
                for task in pongs:
                    task.cancel()
                for s in (*stuck, slow):
                    s.close()
            finally:
                mover.cancel()
                for p in senders:
                    if p.transport is not None:
                        p.transport.abort()
    run(main(), 60)


def _unused() -> None:                  # names kept for the tests that follow
    _ = CloseCode


def test_a_blocked_links_progress_is_what_it_acknowledges_not_what_it_says() -> None:
    """The meter fed samples: nothing acknowledged for 30 s with bytes waiting is no progress
    (``acking``), though the peer spoke 2 s ago (``progressing``, the keepalive's question)."""
    m = LinkMeter()
    m.sample(LinkSample(0.0, acked=1000, kernel=3000, unsent=2000))
    m.sample(LinkSample(30.0, acked=1000, kernel=3000, unsent=2000))
    assert m.progressing(30.0, heard=28.0, dead_after=10.0)
    assert not m.acking(30.0, dead_after=10.0)
    m.sample(LinkSample(30.5, acked=1100, kernel=2900, unsent=1900))   # it moved
    assert m.acking(31.0, dead_after=10.0)
    idle = LinkMeter()
    idle.sample(LinkSample(0.0, acked=1000, kernel=0))
    assert idle.acking(60.0, dead_after=10.0)           # nothing waits for it: not stuck


def fin_wait1(port: int) -> list[str]:
    """The hub's sockets on ``port`` in FIN-WAIT-1 (``ss``): what the kernel keeps sending
    after the hub let the socket go."""
    import subprocess

    out = subprocess.run(["ss", "-tanH", "state", "fin-wait-1", f"( sport = :{port} )"],
                         capture_output=True, text=True, timeout=10).stdout
    return [line for line in out.splitlines() if line.strip()]


def sockets_to(port: int, peer_port: int) -> list[str]:
    """Every socket of the hub's ``port`` to the client's ``peer_port``, in any state."""
    import subprocess

    out = subprocess.run(["ss", "-tanH", f"( sport = :{port} and dport = :{peer_port} )"],
                         capture_output=True, text=True, timeout=10).stdout
    return [line for line in out.splitlines() if line.strip()]


async def read_to_end(s: socket.socket, seconds: float) -> bytes:
    """Everything ``s`` gets until the hub's FIN or reset (or ``seconds``)."""
    loop = asyncio.get_running_loop()
    data = b""
    with contextlib.suppress(OSError, TimeoutError):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            chunk = await asyncio.wait_for(loop.sock_recv(s, 65536), end - time.monotonic())
            if not chunk:
                break
            data += chunk
    return data


def test_a_dropped_stuck_viewer_is_told_and_the_kernel_keeps_nothing_for_it() -> None:
    """Attack 13, in part: a stuck viewer was aborted with its backlog still in the kernel,
    which went on offering it to a shut window in FIN-WAIT-1 (minutes of probes), and a viewer
    that read again found no close frame, only the end of the stream. Now its close frame
    (4000, the link stalled) goes behind the backlog: one that reads within the close timeout
    gets it, and one that does not is reset, so no socket is left in FIN-WAIT-1."""
    async def main() -> None:
        async with running_hub(slow_close=1.0, socket_send_buffer=4096) as hub:
            senders, mover = await busy_room(hub.port, "r")
            try:
                told = await raw_viewer(hub.port, "r", "told", 4096)
                silent = await raw_viewer(hub.port, "r", "silent", 4096)
                silent_port = silent.getsockname()[1]
                await until(lambda: hub.stats.closed_slow >= 2, timeout=20,
                            what="both stuck viewers dropped")
                data = await read_to_end(told, 5.0)       # it reads again, at once
                _, close = hub_messages(data[data.find(b"\r\n\r\n") + 4:])
                assert close == CloseCode.STALLED, close
                await asyncio.sleep(2.0 + 1.5)            # the close timeout, and then some
                assert not fin_wait1(hub.port), fin_wait1(hub.port)
                assert not sockets_to(hub.port, silent_port), sockets_to(hub.port, silent_port)
                for s in (told, silent):
                    s.close()
            finally:
                mover.cancel()
                for p in senders:
                    if p.transport is not None:
                        p.transport.abort()
    run(main(), 60)


def test_a_connection_dropped_by_the_keepalive_is_told_why() -> None:
    """A sender that neither answers the keepalive ping nor says anything was aborted without
    a word; now it gets close 4000 (its seat is held for its resume secret, as before)."""
    async def main() -> None:
        async with running_hub(ping_interval=0.5, ping_timeout=0.5) as hub:
            loop = asyncio.get_running_loop()
            s = socket.socket()
            s.setblocking(False)
            await loop.sock_connect(s, ("127.0.0.1", hub.port))
            hello = Hello("k", "quiet", ROLE_SEND, options=HelloOptions(resume_asked=True))
            await loop.sock_sendall(s, UPGRADE + frame(hello.serialize()))
            data = await read_to_end(s, 10.0)            # it reads, and never answers a ping
            s.close()
            _, close = hub_messages(data[data.find(b"\r\n\r\n") + 4:])
            assert close == CloseCode.STALLED, close
            await until(lambda: bool(hub.rooms.get("k") and hub.rooms["k"].held),
                        what="the seat held")
    run(main(), 30)
