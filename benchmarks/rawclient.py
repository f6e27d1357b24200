"""Light websocket peers for load generation: asyncio Protocols speaking just enough RFC 6455.

A full client library costs more CPU per message than the hub spends on it, so a generator built
from it would measure itself. These peers pre-encode their frames (client frames masked with the
all-zero key, which RFC 6455 allows), answer pings, and parse only what they count.
"""

from __future__ import annotations

import asyncio
import base64
import os
import struct
import time
from collections.abc import Callable

import msgpack
import numpy as np

from emolink.protocol import Hello

HANDSHAKE = ("GET / HTTP/1.1\r\nHost: {host}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
             "Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n")


def client_frame(payload: bytes, opcode: int = 2) -> bytes:
    """A masked (zero key) client frame: the payload goes unchanged."""
    n = len(payload)
    if n < 126:
        head = bytes([0x80 | opcode, 0x80 | n])
    elif n < 65536:
        head = bytes([0x80 | opcode, 0x80 | 126]) + struct.pack("!H", n)
    else:
        head = bytes([0x80 | opcode, 0x80 | 127]) + struct.pack("!Q", n)
    return head + b"\x00\x00\x00\x00" + payload


def point_frame(q: bytes) -> bytes:
    """A POINT (bin of ``len(q)`` bytes) as a client frame: 10 bytes for two axes."""
    return client_frame(b"\xc4" + bytes([len(q)]) + q)


class RawPeer(asyncio.Protocol):
    """Handshake, HELLO, then hand every binary message to ``on_message``."""

    def __init__(self, host: str, room: str, name: str, roles: int, model_id: str | None,
                 on_message: Callable[[RawPeer, bytes, float], None] | None = None,
                 read: bool = True) -> None:
        self.host, self.hello = host, Hello(room, name, roles, model_id).serialize()
        self.on_message = on_message
        self.read = read
        self.transport: asyncio.Transport | None = None
        self.buf = bytearray()
        self.upgraded = False
        self.welcome: list[object] | None = None
        self.joined = asyncio.get_running_loop().create_future()
        self.closed = False
        self.bytes_in = 0
        self.messages_in = 0

    @property
    def pid(self) -> int:
        return int(self.welcome[3]) if self.welcome else 0  # type: ignore[call-overload]

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        assert isinstance(transport, asyncio.Transport)
        self.transport = transport
        key = base64.b64encode(os.urandom(16)).decode()
        transport.write(HANDSHAKE.format(host=self.host, key=key).encode())

    def connection_lost(self, exc: Exception | None) -> None:
        self.closed = True
        if not self.joined.done():
            self.joined.set_exception(ConnectionError("closed before WELCOME"))

    def pause(self) -> None:
        """Stop reading from the socket: a receiver that stops reading."""
        if self.transport is not None:
            self.transport.pause_reading()

    def data_received(self, data: bytes) -> None:
        self.bytes_in += len(data)
        self.buf += data
        if not self.upgraded:
            end = self.buf.find(b"\r\n\r\n")
            if end < 0:
                return
            status = bytes(self.buf[:12])
            del self.buf[:end + 4]
            if b" 101" not in status:
                assert self.transport is not None
                self.transport.close()
                return
            self.upgraded = True
            assert self.transport is not None
            self.transport.write(client_frame(self.hello))
        self._frames()

    def _frames(self) -> None:
        buf = self.buf
        at = 0
        now = time.monotonic()
        while len(buf) - at >= 2:
            b0, b1 = buf[at], buf[at + 1]
            n = b1 & 0x7F
            head = 2
            if n == 126:
                if len(buf) - at < 4:
                    break
                n = struct.unpack_from("!H", buf, at + 2)[0]
                head = 4
            elif n == 127:
                if len(buf) - at < 10:
                    break
                n = struct.unpack_from("!Q", buf, at + 2)[0]
                head = 10
            if len(buf) - at < head + n:
                break
            payload = bytes(buf[at + head:at + head + n])
            at += head + n
            opcode = b0 & 0x0F
            if opcode == 9 and self.transport is not None:         # ping -> pong
                self.transport.write(client_frame(payload, opcode=10))
            elif opcode == 2:
                self.messages_in += 1
                if self.welcome is None:
                    msg = msgpack.unpackb(payload)
                    if isinstance(msg, list) and msg and msg[0] == 16:
                        self.welcome = msg
                        if not self.joined.done():
                            self.joined.set_result(self)
                        continue
                if self.on_message is not None:
                    self.on_message(self, payload, now)
        del buf[:at]

    def send(self, data: bytes) -> None:
        if self.transport is not None and not self.closed:
            self.transport.write(data)


def source_address(host: str, i: int) -> tuple[str, int] | None:
    """Peer ``i``'s own loopback address (127.1.x.y), as many clients have many addresses: one
    address for thousands of peers would meet the hub's limits per address."""
    if not host.startswith("127."):
        return None
    return (f"127.1.{i // 250 % 250}.{i % 250 + 1}", 0)


async def open_peers(host: str, port: int, n: int, room: str, roles: int, model_id: str | None,
                     prefix: str = "p", batch: int = 200, timeout: float = 60.0,
                     on_message: Callable[[RawPeer, bytes, float], None] | None = None,
                     ) -> list[RawPeer]:
    """Connect ``n`` peers in batches (so the listen backlog never overflows); wait for WELCOME."""
    loop = asyncio.get_running_loop()
    peers: list[RawPeer] = []
    t0 = time.monotonic()
    for start in range(0, n, batch):
        made = await asyncio.gather(*(loop.create_connection(
            lambda i=i: RawPeer(f"{host}:{port}", room, f"{prefix}{i:05d}", roles, model_id,
                                on_message), host, port, local_addr=source_address(host, i))
            for i in range(start, min(n, start + batch))))
        group = [p for _, p in made]
        await asyncio.wait_for(asyncio.gather(*(p.joined for p in group)),
                               max(1.0, timeout - (time.monotonic() - t0)))
        peers += group
    return peers


class Motion:
    """Smooth, always-changing points for many senders at once (vectorised)."""

    def __init__(self, n: int, seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        self.freq = rng.uniform(0.3, 1.2, (n, 2))
        self.phase = rng.uniform(0, 2 * np.pi, (n, 2))

    def q(self, idx: np.ndarray, t: float) -> np.ndarray:
        """Quantised points ``(len(idx), 2)`` uint8 at time ``t`` for senders ``idx``."""
        v = np.sin(self.freq[idx] * t + self.phase[idx])
        return np.rint((v + 1.0) * 127.0).astype(np.uint8)
