"""Frame floods against a hub process, with an honest room beside them (issue 27, attack 5).

``python -m benchmarks.floods``: a hub process on loopback; an honest raw sender moves its point
20 times a second and an honest raw viewer times each point from its POINT to its FRAME. Then,
one flood at a time, a flooder process (its own core's worth, on its own address) joins and
writes as fast as the hub takes it, for ``--seconds``; when the hub closes it, it learns the close
code and connects again, as often as the hub lets one address (``RECONNECT_EVERY_S``):

* ``continuation``: a binary frame without FIN, then empty continuation frames (6 bytes each);
* ``pong``: unsolicited empty pongs;
* ``fragment``: a fragmented message growing by 2048-byte continuation frames.

For each: the hub's CPU (from /proc), the honest points' latency (median, p95, max, how many over
1 s), the flooder's connections and the close codes it was told, and the seconds to the first
close. A ``quiet`` row measures the same room without a flood. Loopback only; bounded in time.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing as mp
import statistics
import struct
import sys
import time
from typing import Any

from benchmarks.hostile import UPGRADE, frame
from benchmarks.rawclient import RawPeer, client_frame, point_frame
from emolink.protocol import ROLE_SEND, ROLE_VIEW, Frame, Hello, parse_hub
from emolink.simulate import HubProcess, cpu_seconds

MASK = b"\x00\x00\x00\x00"
FLOODS = ("continuation", "pong", "fragment")
MAX_CONNECTIONS = 1000          # a flooder's connections in one run, at most ...
RECONNECT_EVERY_S = 0.01        # ... one every this long: the hub's 100 new connections a second
                                # from one address (more are dropped unanswered)
FLOODER_ADDRESS = "127.0.0.9"


def flood_bytes(kind: str) -> tuple[bytes, bytes]:
    """(what opens the flood after HELLO, the block written again and again)."""
    if kind == "continuation":
        return b"\x02\x80" + MASK, (b"\x00\x80" + MASK) * 10000
    if kind == "pong":
        return b"", client_frame(b"", opcode=10) * 10000
    if kind == "fragment":
        piece = b"\x00\xfe" + struct.pack("!H", 2048) + MASK + bytes(2048)
        return b"\x02\xfe" + struct.pack("!H", 2048) + MASK + bytes(2048), piece * 30
    raise ValueError(kind)


def close_code(data: bytes) -> int | None:
    """The close code in what the hub sent after its 101, if a close frame is there."""
    at = data.find(b"\r\n\r\n")
    at = at + 4 if at >= 0 else 0
    while len(data) - at >= 2:
        op, n = data[at] & 0x0F, data[at + 1] & 0x7F
        head = 2
        if n == 126:
            if len(data) - at < 4:
                break
            n, head = struct.unpack_from("!H", data, at + 2)[0], 4
        elif n == 127:
            if len(data) - at < 10:
                break
            n, head = struct.unpack_from("!Q", data, at + 2)[0], 10
        if len(data) - at < head + n:
            break
        if op == 8 and n >= 2:
            return int(struct.unpack_from("!H", data, at + head)[0])
        at += head + n
    return None


async def flood_once(port: int, kind: str, until: float) -> tuple[int | None, float, int]:
    """One flooding connection: (the close code it was told, seconds it lasted, bytes sent)."""
    first, block = flood_bytes(kind)
    t0 = time.monotonic()
    try:
        reader, writer = await asyncio.open_connection("127.0.0.1", port,
                                                       local_addr=(FLOODER_ADDRESS, 0))
    except OSError:
        await asyncio.sleep(0.05)
        return None, time.monotonic() - t0, 0
    got = bytearray()

    async def read() -> None:
        while True:
            try:
                chunk = await reader.read(65536)
            except (ConnectionError, OSError):
                return
            if not chunk:
                return
            got.extend(chunk[:65536 - len(got)] if len(got) < 65536 else b"")
    reading = asyncio.ensure_future(read())
    sent = 0
    writer.write(UPGRADE + frame(Hello("flood", "flooder", ROLE_SEND).serialize()) + first)
    try:
        while time.monotonic() < until and not reading.done():
            writer.write(block)
            sent += len(block)
            await asyncio.wait_for(writer.drain(), max(0.01, until - time.monotonic()))
    except (ConnectionError, OSError, TimeoutError, RuntimeError):
        pass
    try:
        await asyncio.wait_for(reading, max(0.0, until - time.monotonic()) + 0.01)
    except TimeoutError:
        reading.cancel()
    writer.transport.abort()
    return close_code(bytes(got)), time.monotonic() - t0, sent


async def flooder(port: int, kind: str, seconds: float) -> dict[str, Any]:
    t0 = time.monotonic()
    until = t0 + seconds
    codes: dict[str, int] = {}
    first_close = None
    lasted: list[float] = []
    sent = 0
    n = 0
    while time.monotonic() < until and n < MAX_CONNECTIONS:
        await asyncio.sleep(max(0.0, t0 + n * RECONNECT_EVERY_S - time.monotonic()))
        code, took, k = await flood_once(port, kind, until)
        n += 1
        sent += k
        codes[str(code)] = codes.get(str(code), 0) + 1
        if code is not None and first_close is None:
            first_close = round(took, 2)
        lasted.append(took)
    return {"connections": n, "close_codes": codes, "first_close_s": first_close,
            "median_connection_s": round(statistics.median(lasted), 2) if lasted else None,
            "mb_sent": round(sent / 1e6, 1)}


def _flooder_main(port: int, kind: str, seconds: float, out: Any) -> None:
    out.put(asyncio.run(flooder(port, kind, seconds)))


class Honest:
    """A raw sender moving its point 20 times a second and a raw viewer timing each point: a
    point is delivered by the first FRAME carrying it or a later one (the hub keeps only the
    latest point, so one a later point overtook is delivered with that one)."""

    def __init__(self) -> None:
        self.sent: dict[int, float] = {}                   # point number -> sent at
        self.latencies: list[tuple[float, float]] = []     # (sent at, latency)
        self.k = 0

    def on_message(self, peer: RawPeer, payload: bytes, now: float) -> None:
        try:
            msg = parse_hub(payload, 2)
        except Exception:
            return
        if not isinstance(msg, Frame) or msg.full:
            return
        pts = msg.points
        for i in range(0, len(pts) - 3, 4):
            k = pts[i + 2] + 251 * pts[i + 3]
            while self.sent:
                first = next(iter(self.sent))
                if first > k:
                    break
                t = self.sent.pop(first)
                self.latencies.append((t, now - t))

    async def run(self, port: int) -> None:
        loop = asyncio.get_running_loop()
        _, self.viewer = await loop.create_connection(
            lambda: RawPeer(f"127.0.0.1:{port}", "honest", "viewer", ROLE_VIEW, None,
                            self.on_message), "127.0.0.1", port)
        _, self.sender = await loop.create_connection(
            lambda: RawPeer(f"127.0.0.1:{port}", "honest", "sender", ROLE_SEND, None),
            "127.0.0.1", port)
        await asyncio.gather(self.viewer.joined, self.sender.joined)
        while self.k < 251 * 251 - 1:
            self.k += 1
            self.sent[self.k] = time.monotonic()
            self.sender.send(point_frame(bytes((self.k % 251, self.k // 251))))
            await asyncio.sleep(0.05)

    def window(self, t0: float, t1: float) -> dict[str, Any]:
        lat = sorted(x for t, x in self.latencies if t0 <= t < t1)
        lost = sum(1 for t in self.sent.values() if t0 <= t < t1 - 1.0)
        if not lat:
            return {"points": 0, "over_1s": lost}
        return {"points": len(lat), "median_ms": round(1000 * statistics.median(lat), 1),
                "p95_ms": round(1000 * lat[int(0.95 * (len(lat) - 1))], 1),
                "max_ms": round(1000 * lat[-1], 1),
                "over_1s": sum(1 for x in lat if x > 1.0) + lost}


async def run(seconds: float, kinds: tuple[str, ...]) -> dict[str, Any]:
    hub = await HubProcess.start(quiet=False)
    honest = Honest()
    task = asyncio.ensure_future(honest.run(hub.port))
    out: dict[str, Any] = {}
    try:
        await asyncio.sleep(2.0)
        for kind in ("quiet", *kinds):
            cpu0, t0 = cpu_seconds(hub.pid), time.monotonic()
            if kind == "quiet":
                await asyncio.sleep(seconds)
                flood: dict[str, Any] = {}
            else:
                q: Any = mp.get_context("spawn").Queue()
                p = mp.get_context("spawn").Process(target=_flooder_main,
                                                    args=(hub.port, kind, seconds, q))
                p.start()
                flood = await asyncio.to_thread(q.get, True, seconds + 30)
                await asyncio.to_thread(p.join, 10)
            t1 = time.monotonic()
            cpu = 100 * (cpu_seconds(hub.pid) - cpu0) / (t1 - t0)
            out[kind] = {"hub_cpu_percent": round(cpu), **honest.window(t0 + 0.5, t1),
                         **flood}
            print(kind, json.dumps(out[kind]), file=sys.stderr, flush=True)
            await asyncio.sleep(3.0)              # lingering closes end, the hub settles
    finally:
        task.cancel()
        log = await hub.stop()
    out["hub_tracebacks"] = log.count("Traceback")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.floods")
    ap.add_argument("--seconds", type=float, default=7.0, help="each flood's length")
    ap.add_argument("--only", choices=FLOODS, action="append", help="run only these floods")
    args = ap.parse_args(argv)
    result = asyncio.run(run(args.seconds, tuple(args.only or FLOODS)))
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
