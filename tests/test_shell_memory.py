"""The shell without sockets: a ``Conn`` on a fake transport, fed byte streams by the test (h11's
way of testing a connection through memory), under a real ``Hub`` that is not listening.

The main property: the hot path (a read that is one whole small binary frame goes to
``Session.point`` with its header checked in the shell) changes nothing but the cost. Random
streams of frames, valid and not, split into reads anywhere, go through a ``Conn`` with the hot
path on and through one with it off; what the hub wrote, the session's state, the hub's counters,
the room and the point bucket must be the same."""

from __future__ import annotations

import asyncio
import struct
from dataclasses import dataclass, field
from typing import Any

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from benchmarks.hostile import UPGRADE
from benchmarks.rawclient import client_frame
from emolink.hub import shell
from emolink.hub.config import HubConfig
from emolink.hub.server import Hub
from emolink.protocol import Hello, Kick


class Clock:
    """The shell's ``time`` module, as the test sets it: every read happens at ``now``."""

    now = 100.0

    @classmethod
    def monotonic(cls) -> float:
        return cls.now


@dataclass
class FakeTransport:
    """What ``Conn`` uses of an asyncio transport, in memory: writes collect in ``out``."""

    conn: Any = None
    out: bytearray = field(default_factory=bytearray)
    closing: bool = False
    eof: bool = False
    paused: bool = False

    def get_extra_info(self, name: str, default: object = None) -> object:
        return ("127.0.0.1", 40000) if name == "peername" else default

    def write(self, data: bytes) -> None:
        self.out += data

    def get_write_buffer_size(self) -> int:
        return 0

    def is_closing(self) -> bool:
        return self.closing

    def _gone(self) -> None:
        if not self.closing:
            self.closing = True
            asyncio.get_running_loop().call_soon(self.conn.connection_lost, None)

    def close(self) -> None:
        self._gone()

    def abort(self) -> None:
        self._gone()

    def can_write_eof(self) -> bool:
        return True

    def write_eof(self) -> None:
        self.eof = True

    def pause_reading(self) -> None:
        self.paused = True

    def resume_reading(self) -> None:
        self.paused = False


def open_conn(hub: Hub, hot: bool) -> tuple[shell.Conn, FakeTransport]:
    hub.epoch = hub.directory.epoch = 0x1234ABCD      # (random per hub: the WELCOME carries it)
    conn = shell.Conn(hub, hub.shell_limits, 1)
    conn.hot_path = hot
    hub.connections[conn.id] = conn
    transport = FakeTransport(conn)
    conn.connection_made(transport)  # type: ignore[arg-type]
    return conn, transport


async def settle() -> None:
    for _ in range(5):                  # a read over MAX_FRAMES_PER_READ goes on next turn
        await asyncio.sleep(0)


def after_http(out: bytes) -> bytes:
    """What the hub wrote after its HTTP response (whose Date header is the wall clock's)."""
    end = out.find(b"\r\n\r\n")
    return out[end + 4:] if end >= 0 else out


def observed(hub: Hub, conn: shell.Conn, transport: FakeTransport) -> object:
    session = conn.session
    room = hub.rooms.get("r")
    bucket = session.points if session is not None else None
    return (after_http(bytes(transport.out)), transport.closing, transport.eof,
            session.state if session is not None else None,
            session.bad if session is not None else None,
            hub.stats.points_in, dict(hub.stats.errors), dict(hub.stats.closes),
            None if bucket is None else (bucket.due, bucket.window_start, bucket.excess),
            None if room is None else sorted((p.pid, p.record, p.stale)
                                             for p in room.participants.values()))


def _frames() -> st.SearchStrategy[bytes]:
    q2 = st.binary(min_size=2, max_size=2)
    point = q2.map(lambda q: client_frame(b"\xc4\x02" + q))
    return st.one_of(
        *[point] * 12,                                              # mostly points
        st.binary(min_size=1, max_size=4).map(                       # any bin, any length
            lambda q: client_frame(b"\xc4" + bytes([len(q)]) + q)),
        st.integers(1, 65535).map(lambda pid: client_frame(Kick(pid).serialize())),
        st.binary(max_size=12).map(client_frame),                   # any payload
        st.binary(max_size=8).map(lambda p: client_frame(p, opcode=1)),   # text
        st.binary(max_size=8).map(lambda p: client_frame(p, opcode=9)),   # ping
        st.just(client_frame(b"", opcode=10)),                      # pong
        q2.map(lambda q: bytes([0x02, 0x84]) + b"\0" * 4 + b"\xc4\x02" + q[:2]
               + bytes([0x80, 0x80]) + b"\0" * 4),                  # fragmented, then FIN
        st.just(bytes([0x80, 0x80]) + b"\0" * 4),                   # a stray continuation
        st.binary(min_size=2, max_size=6),                          # framing garbage
        st.just(client_frame(struct.pack("!H", 1000), opcode=8)),   # close
    )


@given(frames=st.lists(_frames(), max_size=40),
       cuts=st.lists(st.integers(0, 600), max_size=12),
       paces=st.lists(st.sampled_from([0.0, 0.001, 0.04, 0.5, 12.0]), max_size=60))
@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@example(frames=[client_frame(b"\xc4\x02" + bytes([i, 7])) for i in range(8)], cuts=[],
         paces=[0.0])   # a flood of points, each read alone: the bucket was taken twice
def test_the_hot_path_changes_nothing_but_the_cost(frames: list[bytes], cuts: list[int],
                                                    paces: list[float]) -> None:
    hello = client_frame(Hello("r", "a", 3).serialize())
    stream = hello + b"".join(frames)
    points = sorted({c for c in cuts if 0 < c < len(stream)})
    # Reads: the upgrade alone, then the stream cut at ``points``, and each frame of it read
    # alone as often as not (the hot path only sees whole frames in a read of their own).
    reads = [UPGRADE]
    at = 0
    for c in [*points, len(stream)]:
        reads.append(stream[at:c])
        at = c
    if len(points) % 2 == 0:
        reads = [UPGRADE, hello, *frames]

    async def run(hot: bool) -> object:
        hub = Hub(HubConfig(abuse_limit=3, point_burst=2.0, point_rate=5.0))
        conn, transport = open_conn(hub, hot)
        Clock.now = 100.0
        for i, data in enumerate(reads):
            Clock.now += paces[i % len(paces)] if paces else 0.0
            if not transport.closing and data:
                conn.data_received(data)
                await settle()
        return observed(hub, conn, transport)

    original = shell.time
    shell.time = Clock  # type: ignore[assignment]
    try:
        on, off = asyncio.run(run(True)), asyncio.run(run(False))
    finally:
        shell.time = original
    assert on == off


@pytest.mark.parametrize("hot", [True, False])
def test_a_conn_in_memory_joins_takes_points_and_closes_with_a_reason(hot: bool) -> None:
    async def main() -> None:
        hub = Hub(HubConfig())
        conn, transport = open_conn(hub, hot)
        conn.data_received(UPGRADE)
        assert bytes(transport.out).startswith(b"HTTP/1.1 101")
        conn.data_received(client_frame(Hello("r", "a", 1).serialize()))
        conn.data_received(client_frame(b"\xc4\x02\x10\x20"))
        await settle()
        room = hub.rooms["r"]
        [p] = room.participants.values()
        assert p.record == p.head + b"\x10\x20" and hub.stats.points_in == 1
        conn.data_received(client_frame(b"x", opcode=1))           # a text frame: refused
        conn.data_received(client_frame(struct.pack("!H", 1000), opcode=8))
        await settle()
        assert transport.closing and not hub.rooms
    asyncio.run(main())


def test_the_sweeps_parts_stay_even_whoever_leaves() -> None:
    """The sweep looks at a tenth of the connections every 50 ms; a client that opened 1000 and
    kept every tenth put all it kept into one part (by id), so one look held them all again.
    A round deals them out again."""
    from emolink.hub.server import SWEEP_PARTS

    async def main() -> None:
        hub = Hub(HubConfig())
        conns = [shell.Conn(hub, hub.shell_limits, k) for k in range(1, 1001)]
        for k, conn in enumerate(conns):
            hub.accept(conn, f"10.0.{k // 200}.{k % 200}")
        for k, conn in enumerate(conns):
            if k % SWEEP_PARTS:
                hub.closed(conn)
        sizes = sorted(len(p) for p in hub._sweep_parts)
        hub._even_parts()
        assert sorted(len(p) for p in hub._sweep_parts) == [10] * SWEEP_PARTS, sizes
        assert {c for p in hub._sweep_parts for c in p} == {c.id for c in conns[::10]}
    asyncio.run(main())
