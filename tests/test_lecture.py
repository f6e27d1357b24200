"""A lecture's room: subscribed viewers get their participants only, the room's SUMMARY, and
viewers that never subscribe get the whole room up to the full-view limit (protocol.md,
*Subscriptions*). Pure room tests fed events, then a real hub on 127.0.0.1 port 0."""

from __future__ import annotations

import asyncio

import numpy as np

from emolink.hub.subscriptions import NOTHING, Want
from emolink.protocol import (
    FLAG_FULL,
    ErrorCode,
    ErrorMsg,
    Frame,
    Hello,
    MembersAsk,
    Subscribe,
    Summary,
    parse_hub,
    quantise,
)
from emolink.receiver import Receiver
from emolink.sender import Sender

from .helpers import MODEL, MemoryViewer, make_room, run, running_hub, tick, until


def senders(room, names, now=0.0, first=0):  # type: ignore[no-untyped-def]
    for i, name in enumerate(names, first):
        room.join(f"s{i}", Hello("r", name, 1, None), now)
        room.point(f"s{i}", quantise((0.5, 0.5)), now)


def test_a_subscribed_viewer_sees_its_window_and_the_others_the_whole_room() -> None:
    room = make_room()
    senders(room, ["dan", "amy", "cat", "bob"])
    whole, part = MemoryViewer(room, "w"), MemoryViewer(room, "p")
    tick(room, [whole, part], 0.05)
    room.subscribe("p", Want(0, 2))                   # amy, bob
    tick(room, [whole, part], 0.1)
    assert sorted(part.table.names) == ["amy", "bob"]
    assert len(whole.table.names) == 4
    n = len(part.messages)
    room.point("s0", quantise((-0.5, 0.5)), 0.12)     # dan: not in its window
    tick(room, [whole, part], 0.15)
    assert not any(isinstance(m, Frame) and len(m.points) for m in part.messages[n:])
    room.join("s9", Hello("r", "abe", 1, None), 0.16)  # before the window: it shifts
    tick(room, [whole, part], 0.2)
    assert sorted(part.table.names) == ["abe", "amy"] and len(whole.table.names) == 5
    summaries = [m for m in part.messages if isinstance(m, Summary)]
    assert summaries and summaries[0].participants == 4
    assert not any(isinstance(m, Summary) for m in whole.messages)


def test_viewers_of_one_subscription_share_one_encoding() -> None:
    room = make_room()
    senders(room, [f"p{i:03d}" for i in range(50)])
    vs = [MemoryViewer(room, f"v{i}") for i in range(6)]
    tick(room, vs, 0.05)
    for i, v in enumerate(vs):
        room.subscribe(v.key, Want(0, 10) if i % 2 else Want(10, 10))
    tick(room, vs, 0.1)
    room.point("s3", quantise((0.1, 0.1)), 0.11)
    room.point("s15", quantise((0.1, 0.1)), 0.11)
    out = room.tick(0.15, lambda k: False)
    frames = [(parse_hub(d, 2), keys) for d, keys in out.sends]
    groups = [sorted(keys) for m, keys in frames if isinstance(m, Frame)]
    assert groups == [["v1", "v3", "v5"], ["v0", "v2", "v4"]] or \
        groups == [["v0", "v2", "v4"], ["v1", "v3", "v5"]]


def test_past_the_full_view_limit_an_old_viewer_gets_the_summary_and_why() -> None:
    room = make_room(full_view_limit=3)
    senders(room, ["a", "b", "c"])
    old = MemoryViewer(room, "old")
    tick(room, [old], 0.05)
    assert len(old.table.names) == 3                  # at the limit: whole
    senders(room, ["d"], 0.06, first=3)
    room.join("s7", Hello("r", "e", 1, None), 0.06)
    tick(room, [old], 0.1)
    errors = [m for m in old.messages if isinstance(m, ErrorMsg)]
    assert [e.code for e in errors] == [ErrorCode.FULL] and "SUBSCRIBE" in errors[0].text
    assert old.table.names == [] and any(isinstance(m, Summary) for m in old.messages)
    late = MemoryViewer(room, "late", 0.12)             # joins past it: an empty snapshot
    assert late.table.names == []
    room.leave("s7")
    room.leave("s0")
    tick(room, [old, late], 0.15)
    assert old.table.names == []                        # at the limit: not yet whole
    room.leave("s1")
    tick(room, [old, late], 0.2)
    assert old.table.names == []                        # under it, but over it 0.1 s ago
    tick(room, [old, late], 5.2)
    assert sorted(old.table.names) == ["c", "d"]        # under it for 5 s: whole again


def test_a_viewer_past_the_limit_gets_the_summary_at_once_after_its_first_subscribe() -> None:
    """protocol.md: SUMMARY at once after a viewer's first SUBSCRIBE; a viewer past the limit
    (subscribed to nothing by the hub) waited for the room to change (a stranger's client)."""
    room = make_room(full_view_limit=3)
    senders(room, ["a", "b", "c", "d"])
    old = MemoryViewer(room, "old")
    tick(room, [old], 0.05)
    assert any(isinstance(m, Summary) for m in old.messages)
    before = len(old.messages)
    room.subscribe("old", Want(0, 2))
    tick(room, [old], 0.1)                              # the room has not changed
    assert any(isinstance(m, Summary) for m in old.messages[before:])
    room.subscribe("old", Want(2, 2))                   # later ones: no summary at once
    before = len(old.messages)
    tick(room, [old], 0.15)
    assert not any(isinstance(m, Summary) for m in old.messages[before:])


def test_a_request_is_named_as_protocol_md_names_it() -> None:
    from emolink.hub.config import HubConfig, HubStats
    from emolink.hub.directory import HubDirectory
    from emolink.hub.events import Received, Send
    from emolink.hub.limits import SessionLimits
    from emolink.hub.session import Session

    d = HubDirectory(HubConfig(), MODEL, 7, HubStats())
    s = Session(1, d, SessionLimits())
    out = s.receive(Received(MembersAsk(0, 0, 10).serialize()), 0.0)
    texts = [parse_hub(a.data).text for a in out if isinstance(a, Send)]  # type: ignore[union-attr]
    assert texts == ["can't handle MEMBERS before HELLO"]


def test_a_viewer_joining_past_the_limit_just_before_it_shrinks_gets_the_room() -> None:
    """From this session's review: a viewer that joined past the limit got the empty snapshot;
    a sender leaving before the tick took the room under it, and the viewer, never made
    summary-only, got the room's changes against an empty table (for ever)."""
    room = make_room(full_view_limit=3)
    senders(room, ["a", "b", "c", "d"])
    tick(room, [], 0.05)
    late = MemoryViewer(room, "late", 0.06)
    assert late.table.names == []
    room.leave("s3")
    tick(room, [late], 0.1)
    assert sorted(late.table.names) == ["a", "b", "c"]


def test_a_room_flapping_at_the_full_view_limit_sends_no_snapshot_each_time() -> None:
    """A room at the limit with one sender joining and leaving twice a second sent each
    summary-only viewer a snapshot at every dip (a slow one overflowed and was reset) and an
    ERROR FULL at every rise: now the ERROR once, the room whole again only 5 s after its last
    rise and 5 % under the limit, and the snapshot paced like any frame."""
    room = make_room(full_view_limit=20)
    senders(room, [f"p{k:02d}" for k in range(20)])
    old, slow = MemoryViewer(room, "old"), MemoryViewer(room, "slow")
    now = 0.0
    for step in range(40):                              # 10 s of flapping at the limit
        now += 0.25
        if step % 2:
            room.leave("s20")
        else:
            senders(room, ["flap"], now, first=20)
        slow.blocked = step % 2 == 0                    # a slow link, still moving
        assert tick(room, [old, slow], now) == []
    for v in (old, slow):
        errors = [m for m in v.messages if isinstance(m, ErrorMsg)]
        snapshots = [m for m in v.frames() if m.flags & FLAG_FULL and m.joins]
        assert [e.code for e in errors] == [ErrorCode.FULL], v.key      # once
        assert len(snapshots) == 1 and v.table.names == [], v.key      # its join's only
    room.leave("s0")                                    # 19 of 20: under by the margin
    slow.blocked = True
    for _ in range(30):
        now += 0.25
        slow.blocked = now < 17.0                       # its link takes the snapshot later
        tick(room, [old, slow], now)
    assert len(old.table.names) == 19 and len(slow.table.names) == 19


def test_members_pages_a_region() -> None:
    room = make_room()
    senders(room, ["zed", "amy", "bob"])
    room.point("s2", quantise((-0.6, -0.6)), 0.01)
    m = room.members(room.subs.regions.index("happy"), 0, 200)
    assert m.total == 2 and [name for _, name in m.members] == ["amy", "zed"]
    room.join("v", Hello("r", "v", 2, MODEL.id), 0.0)
    room.subscribe("v", NOTHING)
    room.leave("v")
    assert "v" not in room.subs


def test_members_asks_classify_the_room_once_a_tick() -> None:
    """Each MEMBERS ask classified every seat of the room again (200 viewers asking at their
    rate in a room of 3000 held a hub's core): now once a tick (or seat change), the same
    answers."""
    room = make_room()
    senders(room, [f"p{k:04d}" for k in range(3000)])
    calls: list[int] = []
    regions = room.subs.regions

    class Counted:                                      # the room's regions, passes counted
        labels = regions.labels
        index = regions.index

        def classify(self, points: np.ndarray) -> np.ndarray:
            calls.append(len(points))
            return regions.classify(points)
    room.subs.regions = Counted()  # type: ignore[assignment]
    happy = room.subs.regions.index("happy")
    first = [room.members(happy, k * 200, 200) for k in range(100)]
    assert calls == [3000] and first[0].total == 3000   # one pass for the tick's 100 asks
    assert [n for k in range(15) for _, n in first[k].members] == sorted(
        f"p{k:04d}" for k in range(3000))
    room.point("s5", quantise((-0.6, -0.6)), 0.01)      # to sadness, within the tick
    assert room.members(happy, 0, 1).total == 3000 and calls == [3000]
    tick(room, [], 0.05)
    assert room.members(happy, 0, 1).total == 2999 and calls == [3000, 3000]
    room.leave("s9")                                    # a seat gone: classified again at once
    assert room.members(happy, 0, 1).total == 2998 and len(calls) == 3


def test_subscribe_summary_and_members_on_a_real_hub() -> None:
    async def main() -> None:
        async with running_hub(tick_hz=20.0) as hub:
            names = ["dan", "amy", "cat", "bob", "eve"]
            async with Sender(hub.url, "r", names[0]) as s0, \
                    Sender(hub.url, "r", names[1]) as s1, Sender(hub.url, "r", names[2]) as s2, \
                    Sender(hub.url, "r", names[3]) as s3, Sender(hub.url, "r", names[4]) as s4:
                for s, x in zip((s0, s1, s2, s3, s4), (0.5, 0.6, -0.5, 0.7, 0.2), strict=True):
                    s.set_point(x, x)
                got = []
                async with Receiver(hub.url, "r", subscription=Subscribe(0, 2),
                                    on_members=got.append) as r, \
                        Receiver(hub.url, "r") as whole:
                    await until(lambda: sorted(r.table.names) == ["amy", "bob"],
                                what="the window")
                    await until(lambda: r.summary is not None and r.summary.participants == 5,
                                what="the summary")
                    await until(lambda: len(whole.table.names) == 5, what="the whole room")
                    await r.subscribe(Subscribe(0, 0, (r.table.ids[0].item(),)))
                    await until(lambda: len(r.table.names) == 1, what="one id")
                    happy = r.summary.labels.index("happy")
                    await until(lambda: r.summary is not None and r.summary.counts[happy] == 3,
                                what="the points in the summary")
                    await r.ask_members(happy)
                    await until(lambda: bool(got), what="MEMBERS")
                    assert got[0].total == 3
                    assert [n for _, n in got[0].members] == \
                        sorted(n for _, n in got[0].members)
    run(main())


def test_subscribe_from_a_sender_and_over_the_rate_are_refused_on_a_real_hub() -> None:
    async def main() -> None:
        from websockets.asyncio.client import connect
        async with running_hub() as hub, connect(hub.url) as ws:
            await ws.send(Hello("r", "x", 1, None).serialize())
            await ws.recv()                              # WELCOME
            await ws.send(Subscribe(0, 10).serialize())
            while not isinstance(m := parse_hub(await ws.recv()), ErrorMsg):
                pass
            assert m.code == ErrorCode.BAD_STATE
        async with running_hub() as hub, connect(hub.url) as ws:
            await ws.send(Hello("r", "v", 2, MODEL.id).serialize())
            for _ in range(12):
                await ws.send(MembersAsk(0).serialize())
            codes = []
            async def read() -> None:
                while len(codes) < 14:          # WELCOME, the snapshot, 12 answers
                    m = parse_hub(await ws.recv())
                    codes.append(m.code if isinstance(m, ErrorMsg) else type(m).__name__)
            await asyncio.wait_for(read(), 5)
            assert codes.count("Members") == 10 and codes.count(ErrorCode.RATE) == 2
    run(main())


def test_a_subscribed_viewer_whose_window_is_still_hears_at_least_every_second() -> None:
    # Its window (amy) never moves; cat moves every tick for a whole-room viewer beside it
    # (every tick has a shared frame), then nobody moves (idle ticks). Before: it heard
    # nothing at all in either, so a client's liveness check took the link for dead.
    room = make_room()
    senders(room, ["amy", "bob", "cat"])
    part, whole = MemoryViewer(room, "p"), MemoryViewer(room, "w")
    tick(room, [part, whole], 0.05)
    room.subscribe("p", Want(0, 1))
    t, heard = 0.05, []
    for k in range(160):
        t += 0.05
        if k < 80:
            room.point("s2", quantise((0.1 * (k % 5), 0.2)), t)
        n = len(part.messages)
        tick(room, [part, whole], t)
        if len(part.messages) > n:
            heard.append(t)
    gaps = np.diff([0.05, *heard, t])
    assert gaps.max() <= 1.0 + 1e-9, gaps.max()
    assert len(heard) <= 160 / 5          # a heartbeat, not a frame every tick
