"""The poor-link bench's parts that need no root: its delay proxy on real loopback sockets,
and the pure functions that turn its logs into figures."""

from __future__ import annotations

import asyncio
import time

import numpy as np

from benchmarks.netlink import analyse
from benchmarks.netlink.proxy import DelayProxy


async def _through_proxy(delay: float, jitter: float, chunks: int) -> tuple[bytes, list[float]]:
    """Send numbered chunks through the proxy to a server that records arrival times."""
    got = bytearray()
    arrivals: list[float] = []
    done = asyncio.Event()

    async def serve(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        while data := await reader.read(65536):
            got.extend(data)
            arrivals.extend([time.monotonic()] * len(data))
            if len(got) >= chunks * 4:
                done.set()
        writer.close()

    server = await asyncio.start_server(serve, "127.0.0.1", 0)
    proxy = DelayProxy(("127.0.0.1", server.sockets[0].getsockname()[1]), delay, jitter, seed=1)
    await proxy.start()
    _, writer = await asyncio.open_connection("127.0.0.1", proxy.port)
    sent: list[float] = []
    for i in range(chunks):
        writer.write(i.to_bytes(4, "big"))
        await writer.drain()
        sent.extend([time.monotonic()] * 4)
        await asyncio.sleep(0.005)
    await asyncio.wait_for(done.wait(), 10)
    writer.close()
    await proxy.close()
    server.close()
    return bytes(got), [a - s for a, s in zip(arrivals, sent, strict=True)]


def test_the_proxy_delays_with_jitter_and_keeps_order() -> None:
    got, delays = asyncio.run(_through_proxy(0.2, 0.1, 60))
    assert [int.from_bytes(got[i:i + 4], "big") for i in range(0, len(got), 4)] == list(range(60))
    assert min(delays) >= 0.095, min(delays)          # never earlier than delay - jitter
    assert max(delays) <= 0.45, max(delays)
    assert np.std(delays) > 0.01                       # the jitter is there


def test_a_move_shown_late_or_superseded() -> None:
    move_t = np.array([0.0, 1.0, 2.0])
    move_q = np.array([10, 20, 30])
    # Move 0 shown at 0.4 (and again later: not counted twice), move 1 never, move 2 at 2.5.
    seen_t = np.array([0.4, 0.9, 2.5])
    seen_q = np.array([10, 10, 30])
    assert analyse.move_latencies(move_t, move_q, seen_t, seen_q) == [0.4, 0.5]


def test_staleness_is_the_age_of_the_first_point_not_shown() -> None:
    hist = analyse.History(np.array([1, 1, 1]), np.array([5, 6, 7]), np.array([0.0, 1.0, 2.0]))
    assert hist.staleness(1, 7, 2.5) == 0.0            # shows the latest
    assert hist.staleness(1, 5, 2.5) == 1.5            # missed the send at 1.0
    assert hist.staleness(1, None, 2.5) == 2.5         # absent: behind since the first
    assert hist.staleness(1, 5, -1.0) is None          # nothing sent yet


def test_convergence_counts_last_points_and_when_all_were_shown() -> None:
    last = {1: 7, 2: 9}
    table_t = np.array([10.0, 11.0, 12.0])
    table_n = np.array([2, 2, 2])
    table_id = np.array([1, 2, 1, 2, 1, 2])
    table_q = np.array([7, 8, 7, 9, 7, 9])
    assert analyse.converged(last, table_t, table_n, table_id, table_q, 10.5) == (2, 2, 0.5)
    assert analyse.converged({1: 7, 2: 8, 3: 1}, table_t, table_n, table_id, table_q, 9.0)[:2] \
        == (1, 3)


def test_a_stall_seen_by_a_client() -> None:
    # t, stalled, reconnects, pid: joined as 4; the link goes at 10 and is back at 30; the
    # client notices at 26, is joined again (as 5) at 33.
    rows = [[t, float(26 <= t < 33), float(t >= 26), 4.0 if t < 33 else 5.0]
            for t in np.arange(0.0, 40.0, 1.0)]
    v = analyse.stall_view(np.array(rows), 1, 10.0, 30.0, 40.0)
    assert (v.noticed_s, v.back_s, v.ids) == (16.0, 3.0, [4, 5])


def test_the_hub_s_own_closes_from_metrics() -> None:
    before = 'emolink_hub_closes_total{code="1006",reason="peer"} 3.0\n'
    after = ('emolink_hub_closes_total{code="1006",reason="peer"} 5.0\n'
             'emolink_hub_closes_total{code="1006",reason="dropped"} 2.0\n')
    assert analyse.hub_cuts(before, after) == 2


def test_fresh_point_after_the_link_returns() -> None:
    move_t = np.array([0.0, 5.0, 9.0])
    move_q = np.array([1, 2, 3])
    # Back at 6: the point then was move 1 (2); shown at 7.5.
    assert analyse.fresh_after(move_t, move_q, np.array([6.5, 7.5]), np.array([1, 2]), 6.0) \
        == 1.5


def test_the_proxy_sees_which_side_began_the_close() -> None:
    from benchmarks.netlink.proxy import CloseWatch

    watch = CloseWatch()
    stream = (b"HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\n\r\n"
              + b"\x82\x7e\x01\x00" + bytes(256)          # a 256-byte binary frame
              + b"\x88\x02\x0f\xa0")                      # close 4000
    for i in range(0, len(stream), 7):                    # in pieces across frame bounds
        watch.feed(stream[i:i + 7], float(i))             # 'now' is the piece's offset
        if i + 7 < len(stream) - 4:
            assert watch.closed_at is None, i             # not fooled by the payload
    close_at = len(stream) - 4
    assert watch.closed_at is not None and close_at - 7 < watch.closed_at <= close_at
    masked = CloseWatch()
    masked.feed(b"GET / HTTP/1.1\r\n\r\n" + b"\x82\x8a" + bytes(14), 1.0)   # masked POINT
    assert masked.closed_at is None
    masked.feed(b"\x88\x82" + bytes(6), 2.0)
    assert masked.closed_at == 2.0
