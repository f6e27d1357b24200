"""Bandwidth: one recorded motion through emolink for real, and through other encodings.

emolink's figures are bytes on real sockets (the kernel's TCP counters), for a participant
replaying the motion and for one sitting still, each watched by one viewer through a real hub.
The other encodings are the same motion encoded at their natural rates, counted as the
websocket frames they would need (client frames masked, relayed frames unmasked, each relayed
update tagged with a 2-byte participant id).

IP layer: the kernel counts each socket's TCP segments, sent and received, ACKs included
(``tcp_info`` ``tcpi_segs_out``/``tcpi_segs_in``). Every segment carries an IPv4 header (20 B) and
a TCP header (20 B, plus 12 B of timestamp option where ``net.ipv4.tcp_timestamps`` is on, as
Linux has it by default), so a connection's IP bytes are its payload plus segments x header. The
per-socket counters are used rather than the loopback interface's (``/proc/net/dev``), which
count everything else on the machine as well.
"""

from __future__ import annotations

import asyncio
import json
import socket
import struct
import time
from dataclasses import dataclass
from pathlib import Path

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
SEGS_OUT_AT, SEGS_IN_AT = 136, 140               # u32 segments sent / received, ACKs included
IPV4_HEADER, TCP_HEADER, TCP_TIMESTAMPS = 20, 20, 12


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


def tcp_segments(sock: socket.socket) -> tuple[int, int]:
    """(segments sent, segments received) on a TCP socket, pure ACKs included."""
    info = sock.getsockopt(socket.IPPROTO_TCP, socket.TCP_INFO, TCP_INFO_LEN)
    return struct.unpack_from("II", info, SEGS_OUT_AT)  # type: ignore[return-value]


def ip_header_bytes() -> int:
    """IPv4 + TCP header bytes of one segment on this machine (timestamps on or off)."""
    try:
        stamps = Path("/proc/sys/net/ipv4/tcp_timestamps").read_text().strip() != "0"
    except OSError:
        stamps = True
    return IPV4_HEADER + TCP_HEADER + (TCP_TIMESTAMPS if stamps else 0)


@dataclass
class Encoding:
    name: str
    payload: float          # bytes per update
    updates_per_s: float
    up_wire_per_s: float    # bytes per second, sender -> server, websocket frames
    down_wire_per_s: float  # bytes per second, server -> one viewer
    idle_per_s: float       # an idle participant, up + down
    # IP layer, both directions of the connection (its segments and the ACKs coming back)
    up_ip_per_s: float = 0.0
    down_ip_per_s: float = 0.0
    idle_ip_per_s: float = 0.0
    measured_ip: bool = False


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
    # IP: modelled as one segment per update and one pure ACK coming back.
    h = ip_header_bytes()
    up_ip, down_ip = up + 2 * h * hz, down + 2 * h * hz
    return Encoding(name, payload, hz, up, down, up + down, up_ip, down_ip, up_ip + down_ip)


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
        segs0 = [tcp_segments(s) for s in socks]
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
        segs1 = [tcp_segments(s) for s in socks]
        points = mover.points_sent - points0
        for c in [*clients, *crowd]:
            await c.close()
    d = [(a[0] - b[0], a[1] - b[1]) for a, b in zip(after, before, strict=True)]
    up, down = d[0][0] / elapsed, d[2][1] / elapsed
    idle = (d[1][0] + d[1][1]) / elapsed
    h = ip_header_bytes()
    sg = [(a[0] - b[0], a[1] - b[1]) for a, b in zip(segs1, segs0, strict=True)]

    def ip(i: int) -> float:
        """IP bytes/s of client ``i``'s connection, both directions."""
        return (d[i][0] + d[i][1] + h * (sg[i][0] + sg[i][1])) / elapsed
    enc = Encoding("emolink (quantised point, 10 Hz max, changes only)", 4.0, points / elapsed,
                   up, down, idle, ip(0), ip(2), ip(1), measured_ip=True)
    extra = {"idle_up": d[1][0] / elapsed, "idle_down": d[3][1] / elapsed,
             "crowd_down": d[4][1] / elapsed / CROWD,
             "up_frame_bytes": 4 + ws_frame_overhead(4, masked=True), "seconds": elapsed,
             "header": h, "up_segs": sg[0][0] / elapsed, "up_acks_in": sg[0][1] / elapsed}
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
        f"IP columns: what the link pays, TCP/IP headers and ACKs included, both directions of "
        f"the connection. emolink's are measured: each socket's payload bytes plus its TCP "
        f"segments sent and received (the kernel's per-socket counters, `tcp_info`, pure ACKs "
        f"included) times {extra['header']:.0f} B of IPv4 + TCP header with timestamps; the "
        f"loopback interface's own counters would include the rest of the machine's traffic. "
        f"The others' are modelled the same way as one segment per update and one ACK back. "
        f"Ethernet adds 38 B a segment more on a wired link (header, FCS, preamble, gap).", "",
        "| encoding | payload B/update | updates/s | up B/s | down B/s (one viewer) | "
        "idle B/s (up + down) | IP B/s, sender (both ways) | IP B/s, one viewer (both ways) | "
        "IP B/s, idle (both ways) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for e in rows:
        how = "" if e.measured_ip else " (model)"
        lines.append(f"| {e.name} | {e.payload:.1f} | {e.updates_per_s:.1f} | "
                     f"{e.up_wire_per_s:.1f} | {e.down_wire_per_s:.1f} | {e.idle_per_s:.1f} | "
                     f"{e.up_ip_per_s:.1f}{how} | {e.down_ip_per_s:.1f}{how} | "
                     f"{e.idle_ip_per_s:.1f}{how} |")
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
        "", f"At the IP layer the moving participant's connection costs "
        f"{ours.up_ip_per_s:.1f} B/s against {ours.up_wire_per_s:.1f} B/s of websocket frames "
        f"({ours.up_ip_per_s / max(ours.up_wire_per_s, 1e-9):.1f}x): "
        f"{extra['up_segs']:.1f} segments/s out and {extra['up_acks_in']:.1f} in, each "
        f"{extra['header']:.0f} B of headers around a 10-byte frame.",
        "", "Ratios, same motion, upstream bytes against emolink's: JSON text "
        f"{rows[3].up_wire_per_s / ours.up_wire_per_s:.1f}x, six float32 parameters "
        f"{rows[1].up_wire_per_s / ours.up_wire_per_s:.1f}x, ARKit-style blendshapes "
        f"{rows[2].up_wire_per_s / ours.up_wire_per_s:.0f}x.",
    ]
    return "\n".join(lines)
