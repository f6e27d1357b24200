"""The hub under attack, round four, on its links: viewers that never read but speak, what a
dropped connection leaves in the kernel, and what idle connections cost a tick. Real hubs on
127.0.0.1 port 0, raw sockets; every loop bounded in count and time."""

from __future__ import annotations

import asyncio
import contextlib
import socket
import time
from typing import Any

from benchmarks.hostile import UPGRADE, frame, hub_messages
from benchmarks.rawclient import RawPeer, open_peers, point_frame
from emolink.hub.link import LinkMeter, LinkSample
from emolink.hub.room import Room
from emolink.protocol import ROLE_SEND, ROLE_VIEW, CloseCode, Hello, HelloOptions

from .helpers import make_room, run, running_hub, until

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


def hub_sockets(port: int, peer_port: int | None = None, state: str | None = None
                ) -> list[str]:
    """The hub's sockets on ``port`` (to ``peer_port``, in ``state``), as ``ss -tan`` lists
    them; from /proc/net/tcp where there is no ``ss``."""
    import shutil
    import subprocess

    if shutil.which("ss"):
        query = f"( sport = :{port} )" if peer_port is None else \
            f"( sport = :{port} and dport = :{peer_port} )"
        out = subprocess.run(["ss", "-tanH", *(["state", state] if state else []), query],
                             capture_output=True, text=True, timeout=10).stdout
        return [line for line in out.splitlines() if line.strip()]
    codes = {"fin-wait-1": "04"}
    found = []
    with open("/proc/net/tcp") as f:
        for line in f.read().splitlines()[1:]:
            fields = line.split()
            local, remote, st = fields[1], fields[2], fields[3]
            if int(local.rsplit(":", 1)[1], 16) != port:
                continue
            if peer_port is not None and int(remote.rsplit(":", 1)[1], 16) != peer_port:
                continue
            if state is None or codes.get(state) == st:
                found.append(line)
    return found


def fin_wait1(port: int) -> list[str]:
    """The hub's sockets on ``port`` in FIN-WAIT-1: what the kernel keeps sending after the
    hub let the socket go."""
    return hub_sockets(port, state="fin-wait-1")


def sockets_to(port: int, peer_port: int) -> list[str]:
    """Every socket of the hub's ``port`` to the client's ``peer_port``, in any state."""
    return hub_sockets(port, peer_port)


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


# -- attack 12: what idle connections cost a tick ------------------------------------------------


def idle_room(viewers: int, senders: int = 0, **kw: Any) -> Room:
    """A room whose viewers and send-only clients all joined at t=0, and then nothing."""
    room = make_room(**kw)
    for c in range(viewers):
        room.join(c, Hello("r", f"v{c}", ROLE_VIEW), 0.0)
    for c in range(viewers, viewers + senders):
        room.join(c, Hello("r", f"s{c}", ROLE_SEND), 0.0)
    return room


def test_an_idle_tick_looks_only_at_viewers_with_something_due() -> None:
    """1000 idle viewers: a tick asked every viewer's backlog (``blocked``) every tick, 20,000
    questions a second for nothing; a viewer is asked only when it has something to send (here,
    its heartbeat: about once a second), and still hears something every second."""
    room = idle_room(1000)
    asked: list[int] = []
    heard: dict[int, list[float]] = {c: [] for c in range(1000)}
    for k in range(1, 101):                       # 5 s at 20 Hz
        now = k * 0.05
        out = room.tick(now, lambda c: asked.append(c) is not None)
        for _, conns in out.sends:
            for c in conns:
                heard[c].append(now)
    assert len(asked) <= 1000 * 5 * 1.2, len(asked)         # ~one look a second each
    for c, times in heard.items():
        gaps = [b - a for a, b in zip([0.0, *times], times, strict=False)]
        assert len(times) >= 4 and max(gaps) <= 1.0 + 1e-9, (c, times)


def test_heartbeats_and_status_are_spread_over_the_ticks_of_a_second() -> None:
    """2000 viewers and 2000 send-only clients that joined in one tick heard their heartbeats
    in one tick, every second: 4000 writes in one tick. They are spread over the second, each
    still once a second. (Whole-room viewers: past the full-view limit they would get the
    summary instead, whose first tick sends more.)"""
    room = idle_room(2000, senders=2000, full_view_limit=2000)
    per_tick: list[int] = []
    got: dict[int, int] = {}
    for k in range(1, 81):                        # 4 s
        out = room.tick(k * 0.05, lambda c: False)
        n = 0
        for _, conns in out.sends:
            n += len(conns)
            for c in conns:
                got[c] = got.get(c, 0) + 1
        if k > 20:
            per_tick.append(n)
    assert max(per_tick) <= 4000 // 10 + 50, max(per_tick)
    assert len(got) == 4000 and all(3 <= n <= 5 for n in got.values()), sorted(got.values())[:5]


def test_a_blocked_idle_viewer_is_still_found_and_dropped_when_its_link_is_dead() -> None:
    """Looking at idle viewers less often must not lose a stuck one: blocked when its heartbeat
    is due, then looked at every tick, and dropped after its patience."""
    room = make_room(slow_close=2.0)
    for c in range(100):
        room.join(c, Hello("r", f"v{c}", ROLE_VIEW), 0.0)
    closed: dict[int, float] = {}
    for k in range(1, 141):                      # 7 s; viewer 7's link dies at 1 s
        now = k * 0.05
        out = room.tick(now, lambda c, now=now: c == 7 and now > 1.0, lambda c: False)
        for c in out.close:
            closed.setdefault(c, now)
    assert list(closed) == [7] and closed[7] <= 1.0 + 1.0 + 2.0 + 0.1, closed


def test_idle_viewers_links_are_not_read_twice_a_second() -> None:
    """The sweep read every viewer's link (TCP_INFO) twice a second, idle or not; a link with
    nothing in flight and little written since its last reading is left alone."""
    from emolink.hub.shell import Conn

    reads: list[int] = []
    real = Conn.sample_link

    def counting(self: Conn, now: float) -> None:
        reads.append(self.id)
        real(self, now)

    async def main() -> None:
        Conn.sample_link = counting               # type: ignore[method-assign]
        try:
            async with running_hub() as hub:
                socks = [await raw_viewer(hub.port, "idle", f"v{i}", 65536) for i in range(30)]
                await until(lambda: len(hub.rooms.get("idle", make_room()).viewers) == 30,
                            what="the viewers joined")
                await asyncio.sleep(1.0)
                before = len(reads)
                await asyncio.sleep(3.0)          # 6 sweeps
                assert len(reads) - before <= 30, len(reads) - before   # was 180
                for s in socks:
                    s.close()
        finally:
            Conn.sample_link = real               # type: ignore[method-assign]
    run(main(), 30)


def test_a_slow_reader_closed_by_a_drain_still_gets_its_close_frame() -> None:
    """The reset at the close timeout is for a peer that takes nothing: a viewer that reads
    3 KB/s has seconds of its snapshot (120 names of 64 bytes) and frames queued in front of
    its 1012, and gets it (its close waits while it acknowledges bytes, up to a few timeouts;
    it was cut at 2 s, the close frame with the rest of our buffer)."""
    async def main() -> None:
        async with running_hub(socket_send_buffer=4096) as hub:
            senders = await open_peers("127.0.0.1", hub.port, 120, "r", ROLE_SEND, None,
                                       "s" * 58)
            for k, p in enumerate(senders):
                p.send(point_frame(bytes((k, 7))))
            try:
                slow = await raw_viewer(hub.port, "r", "slow", 2048)
                await until(lambda: "r" in hub.rooms and len(hub.rooms["r"].viewers) == 1,
                            what="the viewer joined")
                conn = hub.connections[next(iter(hub.rooms["r"].viewers))]
                reader = asyncio.ensure_future(reading(slow, 3000, 20.0))
                await asyncio.sleep(0.5)
                assert conn._queued() > 6000, conn._queued()
                assert conn.restart()                  # the drain's 1012
                data = await reader
                _, close = hub_messages(data[data.find(b"\r\n\r\n") + 4:])
                assert close == CloseCode.SERVICE_RESTART, (close, len(data))
                slow.close()
            finally:
                for p in senders:
                    if p.transport is not None:
                        p.transport.abort()
    run(main(), 60)
