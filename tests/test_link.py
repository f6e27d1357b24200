"""Slow is not dead: the link meter fed samples, the room's pacing and heartbeats in memory, and
a slow reader over a real socket that is paced, never cut, and converges."""

from __future__ import annotations

import asyncio
import socket

import msgpack

from benchmarks.hostile import UPGRADE, frame, hub_messages
from emolink.hub.link import LinkMeter, LinkSample
from emolink.protocol import Frame, Hello, HelloOptions, Status, parse_hub, quantise
from emolink.receiver import ParticipantTable
from emolink.sender import Sender

from .helpers import MemoryViewer, make_room, run, running_hub, tick, until


def feed(m: LinkMeter, s: LinkSample) -> None:
    """A reading, then a tick asking whether the viewer must wait (as the hub's do)."""
    m.sample(s)
    m.blocked(0, s.at)


def test_a_link_of_small_frames_is_read_with_its_headers() -> None:
    """20 frames of 60 B a second fill a 2.2 KB/s link: as much again goes in TCP/IP headers.
    Read as payload alone (1.2 KB/s) the link would seem to carry 5 frames a second; it carries
    more than 10 of them."""
    m = LinkMeter(max_backlog_s=0.5)
    for k in range(7):
        feed(m, LinkSample(0.5 * k, acked=600 * k, kernel=400, unsent=120, delivered=10 * k,
                           rtt=0.2, min_rtt=0.01))
        for _ in range(10):
            m.sent(60)
    assert m.measured and abs(m.rate - 2240) < 1, m.rate    # (600 + 10 * 52) B each 0.5 s
    assert m.frame_hz() == 10.0         # 10 * (60 + 52) <= 0.7 * 2240 < 20 * (60 + 52)


def test_tcp_info_is_read_at_the_kernels_offsets() -> None:
    """``link_sample`` on a real loopback connection's ``struct tcp_info``: ten small writes,
    read by the peer, are 10 segments and 600 bytes acknowledged, with IPv4 + TCP + timestamp
    headers (52 B); a struct from an older kernel (192 bytes) has no segment count."""
    import time

    from emolink.hub.link import TCP_INFO_BYTES, link_sample
    from emolink.hub.shell import TCP_INFO
    assert TCP_INFO is not None
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    client = socket.create_connection(server.getsockname())
    peer, _ = server.accept()
    try:
        client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        got = 0
        for _ in range(10):
            client.send(b"x" * 60)
            while got % 60 or got < 60 * (_ + 1):
                got += len(peer.recv(4096))
            time.sleep(0.01)                       # each its own segment, acknowledged
        time.sleep(0.05)
        info = client.getsockopt(socket.IPPROTO_TCP, TCP_INFO, TCP_INFO_BYTES)
        s = link_sample(1.0, info, 0, 0)
        assert s.acked >= 600 and s.delivered >= 10 and s.header == 52, s
        assert link_sample(1.0, info, 0, 0, ipv6=True).header == 72
        assert link_sample(1.0, info[:192], 0, 0).delivered == 0
        stamps_off = bytearray(info)
        stamps_off[5] &= ~1
        assert link_sample(1.0, bytes(stamps_off), 0, 0).header == 40
    finally:
        for sock in (client, peer, server):
            sock.close()


def test_the_meter_reads_the_rate_only_while_the_link_is_backlogged() -> None:
    m = LinkMeter(max_backlog_s=0.5)
    for _ in range(30):
        m.sent(1200)                    # 1.2 KB frames: ~0.5 s of this link each
    feed(m, LinkSample(0.0, acked=0, kernel=7000, unsent=6000))
    feed(m, LinkSample(1.0, acked=2500, kernel=5000, unsent=4000))   # GPRS: 2.5 KB/s ...
    assert not m.measured               # ... but 2500 B is two segments: a read needs more
    m.sample(LinkSample(2.0, acked=5000, kernel=4000, unsent=3000))
    assert m.measured and abs(m.rate - 2500) < 1
    # 5000 B queued leave in full segments, 52 B of headers each 1448 B: 2.07 s at 2.5 KB/s.
    assert m.blocked(0, 2.0) and round(m.backlog_seconds(1000, 2.0), 2) == 2.07
    assert not m.blocked(0, 4.0)        # drained by now at that rate
    assert m.frame_hz() == 1.0          # (1200 + 52) * 2 > 0.7 * 2500
    idle = LinkMeter()
    idle.sample(LinkSample(0.0, 0, 0))
    idle.sample(LinkSample(1.0, 60, 0))     # app-limited: 60 B/s says nothing of the link
    assert not idle.measured and idle.frame_hz() == 20.0 and not idle.blocked(0, 1.0)


def test_a_link_that_clears_is_probed_upwards_and_a_silent_one_is_not_moving() -> None:
    m = LinkMeter()
    feed(m, LinkSample(0.0, 0, 5000, unsent=4000))
    feed(m, LinkSample(1.0, 2000, 5000, unsent=4000))
    feed(m, LinkSample(2.0, 4000, 5000, unsent=4000))
    hz = [m.frame_hz()]
    for k in range(3, 12):              # the queue clears and stays clear: the link is faster
        m.sample(LinkSample(float(k), 4000 + 3000 * k, 0))
        hz.append(m.frame_hz())
    assert hz[0] < 20.0 and hz[-1] == 20.0 and hz == sorted(hz)
    assert m.progressing(11.5, heard=0.0, dead_after=5.0)
    m.sample(LinkSample(12.0, 35000, 800, unsent=500))   # something queued ...
    m.sample(LinkSample(30.0, 35000, 900, unsent=600))   # ... and nothing acknowledged since
    assert not m.progressing(30.0, heard=0.0, dead_after=5.0)
    assert m.progressing(30.0, heard=28.0, dead_after=5.0)   # but it spoke


def test_a_slow_links_reads_are_not_thrown_by_whole_segments() -> None:
    """GPRS acknowledges a 1225-byte segment every half second: read every 0.5 s while
    backlogged, some reads see none and some two. The rate stays near the link's."""
    m = LinkMeter()
    acked = 0
    for k, segments in enumerate([0, 1, 2, 0, 1, 0, 2, 1, 0, 2, 1, 1, 0, 2] * 2):
        acked += 1225 * segments
        feed(m, LinkSample(0.5 * k, acked, kernel=5000, unsent=1000))
        if m.measured:
            assert 1200 < m.rate < 3700, (k, m.rate)
    assert m.measured


def test_a_clear_slow_link_is_not_probed_far_past_its_last_read() -> None:
    """Once read at 2.4 KB/s, a link that carries 1 KB frames once a second with its queue
    clear (a shaper's burst lets each pass at once) is probed at most a quarter higher: an
    estimate of several times the link lets seconds of frames queue before the next read."""
    m = LinkMeter()
    for k in range(5):
        feed(m, LinkSample(0.5 * k, 1200 * k, kernel=6000, unsent=2000))
    assert m.measured and 2000 < m.rate < 2600
    for k in range(5, 65):             # 30 s
        if k % 2:
            m.sent(1000)
        m.sample(LinkSample(0.5 * k, 1200 * 5 + 500 * (k - 5), kernel=0))
    assert m.rate <= 1.25 * 2400 and m.frame_hz() == 1.0


def test_bytes_in_flight_on_a_long_path_are_not_a_read_of_its_rate() -> None:
    """20 frames a second over a 150 ms round trip always have some in flight; with round
    trips at the path's least, they say the link keeps up, not what its rate is."""
    m = LinkMeter()
    for k in range(20):
        m.sample(LinkSample(0.5 * k, 3000 * k, kernel=1100, rtt=0.155, min_rtt=0.15))
    assert not m.measured and m.frame_hz() == 20.0
    feed(m, LinkSample(10.0, 60000, kernel=6000, rtt=0.9, min_rtt=0.15))   # a queue now
    feed(m, LinkSample(11.0, 62000, kernel=6000, rtt=1.0, min_rtt=0.15))
    feed(m, LinkSample(12.0, 64000, kernel=6000, rtt=1.0, min_rtt=0.15))
    assert m.measured and abs(m.rate - 2000) < 1


def test_a_fast_link_with_long_jittery_round_trips_keeps_its_frame_rate() -> None:
    """A Wi-Fi or a long path: round trips of 300 ms (jittery: 60 ms over their least of
    240 ms) keep 20 frames a second of 150 bytes in flight at every reading. What was sent is
    all the link was given: no rung is taken off for it (that would send less, read less,
    and spiral down)."""
    m = LinkMeter()
    acked = 0
    for k in range(120):                # 60 s, a reading every 0.5 s
        for _ in range(10):
            m.sent(150)
        acked += 1500
        feed(m, LinkSample(0.5 * k, acked, kernel=900 + 150 * (k % 3), busy=0.5 * k * 0.9,
                           rtt=0.3, min_rtt=0.24))
    assert m.frame_hz() == 20.0 and not m.blocked(900, 60.0)


def test_a_paced_viewer_gets_at_most_its_rate_and_always_the_latest() -> None:
    room = make_room()
    fast, slow = MemoryViewer(room, "fast"), MemoryViewer(room, "slow")
    room.join("s", Hello("r", "s", 1), 0.0)
    room.pace("slow", 2.0)
    for k in range(1, 41):              # 2 s of ticks at 20 Hz, the point moving every tick
        room.point("s", quantise([k / 40, 0.0]), k * 0.05)
        tick(room, [fast, slow], k * 0.05)
    assert len(fast.frames()) - 1 == 40           # every tick (after its snapshot)
    assert 3 <= len(slow.frames()) - 1 <= 5       # ~2 a second
    tick(room, [fast, slow], 2.6)
    assert slow.table.snapshot() == fast.table.snapshot() == {1: quantise([1.0, 0.0])}


def test_everyone_hears_something_every_second_in_a_still_room() -> None:
    room = make_room()
    v = MemoryViewer(room, "v")
    room.join("s", Hello("r", "s", 1), 0.0)
    statuses: list[float] = []
    t = 0.0
    for _ in range(100):                # 5 s at 20 Hz, nothing changing after the join
        t += 0.05
        out = room.tick(t, lambda k: False)
        for data, keys in out.sends:
            if "v" in keys:
                v.receive(data)
            if "s" in keys:
                assert isinstance(parse_hub(data), Status)
                statuses.append(t)
    frames = v.frames()
    assert 5 <= len(frames) <= 8                  # the snapshot, a join, then ~1 a second
    empty = [f for f in frames[2:] if not (f.points or f.joins or f.leaves or f.stale)]
    assert len(empty) >= 3
    gaps = [b - a for a, b in zip(statuses, statuses[1:], strict=False)]
    assert len(statuses) >= 5 and max(gaps) <= 1.05


def test_a_blocked_viewer_is_closed_only_when_its_link_stops_moving() -> None:
    room = make_room(slow_close=2.0)
    v = MemoryViewer(room, "v")
    room.join("s", Hello("r", "s", 1), 0.0)
    v.blocked = True
    moving = {"v": True}
    for k in range(1, 101):             # 5 s blocked but moving: slow, not dead
        room.point("s", quantise([k % 2, 0]), k * 0.05)
        assert room.tick(k * 0.05, lambda c: True, lambda c: moving[c]).close == []
    moving["v"] = False
    assert room.tick(5.1, lambda c: True, lambda c: moving[c]).close == ["v"]


async def slow_reader(port: int, rate_bps: int, seconds: float, table: ParticipantTable,
                      rates: list[float] | None = None) -> list[Frame]:
    """A viewer that takes ``rate_bps`` bytes a second off a socket with a small receive buffer
    (its kernel acknowledges no faster): a slow link, as the hub sees it."""
    loop = asyncio.get_running_loop()
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 2048)
    sock.setblocking(False)
    await loop.sock_connect(sock, ("127.0.0.1", port))
    hello = Hello("slow", "v", 2, options=HelloOptions(resume_asked=False, rate=True))
    await loop.sock_sendall(sock, UPGRADE + frame(hello.serialize()))
    data = b""
    start = loop.time()
    end = start + seconds
    beat = 0.0
    while loop.time() < end:
        if loop.time() - beat > 1.0:      # an unsolicited pong (RFC 6455 5.5.3): alive, not fast
            beat = loop.time()
            await loop.sock_sendall(sock, frame(b"", opcode=10))
        # The allowance follows the clock, not the loop's turns: on a loaded machine a late turn
        # takes what the link carried meanwhile, as a real slow link would have.
        allowance = int(rate_bps * (loop.time() - start)) - len(data)
        try:
            if allowance > 0:
                data += sock.recv(allowance)
        except BlockingIOError:
            pass
        await asyncio.sleep(0.1)
    sock.close()
    frames = []
    for m in hub_messages(data[data.find(b"\r\n\r\n") + 4:])[0]:
        if isinstance(m, list) and m and m[0] == 21 and rates is not None:
            rates.append(m[1])
        if isinstance(m, list) and m and m[0] == 17:
            f = parse_hub(msgpack.packb(m), 2)
            assert isinstance(f, Frame)
            table.apply(f, 0.0)
            frames.append(f)
    return frames


def test_a_slow_reader_is_paced_never_cut_and_gets_the_latest_points() -> None:
    async def main() -> None:
        # Patience 4 s (10 by default): a shut window is probed by the kernel with a doubling
        # backoff, so the hub may see a window that opened a second or more late.
        async with running_hub(ping_interval=2.0, ping_timeout=2.0, slow_close=4.0) as hub:
            senders = [Sender(hub.url, "slow", f"s{i:02d}-with-a-longer-name", rate=20)
                       for i in range(40)]
            for s in senders:
                s.start()
            await asyncio.gather(*(s.wait_connected() for s in senders))
            table = ParticipantTable(2)

            async def move() -> None:
                t = 0.0
                while t < 6.0:
                    for i, s in enumerate(senders):
                        s.set_point((t * 3 + i) % 2 - 1, (t * 2) % 2 - 1)
                    await asyncio.sleep(0.05)
                    t += 0.05
                for s in senders:
                    s.set_point(0.5, -0.5)

            mover = asyncio.ensure_future(move())
            rates: list[float] = []
            frames = await slow_reader(hub.port, 1500, 12.0, table, rates)  # GPRS-like
            await mover
            assert hub.stats.closed_slow == 0
            assert len(frames) < 12 * 20 / 2          # paced well below the tick rate
            assert rates and min(rates) < 20.0        # and told so (it asked: options.rate)
            want = quantise([0.5, -0.5])
            assert len(table) == 40 and all(q == want for q in table.snapshot().values())
            await asyncio.gather(*(s.close() for s in senders))
    run(main(), 60)


def test_a_still_room_sends_a_viewer_and_a_sender_something_every_second() -> None:
    async def main() -> None:
        async with running_hub() as hub, Sender(hub.url, "still", "a") as s:
            from emolink.receiver import Receiver
            async with Receiver(hub.url, "still") as r:
                await asyncio.gather(s.wait_connected(), r.wait_connected())
                s.set_point(0.2, 0.2)
                await until(lambda: len(r.table) == 1)
                f0 = r.frames
                await asyncio.sleep(3.2)
                assert r.frames - f0 >= 3           # heartbeats: empty frames, ~1 a second
    run(main())
