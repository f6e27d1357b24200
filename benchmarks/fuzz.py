"""A mutation fuzzer for a real hub, run beside a normal room that must keep working.

Fuzzing peers send random bytes, mutated HELLO/POINT/KICK messages, random msgpack values and
broken websocket framing, some from inside the normal room. Meanwhile a normal sender moves and a
normal receiver checks every frame: values in range, the normal sender's point exactly what it
set, latency. The figures: frames thrown, errors answered, hub crashes, invalid values forwarded.
"""

from __future__ import annotations

import asyncio
import contextlib
import random
import socket
import struct
import time
from dataclasses import dataclass, field

import msgpack
import numpy as np

from benchmarks.rawclient import RawPeer, client_frame, source_address
from emolink.protocol import ROLE_SEND, Frame, Hello, Kick, Point, quantise
from emolink.receiver import Receiver
from emolink.sender import Sender
from emolink.simulate import LatencyProbe

SEEDS = [Hello("normal", "mallory", ROLE_SEND).serialize(), Point.of(0.5, -0.5).serialize(),
         Kick(1).serialize(), Hello("fuzz", "f", 3, "x", "t").serialize(),
         Point.of(1, 1, 1).serialize()]


def mutate(rng: random.Random) -> bytes:
    """One hostile message payload."""
    kind = rng.random()
    if kind < 0.2:
        return rng.randbytes(rng.randint(0, 40))
    if kind < 0.35:
        value = rng.choice([None, True, -1, 2**70, 1.5, float("nan"), "x" * rng.randint(0, 90),
                            b"\xff" * rng.randint(0, 9), [], {}, [17, 1, 0, b"", [], [], [], 0],
                            [1] * rng.randint(0, 12), {"a": [1, 2]}, [[[[[]]]]]])
        try:
            return msgpack.packb(value, use_bin_type=True)  # type: ignore[no-any-return]
        except (OverflowError, TypeError, ValueError):
            return b"\xc1"
    data = bytearray(rng.choice(SEEDS))
    for _ in range(rng.randint(1, 4)):
        op = rng.random()
        if op < 0.4 and data:
            data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        elif op < 0.6 and data:
            del data[rng.randrange(len(data)):]
        elif op < 0.8:
            data.insert(rng.randrange(len(data) + 1), rng.randrange(256))
        else:
            data += rng.randbytes(rng.randint(1, 8))
    return bytes(data)


def frame_for(payload: bytes, rng: random.Random) -> bytes:
    """A client frame around ``payload``; now and then broken framing or a text frame."""
    r = rng.random()
    if r < 0.03:
        return bytes([rng.randrange(256), rng.randrange(256)]) + payload      # bad header
    if r < 0.06:
        return client_frame(payload, opcode=1)                                # text
    if r < 0.08:
        return bytes([0x82, 0xFF]) + struct.pack("!Q", 2**40) + b"\0" * 4    # absurd length
    return client_frame(payload)


@dataclass
class FuzzReport:
    frames_sent: int = 0
    errors_answered: int = 0
    connections: int = 0
    invalid_forwarded: int = 0
    normal_point_wrong: int = 0
    ghosts: int = 0                 # fuzz participants still in the normal room after they left
    normal_latency_ms: list[float] = field(default_factory=list)
    hub_alive: bool = True

    def summary(self) -> dict[str, object]:
        lat = np.array(self.normal_latency_ms or [np.nan])
        return {"frames_thrown": self.frames_sent, "errors_answered": self.errors_answered,
                "fuzz_connections": self.connections,
                "invalid_values_forwarded": self.invalid_forwarded,
                "normal_point_wrong": self.normal_point_wrong, "ghosts_left": self.ghosts,
                "normal_latency_ms_p50": round(float(np.percentile(lat, 50)), 1),
                "normal_latency_ms_p99": round(float(np.percentile(lat, 99)), 1),
                "normal_latency_samples": len(self.normal_latency_ms)}


async def fuzz(host: str, port: int, frames: int, seconds: float, peers: int = 8,
               seed: int = 0) -> FuzzReport:
    """Throw ``frames`` hostile frames (or stop at ``seconds``) while a normal room runs."""
    rng = random.Random(seed)
    report = FuzzReport()
    url = f"ws://{host}:{port}"
    probe = LatencyProbe()
    normal = Sender(url, "normal", "alice", rate=10)
    normal.on_sent = lambda q, t: probe.on_sent(normal, q, t)

    def check(frame: Frame, now: float) -> None:
        # The receiver's parser already refuses invalid frames (that would end its session and
        # show as a reconnect); this double-checks the values themselves.
        rec = frame.records(2)
        if len(rec) and int(rec["q"].max()) > 254:
            report.invalid_forwarded += 1
        before = len(probe.samples)
        probe.on_frame(frame, now, 2)
        report.normal_latency_ms += [1000 * s for s in probe.samples[before:]]

    watcher = Receiver(url, "normal", on_frame=check)
    normal.start()
    watcher.start()
    await asyncio.gather(normal.wait_connected(), watcher.wait_connected())
    loop = asyncio.get_running_loop()

    def on_message(peer: RawPeer, payload: bytes, now: float) -> None:
        if payload[:2] == b"\x93\x14":               # an ERROR
            report.errors_answered += 1

    async def one_peer(i: int) -> None:
        while report.frames_sent < frames and time.monotonic() < deadline:
            room = "normal" if i % 2 == 0 else f"fuzz{i}"
            try:
                _, peer = await loop.create_connection(
                    lambda room=room: RawPeer(f"{host}:{port}", room, f"mallory{i}", ROLE_SEND,
                                              None, on_message), host, port,
                    local_addr=source_address(host, report.connections))
            except OSError:
                await asyncio.sleep(0.05)
                continue
            report.connections += 1
            try:
                await asyncio.wait_for(peer.joined, 2.0)
            except (TimeoutError, ConnectionError):
                pass
            if report.connections % 8 == 0 and peer.transport is not None:
                # Hit and run: a burst and a close frame in one write, then a reset.
                peer.send(b"".join(frame_for(mutate(rng), rng) for _ in range(5))
                          + client_frame(b"\x03\xe8", opcode=8))
                report.frames_sent += 5
                sock = peer.transport.get_extra_info("socket")
                if sock is not None:
                    with contextlib.suppress(OSError):     # the hub may have cut it already
                        sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER,
                                        struct.pack("ii", 1, 0))
                peer.transport.abort()
                continue
            while not peer.closed and report.frames_sent < frames and \
                    time.monotonic() < deadline:
                burst = b"".join(frame_for(mutate(rng), rng) for _ in range(20))
                peer.send(burst)
                report.frames_sent += 20
                await asyncio.sleep(0.02)     # leave the normal room its share of this loop
            if peer.transport is not None:
                peer.transport.close()

    deadline = time.monotonic() + seconds
    t0 = time.monotonic()
    mover = asyncio.create_task(_move(normal))
    await asyncio.gather(*(one_peer(i) for i in range(peers)))
    mover.cancel()
    # The normal room still works: its last point arrives, exactly.
    normal.set_point(-0.25, 0.75)
    want = quantise([-0.25, 0.75])
    while time.monotonic() - t0 < seconds + 10:
        if watcher.table.point_of(normal.participant_id) == want:
            break
        await asyncio.sleep(0.02)
    else:
        report.normal_point_wrong += 1
    # Every fuzz peer has gone: none may linger in the room (a ghost).
    for _ in range(250):
        if watcher.table.names == ["alice"]:
            break
        await asyncio.sleep(0.02)
    others = [n for n in watcher.table.names if n != "alice"]
    report.ghosts = len(others)
    report.normal_point_wrong += 0 if all(n.startswith("mallory") for n in others) else 1
    report.invalid_forwarded += watcher.reconnects     # a frame it could not parse
    await normal.close()
    await watcher.close()
    return report


async def _move(sender: Sender) -> None:
    t0 = time.monotonic()
    while True:
        t = time.monotonic() - t0
        sender.set_point(float(np.sin(t)), float(np.cos(t * 0.7)))
        await asyncio.sleep(0.02)
