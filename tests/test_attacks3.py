"""The hub under attack, round three: each test is a hole found from outside, shut at its root."""

from __future__ import annotations

import asyncio
import logging
import subprocess
import sys
import time

import pytest

from benchmarks.hostile import UPGRADE, errors_in, frame, hub_messages, read_all
from emolink.hub.auth import mint_token
from emolink.protocol import CloseCode, ErrorCode, Hello

from .helpers import run, running_hub

SECRET = "a-test-secret-that-is-long-enough-0123456789"


async def http(port: int, request: bytes, timeout: float = 3.0) -> bytes:
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    writer.write(request)
    data = b""
    try:
        while chunk := await asyncio.wait_for(reader.read(65536), timeout):
            data += chunk
    except (TimeoutError, ConnectionError):
        pass
    writer.close()
    return data


def test_a_header_given_twice_is_a_400_without_a_traceback(caplog: pytest.LogCaptureFixture
                                                          ) -> None:
    async def main() -> None:
        async with running_hub(metrics_token="t" * 20) as hub:
            for head in (b"If-None-Match: a\r\nIf-None-Match: b\r\n",
                         b"Authorization: Bearer x\r\nAuthorization: Bearer y\r\n"):
                for path in (b"/", b"/metrics"):
                    got = await http(hub.port, b"GET " + path + b" HTTP/1.1\r\nHost: x\r\n" +
                                     head + b"\r\n")
                    assert got.startswith(b"HTTP/1.1 400"), got[:60]
            # Pipelined GETs on one socket: the first is answered, the rest are not parsed.
            got = await http(hub.port, b"GET / HTTP/1.1\r\nHost: x\r\n\r\n" * 3)
            assert got.startswith(b"HTTP/1.1 200") and got.count(b"HTTP/1.1") == 1
    with caplog.at_level(logging.INFO):
        run(main())
    assert not [r for r in caplog.records if r.exc_info], "a client's request logged a traceback"


def test_token_takeovers_are_rate_limited_and_logged_at_most_once_a_second(
        caplog: pytest.LogCaptureFixture) -> None:
    tok = mint_token(SECRET, "c", "Aiko", "sender")

    async def join() -> tuple[list[int], int | None]:
        reader, writer = await asyncio.open_connection("127.0.0.1", hub_port[0])
        writer.write(UPGRADE + frame(Hello("c", "x", 1, token=tok).serialize()))
        await asyncio.sleep(0.01)
        return reader, writer   # type: ignore[return-value]

    hub_port = [0]

    async def main() -> None:
        async with running_hub(secret=SECRET) as hub:
            hub_port[0] = hub.port
            peers = [await join() for _ in range(30)]      # 30 takeovers in ~0.3 s
            await asyncio.sleep(0.3)
            refused = 0
            for reader, writer in peers:
                messages, close = hub_messages(await read_all(reader, 0.3))
                if ErrorCode.RATE in errors_in(messages):
                    refused += 1
                    assert close == CloseCode.POLICY
                writer.close()
            assert refused >= 25                           # a burst of 3, then 1 a second
    with caplog.at_level(logging.INFO, logger="emolink.hub"):
        run(main())
    lines = [r for r in caplog.records if "token reused" in r.getMessage()]
    assert 1 <= len(lines) <= 2


def test_no_token_reaches_the_log_even_at_debug_level() -> None:
    tok = mint_token(SECRET, "c", "Aiko", "sender")
    script = f"""
import asyncio, logging, sys
logging.basicConfig(level=logging.DEBUG, stream=sys.stderr)
from tests.helpers import running_hub
from emolink.sender import Sender
async def main():
    async with running_hub(secret={SECRET!r}) as hub:
        async with Sender(hub.url + "/?token={tok}", "c", "x", token={tok!r}) as s:
            await s.wait_connected()
            s.set_point(1, 1)
            await asyncio.sleep(0.3)
asyncio.run(main())
"""
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "join room='c'" in r.stderr                     # the log did run at debug level
    assert tok not in r.stderr and tok.split(".")[2] not in r.stderr


def test_a_drain_cuts_handshakes_at_once_and_exits_within_its_window() -> None:
    proc = subprocess.Popen([sys.executable, "-m", "emolink", "hub", "--port", "0",
                             "--drain-seconds", "2"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        port = int(proc.stdout.readline().split()[4].rsplit(":", 1)[1])

        async def slowloris() -> list[asyncio.StreamWriter]:
            out = []
            for _ in range(100):
                _, w = await asyncio.open_connection("127.0.0.1", port)
                w.write(b"GET / HTTP/1.1\r\nHost: x\r\n")     # and never the end of it
                out.append(w)
            return out

        async def main() -> float:
            writers = await slowloris()
            t0 = time.monotonic()
            proc.terminate()
            while proc.poll() is None and time.monotonic() - t0 < 10:
                await asyncio.sleep(0.05)
            for w in writers:
                w.close()
            return time.monotonic() - t0

        took = asyncio.run(main())
        assert proc.returncode == 0 and took <= 2 + 1, took
    finally:
        proc.kill()


async def big_room_and_lurkers(n: int, **config: object
                               ) -> tuple[int, int, int, list[int], int]:
    """A 3000-sender room with 64-byte names and ``n`` viewers that never read: (snapshot
    size, bytes the hub allocated for them, viewers admitted, close codes of the refused,
    ticks the joins spanned)."""
    import socket
    import tracemalloc

    from emolink.hub.config import HubConfig
    from emolink.hub.server import Hub
    from emolink.protocol import quantise

    hub = Hub(HubConfig(host="127.0.0.1", port=0, **config))  # type: ignore[arg-type]
    async with hub.running():
        room = hub.directory.room_for("big")
        for i in range(3000):                 # senders held in the room itself, no sockets
            room.join(-1 - i, Hello("big", f"{i:04d}" + "x" * 60, 1), time.monotonic())
            room.point(-1 - i, quantise([i / 3000, 0.5]), time.monotonic())
        room.send_only.clear()
        size = len(room.snapshot())
        loop = asyncio.get_running_loop()
        socks = []
        tracemalloc.start()
        before = tracemalloc.get_traced_memory()[0]
        first_tick = room.tick_count
        for k in range(n):
            s = socket.socket()
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            s.setblocking(False)
            await loop.sock_connect(s, ("127.0.0.1", hub.port))
            await loop.sock_sendall(s, UPGRADE + frame(Hello("big", f"v{k}", 2).serialize()))
            socks.append(s)
        spanned = 0
        for _ in range(20):
            await asyncio.sleep(0.05)
            if not spanned and len(room.viewers) + len(hub.stats.closes) >= n:
                spanned = room.tick_count - first_tick + 1
        grown = tracemalloc.get_traced_memory()[0] - before
        tracemalloc.stop()
        admitted = len(hub.rooms["big"].viewers)
        refused = [c for (c, why), k in hub.stats.closes.items() if why == "refused"]
        for s in socks:
            s.close()
        return size, grown, admitted, refused, spanned or room.tick_count - first_tick


def test_viewers_that_never_read_share_one_snapshot_and_a_budget_bounds_them() -> None:
    import uvloop  # the hub's loop (emolink.aio)

    n = 60
    size, grown, admitted, _, ticks = uvloop.run(big_room_and_lurkers(n))
    assert size > 200_000 and admitted == n
    # Each lurker holds the rest of its snapshot in its write queue: the same buffer for all
    # (one per tick the joins spanned: a few, more on a loaded machine), not a copy each.
    assert ticks < n // 2, ticks
    assert grown <= n * 16 * 1024 + (ticks + 2) * size, (grown / n / 1024, size, ticks)
    # A budget of 1 MiB, a quarter of it one address's: the lurkers (all from 127.0.0.1) hold
    # the buffers of the ticks they joined in, one charge each, up to their address's share;
    # the rest are refused FULL (test_attacks4_seats.py checks the accounting itself).
    size, _, admitted, refused, _ = uvloop.run(big_room_and_lurkers(20, snapshot_budget=1 << 20))
    assert admitted >= 1 and set(refused) <= {CloseCode.TRY_AGAIN}
