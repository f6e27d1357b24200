"""The hub under attack, round four, in its frames (issue 27, attack 5): floods of frames that
cost a parse each and never a close — empty continuation frames, unsolicited pongs, a fragmented
message that grows without end — and one read of many frames holding the loop. Pure tests of the
frame reader and the shell fed bytes, and real floods against a hub on 127.0.0.1 port 0 with an
honest room beside them."""

from __future__ import annotations

import asyncio
import contextlib
import struct
import time
from typing import Any

import pytest

from benchmarks.floods import flood_bytes
from benchmarks.hostile import UPGRADE, errors_in, frame, hub_messages
from benchmarks.rawclient import RawPeer, point_frame
from emolink.hub import wsframe as wf
from emolink.hub.events import Fragment, PongIn
from emolink.hub.limits import FRAGMENT_BURST, MAX_FRAMES_PER_READ, PONG_BURST
from emolink.protocol import (
    MAX_CLIENT_MESSAGE_BYTES,
    ROLE_SEND,
    ROLE_VIEW,
    CloseCode,
    ErrorCode,
    Frame,
    Hello,
    parse_hub,
)

from .helpers import run, running_hub, until

MASK = b"\x01\x02\x03\x04"


def masked(opcode: int, payload: bytes, fin: bool = True) -> bytes:
    n = len(payload)
    head = bytes((opcode | (0x80 if fin else 0),))
    head += bytes((0x80 | n,)) if n < 126 else bytes((0x80 | 126,)) + struct.pack("!H", n)
    return head + MASK + wf.unmask(payload, MASK)


def frames_of(data: bytes, max_size: int = MAX_CLIENT_MESSAGE_BYTES) -> list[Any]:
    """What the reader and the message assembler make of ``data``: kinds, until an error."""
    reader, messages = wf.FrameReader(max_size), wf.Messages(max_size)
    reader.feed(data)
    out: list[Any] = []
    try:
        while (f := reader.next()) is not None:
            out.append(messages.take(f)[0] if f.opcode in wf.DATA_OPCODES else f.opcode)
    except wf.FrameError as exc:
        out.append(exc.code)
    return out


def test_a_fragmented_message_past_the_message_limit_fails_with_1009() -> None:
    """Each fragment within the frame limit, the message they make over it: 1009 at the
    fragment that passes the limit, nothing parsed after it."""
    start = masked(wf.OP_BINARY, bytes(1000), fin=False)
    more = masked(wf.OP_CONT, bytes(1000), fin=False)
    assert frames_of(start + more) == [wf.REFUSED, wf.NOTHING]              # 2000 B: within
    assert frames_of(start + more + more + more) == [wf.REFUSED, wf.NOTHING, wf.CLOSE_TOO_BIG]
    text = masked(wf.OP_TEXT, b"a" * 2048, fin=False)
    assert frames_of(text + masked(wf.OP_CONT, b"b")) == [wf.REFUSED, wf.CLOSE_TOO_BIG]
    # A message that ends within the limit, then another: each counted on its own.
    whole = masked(wf.OP_BINARY, bytes(1500), fin=False) + masked(wf.OP_CONT, bytes(500))
    assert frames_of(whole * 3) == [wf.REFUSED, wf.NOTHING] * 3


class FakeTransport:
    """Just enough of an asyncio transport for the shell: what is written, and reading."""

    def __init__(self) -> None:
        self.written = bytearray()
        self.reading = True
        self.pauses = 0

    def get_extra_info(self, name: str, default: Any = None) -> Any:
        return ("127.0.0.1", 5) if name == "peername" else default

    def write(self, data: bytes) -> None:
        self.written += data

    def pause_reading(self) -> None:
        self.reading = False
        self.pauses += 1

    def resume_reading(self) -> None:
        self.reading = True

    def is_closing(self) -> bool:
        return False

    def get_write_buffer_size(self) -> int:
        return 0

    def can_write_eof(self) -> bool:
        return True

    def write_eof(self) -> None:
        pass

    def abort(self) -> None:
        pass

    def close(self) -> None:
        pass


class CountingSession:
    """A session that takes every event and asks nothing."""

    def __init__(self) -> None:
        from emolink.hub.session import State
        self.state = State.JOINED
        self.events: list[Any] = []

    def receive(self, event: Any, now: float) -> list[Any]:
        self.events.append(event)
        return []


def test_one_read_of_many_frames_is_handled_a_bounded_batch_a_turn() -> None:
    """5000 pongs in one read: the shell handles ``MAX_FRAMES_PER_READ`` of them, pauses
    reading and leaves the rest to the loop's next turns (other connections go in between);
    all are handled in the end and reading resumes."""
    from emolink.hub.shell import Conn, Limits

    async def main() -> None:
        conn = Conn(None, Limits(5.0, 2.0, 1 << 16, 0), 1)   # type: ignore[arg-type]
        t = FakeTransport()
        conn.transport = t                                    # type: ignore[assignment]
        session = CountingSession()
        conn.session = session                                # type: ignore[assignment]
        conn.data_received(masked(wf.OP_PONG, b"") * 5000)
        assert len(session.events) == MAX_FRAMES_PER_READ and not t.reading
        turns = 0
        while len(session.events) < 5000 and turns < 1000:
            await asyncio.sleep(0)
            turns += 1
        assert len(session.events) == 5000 and t.reading
        assert turns >= 5000 // MAX_FRAMES_PER_READ and t.pauses == 1
        assert all(isinstance(e, PongIn) for e in session.events)
        conn.data_received(masked(wf.OP_BINARY, b"", fin=False)
                           + masked(wf.OP_CONT, b"", fin=False) + masked(wf.OP_CONT, b""))
        assert [type(e).__name__ for e in session.events[5000:]] == ["Refused", "Fragment",
                                                                     "Fragment"]
        assert isinstance(session.events[-1], Fragment)
    run(main())


class HonestRoom:
    """A raw sender moving its point every 50 ms and a raw viewer: when each point arrived."""

    def __init__(self) -> None:
        self.sent: dict[int, float] = {}
        self.late: list[float] = []
        self.k = 0

    def on_message(self, peer: RawPeer, payload: bytes, now: float) -> None:
        msg = parse_hub(payload, 2)
        if isinstance(msg, Frame) and not msg.full:
            for i in range(0, len(msg.points) - 3, 4):
                k = msg.points[i + 2] + 251 * msg.points[i + 3]
                for j in [j for j in self.sent if j <= k]:
                    self.late.append(now - self.sent.pop(j))

    async def start(self, port: int) -> None:
        loop = asyncio.get_running_loop()
        _, self.viewer = await loop.create_connection(
            lambda: RawPeer(f"127.0.0.1:{port}", "honest", "v", ROLE_VIEW, None,
                            self.on_message), "127.0.0.1", port)
        _, self.sender = await loop.create_connection(
            lambda: RawPeer(f"127.0.0.1:{port}", "honest", "s", ROLE_SEND, None),
            "127.0.0.1", port)
        await asyncio.gather(self.viewer.joined, self.sender.joined)
        self.task = asyncio.ensure_future(self.move())

    async def move(self) -> None:
        while self.k < 60000:
            self.k += 1
            self.sent[self.k] = time.monotonic()
            self.sender.send(point_frame(bytes((self.k % 251, self.k // 251))))
            await asyncio.sleep(0.05)

    def stop(self) -> None:
        self.task.cancel()
        for p in (self.viewer, self.sender):
            if p.transport is not None:
                p.transport.abort()


async def flood(port: int, kind: str, seconds: float) -> tuple[list[object], int | None, float]:
    """Join and write ``kind``'s flood as fast as the hub takes it, reading all along, until
    the hub's close (its FIN or reset) or ``seconds``: (messages, close code, seconds taken)."""
    first, block = flood_bytes(kind)
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    got = bytearray()

    async def read() -> None:
        with contextlib.suppress(ConnectionError, OSError):
            while chunk := await reader.read(65536):
                got.extend(chunk)
    reading = asyncio.ensure_future(read())
    t0 = time.monotonic()
    writer.write(UPGRADE + frame(Hello("flood", "f", ROLE_SEND).serialize()) + first)
    with contextlib.suppress(ConnectionError, OSError, TimeoutError, RuntimeError):
        while not reading.done() and time.monotonic() - t0 < seconds:
            writer.write(block)
            await asyncio.wait_for(writer.drain(), 1.0)
            await asyncio.sleep(0)
    with contextlib.suppress(TimeoutError):
        await asyncio.wait_for(reading, max(0.1, seconds - (time.monotonic() - t0)))
    took = time.monotonic() - t0
    writer.transport.abort()
    data = bytes(got)
    messages, close = hub_messages(data[data.find(b"\r\n\r\n") + 4:])
    return messages, close, took


@pytest.mark.parametrize("kind", ["continuation", "pong", "fragment"])
def test_a_frame_flood_is_closed_within_seconds_and_the_honest_room_goes_on(kind: str) -> None:
    """Empty continuation frames and unsolicited pongs go over their rate: ERROR RATE and
    1008; a fragmented message growing 2048 bytes a frame passes the message limit: 1009.
    Each flood was parsed for as long as it lasted, without a close, while the honest room's
    points waited seconds. Bounds generous for a loaded machine: the close in seconds, the
    honest points flowing meanwhile."""
    async def main() -> None:
        async with running_hub() as hub:
            honest = HonestRoom()
            await honest.start(hub.port)
            try:
                await asyncio.sleep(0.5)
                before = len(honest.late)
                messages, close, took = await flood(hub.port, kind, 8.0)
                if kind == "fragment":
                    assert close == CloseCode.TOO_BIG, (close, took)
                else:
                    assert close == CloseCode.POLICY, (close, took)
                    assert errors_in(messages)[-1:] == [ErrorCode.RATE]
                assert took < 4.0, took
                await asyncio.sleep(1.0)
                lat = sorted(honest.late[before:])
                assert len(lat) >= 10, len(lat)                   # points kept flowing
                assert lat[len(lat) // 2] < 0.5, lat              # median well under a second
                await until(lambda: not any(r.name == "flood" for r in hub.rooms.values()),
                            what="the flooder left")
            finally:
                honest.stop()
    run(main(), 60)


def test_pong_and_continuation_budgets_are_the_documented_ones() -> None:
    """protocol.md's limits table names these rates; a change to them changes the table."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "protocol.md").read_text()
    assert f"bursts of {PONG_BURST:g}" in text and f"bursts of {FRAGMENT_BURST:g}" in text
