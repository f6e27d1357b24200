"""A real hub on 127.0.0.1 port 0 with real websocket clients."""

from __future__ import annotations

import asyncio
import socket
import subprocess
import sys
import time

import msgpack
import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

from emolink.hub import Hub, HubConfig
from emolink.protocol import (
    CloseCode,
    ErrorCode,
    ErrorMsg,
    Hello,
    Point,
    Welcome,
    parse_hub,
    quantise,
)
from emolink.receiver import Receiver
from emolink.sender import Sender

from .helpers import run, running_hub, until


def test_updates_reach_every_receiver_and_late_joiner_gets_snapshot() -> None:
    async def main() -> None:
        async with running_hub() as hub:
            async with Receiver(hub.url, "r") as r1, Sender(hub.url, "r", "Aiko") as a, \
                    Sender(hub.url, "r", "Ben") as b:
                await asyncio.gather(r1.wait_connected(), a.wait_connected(), b.wait_connected())
                a.set_point(1.0, 1.0)
                b.set_point(-1.0, 0.5)
                want = {a.participant_id: quantise([1, 1]), b.participant_id: quantise([-1, 0.5])}
                await until(lambda: r1.table.snapshot() == want, what="points at r1")
                assert sorted(r1.table.names) == ["Aiko", "Ben"]
                async with Receiver(hub.url, "r") as late:
                    await until(lambda: late.table.snapshot() == want, what="late snapshot")
                    assert late.frames >= 1 and late.watchers == 2
                await until(lambda: a.watchers == 1, what="sender sees watchers")
                # Another room sees none of this.
                async with Receiver(hub.url, "other") as other:
                    await other.wait_connected()
                    await asyncio.sleep(0.2)
                    assert len(other.table) == 0
                await b.close()
                await until(lambda: b.participant_id not in r1.table.snapshot(), what="leave")
                assert list(r1.table.snapshot()) == [a.participant_id]
    run(main())


def test_sender_rate_limit_and_final_point() -> None:
    async def main() -> None:
        async with running_hub() as hub, Receiver(hub.url, "r") as r, \
                Sender(hub.url, "r", "a", rate=5) as s:
            await asyncio.gather(r.wait_connected(), s.wait_connected())
            t0 = time.monotonic()
            for i in range(200):                       # 200 calls in ~1 s
                s.set_point(i / 200, -i / 200)
                await asyncio.sleep(0.005)
            elapsed = time.monotonic() - t0
            await until(lambda: r.table.point_of(s.participant_id) == quantise([199 / 200,
                                                                                -199 / 200]),
                        what="final point")
            assert s.points_sent <= 5 * (elapsed + 0.5) + 1
    run(main())


def test_receivers_and_senders_reconnect_to_a_restarted_hub() -> None:
    async def main() -> None:
        hub = Hub(HubConfig(host="127.0.0.1", port=0))
        async with hub.running():
            port = hub.port
            r = Receiver(hub.url, "r")
            s = Sender(hub.url, "r", "a")
            r.start()
            s.start()
            await asyncio.gather(r.wait_connected(), s.wait_connected())
            s.set_point(0.5, 0.5)
            await until(lambda: list(r.table.snapshot().values()) == [quantise([0.5, 0.5])])
            epoch1 = r.epoch
        # Hub gone; the clients retry with backoff. The sender's point changes meanwhile.
        s.set_point(-0.25, 0.75)
        await asyncio.sleep(0.5)
        hub2 = Hub(HubConfig(host="127.0.0.1", port=port))
        async with hub2.running():
            await until(lambda: r.epoch == hub2.epoch and list(r.table.snapshot().values())
                        == [quantise([-0.25, 0.75])], timeout=15, what="reconvergence")
            assert r.epoch != epoch1 and r.epoch_changes == 1
            assert r.reconnects >= 1 and s.reconnects >= 1
            await s.close()
            await r.close()
    run(main())


async def raw_join(url: str, room: str, roles: int, name: str = "raw", **kw):  # type: ignore
    ws = await connect(url, compression=None, **kw)
    await ws.send(Hello(room, name, roles, None).serialize())
    welcome = parse_hub(await ws.recv())
    assert isinstance(welcome, Welcome)
    return ws, welcome


async def next_error(ws) -> ErrorMsg:  # type: ignore[no-untyped-def]
    """The next ERROR on ``ws``, skipping STATUS and FRAME messages."""
    while True:
        msg = parse_hub(await ws.recv())
        if isinstance(msg, ErrorMsg):
            return msg


def test_malformed_frames_are_answered_counted_and_never_forwarded() -> None:
    garbage = [b"\xc1", msgpack.packb([99]), msgpack.packb(b"\xff\xff"), b"\xc4\x03\x01\x02\x03",
               msgpack.packb([1, 1, "r", "x", 1, None, None]), msgpack.packb(True)]

    async def main() -> None:
        async with running_hub() as hub, Receiver(hub.url, "r") as r:
            await r.wait_connected()
            ws, welcome = await raw_join(hub.url, "r", 1)
            await ws.send(Point.of(0.5, 0.5).serialize())
            await until(lambda: r.table.point_of(welcome.participant_id) == quantise([.5, .5]))
            seen = r.frames
            codes = []
            for g in garbage:
                await ws.send(g)
                codes.append((await next_error(ws)).code)
            await ws.send("text frame")
            codes.append((await next_error(ws)).code)
            assert codes == [ErrorCode.MALFORMED, ErrorCode.UNKNOWN_TYPE, ErrorCode.BAD_FIELD,
                             ErrorCode.BAD_FIELD, ErrorCode.BAD_STATE, ErrorCode.MALFORMED,
                             ErrorCode.MALFORMED]
            assert hub.stats.bad_messages == len(codes)
            await asyncio.sleep(0.2)
            # The viewer saw no frame from the garbage, and the point is intact.
            assert r.frames == seen
            assert r.table.point_of(welcome.participant_id) == quantise([.5, .5])
            # The connection still works after errors.
            await ws.send(Point.of(-1, -1).serialize())
            await until(lambda: r.table.point_of(welcome.participant_id) == quantise([-1, -1]))
            # A viewer may not send points.
            v, _ = await raw_join(hub.url, "r", 2)
            await v.send(Point.of(0, 0).serialize())
            assert (await next_error(v)).code == ErrorCode.NOT_SENDER
            # Flooding garbage gets the connection closed with 1008.
            for _ in range(25):
                await ws.send(b"\xc1")
            try:
                while True:
                    await ws.recv()
            except ConnectionClosed as exc:
                assert exc.rcvd is not None and exc.rcvd.code == CloseCode.POLICY
            await v.close()
    run(main())


def test_bad_hello_is_refused_and_oversized_frame_closed() -> None:
    async def main() -> None:
        async with running_hub() as hub:
            ws = await connect(hub.url, compression=None)
            await ws.send(Point.of(0, 0).serialize())       # POINT before HELLO
            err = parse_hub(await ws.recv())
            assert isinstance(err, ErrorMsg) and err.code == ErrorCode.BAD_STATE
            await until(lambda: ws.close_code is not None)
            assert ws.close_code == CloseCode.PROTOCOL_ERROR
            ws, _ = await raw_join(hub.url, "r", 1)
            await ws.send(b"\xc4" + bytes(5000))
            await until(lambda: ws.close_code is not None)
            assert ws.close_code == CloseCode.TOO_BIG
            assert not hub.rooms        # the room emptied and is gone
    run(main())


def test_connection_that_never_joins_is_closed_at_the_deadline() -> None:
    async def main() -> None:
        async with running_hub(join_deadline=0.5) as hub:
            ws = await connect(hub.url, compression=None)
            took = await until(lambda: ws.close_code is not None, timeout=5)
            assert ws.close_code == CloseCode.POLICY and took < 3
    run(main())


def test_receiver_that_stops_reading_is_bounded_then_dropped() -> None:
    async def main() -> None:
        async with running_hub(write_buffer_limit=2048, socket_send_buffer=4096,
                               slow_close=1.0) as hub:
            sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            sock.connect(("127.0.0.1", hub.port))
            stuck, _ = await raw_join(hub.url, "r", 2, sock=sock, max_queue=1)
            async with Receiver(hub.url, "r") as healthy:
                senders = [Sender(hub.url, "r", f"s{i:03d}" + "x" * 50, rate=20)
                           for i in range(60)]
                for s in senders:
                    s.start()
                conn = hub.connections[next(iter(hub.rooms["r"].viewers))]
                peak = 0
                t0 = time.monotonic()
                while hub.stats.closed_slow == 0 and time.monotonic() - t0 < 20:
                    t = time.monotonic() - t0
                    for i, s in enumerate(senders):
                        s.set_point((t * 7 + i) % 2 - 1, (t * 5) % 2 - 1)
                    peak = max(peak, conn.buffered())
                    await asyncio.sleep(0.02)
                assert hub.stats.closed_slow == 1, "the stuck viewer was not dropped"
                assert peak <= 64 * 1024
                # The healthy viewer kept up and converges to the senders' latest points.
                for s in senders:
                    s.set_point(0.0, 0.0)
                await until(lambda: len(healthy.table) == 60 and all(
                    q == quantise([0, 0]) for q in healthy.table.snapshot().values()), timeout=10)
                await asyncio.gather(*(s.close() for s in senders))
            stuck.transport.abort()
    run(main())


def test_hub_command_starts_logs_and_stops_cleanly_on_sigterm() -> None:
    proc = subprocess.Popen([sys.executable, "-m", "emolink", "hub", "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert "listening on ws://127.0.0.1:" in line
        url = line.split()[4]

        async def main() -> None:
            async with Sender(url, "r", "a") as s:
                await s.wait_connected()
                s.set_point(1, 1)
                await asyncio.sleep(0.3)
        run(main())
        proc.terminate()
        assert proc.wait(10) == 0
        err = proc.stderr.read() if proc.stderr else ""
        assert "join room='r'" in err and "leave room='r'" in err
    finally:
        proc.kill()


def masked(payload: bytes, opcode: int = 2, fin: bool = True, key: bytes = b"\x11\x22\x33\x44"):  # type: ignore[no-untyped-def]
    from websockets.frames import apply_mask  # type: ignore[attr-defined]
    assert len(payload) < 126
    return bytes([(0x80 if fin else 0) | opcode, 0x80 | len(payload)]) + key + \
        apply_mask(payload, key)


@pytest.mark.parametrize("loop", ["asyncio", "uvloop"])
def test_messages_survive_any_split_and_interleaving(loop: str) -> None:
    """Frames split at every offset, pings, a fragmented message and text between points: each
    point counted once, the fragmented and the text message refused (one message = one frame)."""
    points = [Point.of(i / 40 - 0.5, 0.25).serialize() for i in range(40)]
    stream = b"".join([
        masked(points[0]), masked(points[1]), masked(b"ping!", opcode=9),
        masked(points[2]),
        masked(points[3][:2], fin=False), masked(points[3][2:], opcode=0),   # fragmented
        masked(b"text", opcode=1),                                         # text: MALFORMED
        *(masked(p) for p in points[4:]),
    ])

    async def main() -> None:
        async with running_hub() as hub:
            reader, writer = await asyncio.open_connection("127.0.0.1", hub.port)
            sock = writer.get_extra_info("socket")
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            writer.write(b"GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade"
                         b"\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                         b"Sec-WebSocket-Version: 13\r\n\r\n")
            assert b" 101 " in await reader.readuntil(b"\r\n\r\n")
            writer.write(masked(Hello("r", "raw", 1).serialize()))
            await asyncio.sleep(0.1)
            at, size = 0, 1
            while at < len(stream):                # chunks of 1, 2, ... 7, 1, 2, ... bytes
                writer.write(stream[at:at + size])
                await writer.drain()
                await asyncio.sleep(0.003)
                at += size
                size = size % 7 + 1
            room = hub.rooms["r"]
            p = next(iter(room.participants.values()))
            await until(lambda: hub.stats.points_in == len(points) - 1, what="every point")
            assert p.record is not None and p.record[2:] == points[-1][2:]
            assert hub.stats.bad_messages == 2               # the fragmented and the text one
            data = await asyncio.wait_for(reader.read(4096), 2)
            assert b"\x8a\x05ping!" in data                  # the pong, unmasked from the hub
            writer.close()
    factory = None
    if loop == "uvloop":                       # what `emolink hub` runs on when installed
        import uvloop
        factory = uvloop.new_event_loop
    with asyncio.Runner(loop_factory=factory) as runner:
        runner.run(asyncio.wait_for(main(), 60))


def test_custom_three_axis_model_reaches_receivers_and_carries_3d_points() -> None:
    from emolink.model import EmotionModel

    async def main() -> None:
        hub = Hub(HubConfig(host="127.0.0.1", port=0), EmotionModel.builtin("ekman3d"))
        async with hub.running():
            async with Receiver(hub.url, "r") as r, Sender(hub.url, "r", "z") as s:
                await asyncio.gather(r.wait_connected(), s.wait_connected())
                # The receiver started with the default 2-D model and was sent the room's.
                assert r.model.id == hub.model.id and r.model.dims == 3
                assert r.table.dims == 3 and s.welcome is not None and s.welcome.dims == 3
                s.set_point(0.5, -0.5, 1.0)
                await until(lambda: r.table.point_of(s.participant_id) == quantise([.5, -.5, 1]))
                faces = r.model(r.table.points[:1])
                assert faces.shape == (1, 12)          # ekman3d draws the v2 face
                s.set_point(0.25, 0.25)                # a 2-D point in a 3-D room: z = 0
                await until(lambda: r.table.point_of(s.participant_id) == quantise([.25, .25, 0]))
    run(main())
