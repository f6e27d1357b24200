"""Hostile peers: raw sockets doing what a well-behaved client library never would.

Shared by ``tests/test_hostile.py`` (a hub in the test's process) and ``scripts/soak`` (a hub
process): HELLO and close in one write, pings from a peer that never reads, thousands of frames
in one segment, validly signed tokens with names the protocol forbids. Loopback only; every loop
is bounded in count and time.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import socket
import struct
import time
from collections.abc import Callable

import jwt
import msgpack

from benchmarks.rawclient import client_frame as frame
from emolink.protocol import Hello

UPGRADE = (b"GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
           b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n")
CLOSE_1000 = frame(struct.pack("!H", 1000), opcode=8)

# Names a token may carry, signed and all, that the protocol forbids (bytes, not characters).
HOSTILE_NAMES = ["\ud800", "a\x00b", "tab\there", "c1\x85x", "del\x7f", "\U0001F600" * 17,
                 "x" * 65, ""]

__all__ = ["CLOSE_1000", "HOSTILE_NAMES", "UPGRADE", "burst", "errors_in", "flood_pings",
           "frame", "ghost_joins", "hub_messages", "raw_socket", "raw_token", "read_all"]


def hub_messages(data: bytes) -> tuple[list[object], int | None]:
    """Split what a hub sent (after the 101) into msgpack values and the close code, if any."""
    out: list[object] = []
    close: int | None = None
    at = 0
    while len(data) - at >= 2:
        op, n = data[at] & 0x0F, data[at + 1] & 0x7F
        head = 2
        if n == 126:
            n, head = struct.unpack_from("!H", data, at + 2)[0], 4
        elif n == 127:
            n, head = struct.unpack_from("!Q", data, at + 2)[0], 10
        if len(data) - at < head + n:
            break
        payload = data[at + head:at + head + n]
        at += head + n
        if op == 2:
            out.append(msgpack.unpackb(payload))
        elif op == 8 and len(payload) >= 2:
            close = struct.unpack("!H", payload[:2])[0]
    return out, close


async def read_all(reader: asyncio.StreamReader, timeout: float = 5.0) -> bytes:
    """Everything until the hub closes (or ``timeout`` s), without the HTTP response."""
    buf = b""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            chunk = await asyncio.wait_for(reader.read(65536), deadline - time.monotonic())
        except (TimeoutError, ConnectionError):
            break
        if not chunk:
            break
        buf += chunk
    head = buf.find(b"\r\n\r\n")
    return buf[head + 4:] if head >= 0 else b""


def errors_in(messages: list[object]) -> list[int]:
    """The codes of the ERRORs among ``messages``, in order."""
    return [m[1] for m in messages if isinstance(m, list) and m and m[0] == 20]


def raw_socket(rcvbuf: int | None = None) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    if rcvbuf:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    s.setblocking(False)
    return s


def raw_token(secret: str, name: str, room: str = "class", role: str = "sender") -> str:
    """A validly signed token whatever its name (``emolink token`` would refuse a bad one)."""
    now = int(time.time())
    return jwt.encode({"room": room, "name": name, "role": role, "iat": now, "exp": now + 600},
                      secret, algorithm="HS256")


async def ghost_joins(port: int, n: int, hello: Callable[[int], bytes], how: str) -> None:
    """``n`` connections that send HELLO and go at once: ``how`` is "close frame" (in the same
    write), "fin" or "rst"; even ones pipeline everything with the upgrade, odd ones wait for
    the 101 first."""
    loop = asyncio.get_running_loop()
    close = CLOSE_1000 if how == "close frame" else b""
    for i in range(n):
        s = raw_socket()
        try:
            await loop.sock_connect(s, ("127.0.0.1", port))
            if i % 2:
                await loop.sock_sendall(s, UPGRADE)
                got = b""
                while b"\r\n\r\n" not in got:
                    chunk = await asyncio.wait_for(loop.sock_recv(s, 4096), 5.0)
                    if not chunk:
                        break
                    got += chunk
                await loop.sock_sendall(s, frame(hello(i)) + close)
            else:
                await loop.sock_sendall(s, UPGRADE + frame(hello(i)) + close)
            if how == "rst":
                s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        except (OSError, TimeoutError):
            pass
        finally:
            s.close()


async def flood_pings(port: int, join: bool, seconds: float,
                      cut: Callable[[], bool] = lambda: False,
                      sample: Callable[[], None] = lambda: None) -> float:
    """Never read; send 125-byte pings as fast as the hub takes them, for at most ``seconds``.
    Return the seconds until the hub cut the connection (a reset, or ``cut()``), or ``seconds``
    if it never did; ``sample()`` is called between writes (to watch the hub's memory)."""
    loop = asyncio.get_running_loop()
    s = raw_socket(rcvbuf=4096)
    await loop.sock_connect(s, ("127.0.0.1", port))
    await loop.sock_sendall(s, UPGRADE + (frame(Hello("p", "pinger", 3).serialize())
                                          if join else b""))
    pings = frame(os.urandom(125), opcode=9) * 64
    t0 = time.monotonic()
    try:
        while time.monotonic() - t0 < seconds:
            with contextlib.suppress(TimeoutError):     # the hub is slow to read: not a cut
                await asyncio.wait_for(loop.sock_sendall(s, pings), 0.5)
            sample()
            if cut():
                return time.monotonic() - t0
            await asyncio.sleep(0)
    except OSError:                                     # reset by the hub: cut
        return time.monotonic() - t0
    finally:
        s.close()
    return seconds


async def burst(port: int, payloads: bytes, room: str = "b") -> tuple[list[object], int | None]:
    """Join, then write ``payloads`` (many frames) at once; return what the hub answered."""
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    writer.write(UPGRADE + frame(Hello(room, "burst", 3).serialize()))
    await asyncio.sleep(0.2)
    writer.write(payloads)                      # one write: a handful of TCP segments at most
    data = await read_all(reader)
    writer.close()
    return hub_messages(data)


async def hello_answer(port: int, hello: Hello, timeout: float = 3.0
                       ) -> tuple[list[object], int | None]:
    """Everything the hub says to ``hello``, until it closes (or ``timeout``)."""
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    writer.write(UPGRADE + frame(hello.serialize()))
    out = hub_messages(await read_all(reader, timeout))
    writer.close()
    return out
