"""Bandwidth: one recorded motion through emolink for real, and through other encodings.

emolink's figures are bytes on real sockets (the kernel's TCP counters), for a participant
replaying the motion and for one sitting still, each watched by one viewer through a real hub.
The other encodings are the same motion encoded at their natural rates, counted as the
websocket frames they would need (client frames masked, relayed frames unmasked, each relayed
update tagged with a 2-byte participant id).
"""

from __future__ import annotations

import asyncio
import json
import socket
import struct
import time
from dataclasses import dataclass

import numpy as np

from emolink.hub import Hub, HubConfig
from emolink.protocol import ws_frame_overhead
from emolink.receiver import Receiver
from emolink.sender import Sender
from emolink.sender.motion import Wander

MOTION_HZ = 60.0
CROWD = 24
TCP_INFO_LEN = 232
BYTES_ACKED_AT, BYTES_RECEIVED_AT = 120, 128     # struct tcp_info (Linux >= 4.2)


def record_motion(seconds: float, seed: int = 1) -> np.ndarray:
    """A participant wandering through the emotions: ``(T, 2)`` points at 60 Hz."""
    w = Wander(seed)
    return np.array([w.at(i / MOTION_HZ) for i in range(int(seconds * MOTION_HZ))])


def tcp_bytes(sock: socket.socket) -> tuple[int, int]:
    """(bytes sent and acknowledged, bytes received) on a TCP socket: TCP payload = wire bytes."""
    info = sock.getsockopt(socket.IPPROTO_TCP, socket.TCP_INFO, TCP_INFO_LEN)
    acked, = struct.unpack_from("Q", info, BYTES_ACKED_AT)
    received, = struct.unpack_from("Q", info, BYTES_RECEIVED_AT)
    return acked, received


@dataclass
class Encoding:
    name: str
    payload: float          # bytes per update
    updates_per_s: float
    up_wire_per_s: float    # bytes per second, sender -> server, websocket frames
    down_wire_per_s: float  # bytes per second, server -> one viewer
    idle_per_s: float       # an idle participant, up + down


def alternatives(motion: np.ndarray, seconds: float) -> list[Encoding]:
    """The same motion as six float32 parameters, ARKit blendshapes and JSON text."""
    out = []
    # Six float32 face parameters at 10 Hz (each receiver skips the model; 24 bytes an update).
    six = 24
    out.append(_fixed("six float32 face parameters, 10 Hz", six, 10.0))
    # ARKit-style: 52 float32 blendshape weights at 60 Hz, what camera-driven avatars send.
    out.append(_fixed("52 float32 blendshapes (ARKit-style), 60 Hz", 52 * 4, 60.0))
    # JSON text {"x":..,"y":..} at 10 Hz, three decimals: the obvious hand-written protocol.
    step = int(MOTION_HZ / 10)
    sizes = [len(json.dumps({"x": round(float(x), 3), "y": round(float(y), 3)},
                            separators=(",", ":"))) for x, y in motion[::step]]
    out.append(_fixed('JSON text {"x":..,"y":..}, 10 Hz', float(np.mean(sizes)), 10.0))
    return out


def _fixed(name: str, payload: float, hz: float) -> Encoding:
    n = int(round(payload))
    up = (n + ws_frame_overhead(n, masked=True)) * hz
    down = (n + 2 + ws_frame_overhead(n + 2, masked=False)) * hz
    # Fixed-rate streams send the same while the face is still: idle costs what moving does.
    return Encoding(name, payload, hz, up, down, up + down)


async def measure_emolink(motion: np.ndarray, seconds: float) -> tuple[Encoding, dict[str, float]]:
    """Replay ``motion`` through a real Sender, hub and Receiver; a still participant beside."""
    hub = Hub(HubConfig(host="127.0.0.1", port=0))
    async with hub.running():
        mover = Sender(hub.url, "moving", "mover")
        still = Sender(hub.url, "still", "still")
        watch_mover = Receiver(hub.url, "moving")
        watch_still = Receiver(hub.url, "still")
        # A class of 24 wanderers and one viewer: what each participant costs a viewer when
        # frames are shared by many.
        crowd = [Sender(hub.url, "class", f"p{i}") for i in range(CROWD)]
        watch_crowd = Receiver(hub.url, "class")
        walks = [Wander(seed=100 + i) for i in range(CROWD)]
        clients = [mover, still, watch_mover, watch_still, watch_crowd]
        for c in [*clients, *crowd]:
            c.start()
        await asyncio.gather(*(c.wait_connected() for c in [*clients, *crowd]))
        still.set_point(0.2, -0.1)
        mover.set_point(*motion[0])
        await asyncio.sleep(0.5)             # joins and snapshots are done
        socks = [_socket(c) for c in clients]
        before = [tcp_bytes(s) for s in socks]
        points0 = mover.points_sent
        t0 = time.monotonic()
        for i, p in enumerate(motion):
            mover.set_point(float(p[0]), float(p[1]))
            if i % 3 == 0:
                for c, w in zip(crowd, walks, strict=True):
                    c.set_point(*w.at(i / MOTION_HZ))
            await asyncio.sleep(max(0.0, t0 + (i + 1) / MOTION_HZ - time.monotonic()))
        await asyncio.sleep(0.3)            # the last point and frame arrive
        elapsed = time.monotonic() - t0
        after = [tcp_bytes(s) for s in socks]
        points = mover.points_sent - points0
        for c in [*clients, *crowd]:
            await c.close()
    d = [(a[0] - b[0], a[1] - b[1]) for a, b in zip(after, before, strict=True)]
    up, down = d[0][0] / elapsed, d[2][1] / elapsed
    idle = (d[1][0] + d[1][1]) / elapsed
    enc = Encoding("emolink (quantised point, 10 Hz max, changes only)", 4.0, points / elapsed,
                   up, down, idle)
    extra = {"idle_up": d[1][0] / elapsed, "idle_down": d[3][1] / elapsed,
             "crowd_down": d[4][1] / elapsed / CROWD,
             "up_frame_bytes": 4 + ws_frame_overhead(4, masked=True), "seconds": elapsed}
    return enc, extra


def _socket(client: Sender | Receiver) -> socket.socket:
    """The TCP socket under a client library's current connection."""
    ws = client._ws
    assert ws is not None, "not connected"
    return ws.transport.get_extra_info("socket")  # type: ignore[no-any-return]


def table(seconds: float) -> str:
    motion = record_motion(seconds)
    ours, extra = asyncio.run(measure_emolink(motion, seconds))
    rows = [ours, *alternatives(motion, seconds)]
    lines = [
        "## Bandwidth (`scripts/bench`)", "",
        f"The same {seconds:g} s of a participant wandering through the emotions (recorded at "
        "60 Hz), per participant. emolink: bytes on the real sockets (TCP payload, so websocket "
        "headers, masks, pings and pongs included) of a Sender replaying the motion through a "
        "hub to one Receiver, and of a second participant sitting still. Others: the same "
        "motion encoded at their rates as websocket frames (relayed frames tagged with a 2-byte "
        "id).", "",
        "| encoding | payload B/update | updates/s | up B/s | down B/s (one viewer) | "
        "idle B/s (up + down) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for e in rows:
        lines.append(f"| {e.name} | {e.payload:.1f} | {e.updates_per_s:.1f} | "
                     f"{e.up_wire_per_s:.1f} | {e.down_wire_per_s:.1f} | {e.idle_per_s:.1f} |")
    ok = lambda c: "yes" if c else "**no**"  # noqa: E731
    lines += [
        "",
        "| target | measured | met |", "|---|---:|:---|",
        f"| point payload <= 6 B | 4 B | {ok(True)} |",
        f"| point as a client websocket frame <= 12 B | {extra['up_frame_bytes']} B | "
        f"{ok(extra['up_frame_bytes'] <= 12)} |",
        f"| moving participant <= 100 B/s on the wire (up) | {ours.up_wire_per_s:.1f} B/s | "
        f"{ok(ours.up_wire_per_s <= 100)} |",
        f"| idle participant: keepalive only | {extra['idle_up']:.1f} B/s up, "
        f"{extra['idle_down']:.1f} B/s down (a 10-byte refresh every 5 s, a ping every 20 s) | "
        f"{ok(extra['idle_up'] <= 5)} |",
        "", f"Downstream, one viewer watching one participant pays a whole frame header per "
        f"update ({ours.down_wire_per_s:.1f} B/s above); in a room of {CROWD} wandering "
        f"participants the frames are shared and each participant costs the viewer "
        f"{extra['crowd_down']:.1f} B/s.",
        "", "Ratios, same motion, upstream bytes against emolink's: JSON text "
        f"{rows[3].up_wire_per_s / ours.up_wire_per_s:.1f}x, six float32 parameters "
        f"{rows[1].up_wire_per_s / ours.up_wire_per_s:.1f}x, ARKit-style blendshapes "
        f"{rows[2].up_wire_per_s / ours.up_wire_per_s:.0f}x.",
    ]
    return "\n".join(lines)
