"""Subscription groups, pure: seat order, what each group's frame carries, shared encoding."""

from __future__ import annotations

from dataclasses import dataclass, field

from emolink.hub.subscriptions import NOTHING, SeatOrder, Subscriptions, Want
from emolink.protocol import Frame, Members, Summary, parse_hub, quantise


@dataclass
class P:
    pid: int
    name: str
    record: bytes | None = None
    stale: bool = False


@dataclass
class D:
    points: set[int] = field(default_factory=set)
    joins: set[int] = field(default_factory=set)
    stale: set[int] = field(default_factory=set)
    full: bool = False
    all_points: bool = False


def seat(pid: int, name: str, x: float = 0.0, y: float = 0.0) -> P:
    return P(pid, name, pid.to_bytes(2, "big") + quantise((x, y)))


def room(subs: Subscriptions, *people: P) -> dict[int, P]:
    ps = {p.pid: p for p in people}
    for p in people:
        subs.order.add(p.pid, p.name)
    return ps


def frames(sends: list[tuple[bytes, list[int]]]) -> dict[int, Frame]:
    out: dict[int, Frame] = {}
    for data, conns in sends:
        msg = parse_hub(data, 2)
        assert isinstance(msg, Frame)
        for c in conns:
            assert c not in out
            out[c] = msg
    return out


def test_seat_order_is_name_order_case_folded_then_id() -> None:
    order = SeatOrder()
    for pid, name in ((1, "bo"), (2, "Ann"), (3, "ann"), (4, "Cy"), (5, "Bo")):
        order.add(pid, name)
    assert order.ids() == [2, 3, 5, 1, 4]
    order.remove(3, "ann")
    assert order.window(1, 2) == [5, 1]
    order.remove(3, "ann")                 # twice: nothing
    assert order.ids() == [2, 5, 1, 4]


def test_a_group_gets_its_window_only_and_viewers_share_its_bytes() -> None:
    subs = Subscriptions(2)
    ps = room(subs, *(seat(i, f"p{i:02d}") for i in range(1, 11)))
    subs.subscribe(100, Want(0, 3))
    subs.subscribe(101, Want(0, 3))
    subs.subscribe(102, Want(5, 2))
    sends = subs.tick(1, ps, D(), 4, lambda c: True)
    got = frames(sends)
    assert got[100].full and [p for p, _ in got[100].joins] == [1, 2, 3]
    assert sends[0][1] == [100, 101] or sends[0][1] == [101, 100]     # one encoding, shared
    assert [p for p, _ in got[102].joins] == [6, 7]
    # Points of 2 and 9 move: only the first group hears 2; nobody hears 9.
    ps[2].record = (2).to_bytes(2, "big") + quantise((0.5, 0.5))
    got = frames(subs.tick(2, ps, D(points={2, 9}), 4, lambda c: True))
    assert set(got) == {100, 101}
    assert got[100].records(2)["id"].tolist() == [2] and not got[100].joins


def test_a_join_before_the_window_shifts_it_a_join_and_a_leave() -> None:
    subs = Subscriptions(2)
    ps = room(subs, seat(1, "b"), seat(2, "c"), seat(3, "d"))
    subs.subscribe(100, Want(0, 2))
    subs.tick(1, ps, D(), 1, lambda c: True)
    ps[4] = seat(4, "a", 0.5, 0.5)
    subs.order.add(4, "a")
    got = frames(subs.tick(2, ps, D(points={4}, joins={4}), 1, lambda c: True))[100]
    assert got.joins == ((4, "a"),) and got.leaves == (2,)
    assert got.records(2)["id"].tolist() == [4]
    del ps[1]
    subs.order.remove(1, "b")          # a leave in the window: it shifts back
    got = frames(subs.tick(3, ps, D(), 1, lambda c: True))[100]
    assert got.leaves == (1,) and got.joins == ((2, "c"),)


def test_ids_a_stale_entrant_and_a_held_back_viewer_resynchronised() -> None:
    subs = Subscriptions(2)
    ps = room(subs, seat(1, "a"), seat(2, "b"))
    ps[2].stale = True
    subs.subscribe(100, Want(0, 0, frozenset({2, 7})))
    got = frames(subs.tick(1, ps, D(), 1, lambda c: True))[100]
    assert got.full and got.joins == ((2, "b"),) and got.stale == (2,)
    blocked = {100}
    assert subs.tick(2, ps, D(points={2}), 1, lambda c: c not in blocked) == []
    blocked.clear()
    got = frames(subs.tick(3, ps, D(), 1, lambda c: True))[100]
    assert got.full                     # it missed a frame: the group's snapshot, not a backlog


def test_nothing_gets_no_frames_and_the_summary_is_shared() -> None:
    subs = Subscriptions(2)
    ps = room(subs, seat(1, "a", 0.6, 0.6), seat(2, "b", -0.6, -0.6))
    subs.subscribe(100, NOTHING)
    subs.subscribe(101, Want(0, 1))
    got = frames(subs.tick(1, ps, D(points={1, 2}), 2, lambda c: True))
    assert got[100].full and got[100].joins == ()          # its table: empty
    sends = subs.summary(1, ps, 0.0, 2)
    assert len(sends) == 1 and sorted(sends[0][1]) == [100, 101]
    s = parse_hub(sends[0][0])
    assert isinstance(s, Summary) and s.participants == 2 and sum(s.counts) == 2
    assert subs.summary(2, ps, 0.5, 2) == []               # not due
    assert subs.summary(21, ps, 1.0, 2) == []              # due, unchanged
    subs.subscribe(102, NOTHING)                           # a newcomer gets the last at once
    assert subs.summary(22, ps, 1.1, 2) == [(s.serialize(), [102])]
    ps[2].stale = True
    sends = subs.summary(41, ps, 2.0, 2)
    assert sorted(sends[0][1]) == [100, 101, 102]


def test_members_pages_a_region_in_seat_order() -> None:
    subs = Subscriptions(2)
    ps = room(subs, seat(1, "zed", 0.6, 0.6), seat(2, "amy", 0.7, 0.7), seat(3, "bob", -0.6, -0.6),
              seat(4, "cat", 0.8, 0.8))
    ps[4].stale = True
    happy = subs.regions.index("happy")
    m = subs.members(ps, happy, 0, 200)
    assert isinstance(m, Members) and m.total == 2 and m.members == ((2, "amy"), (1, "zed"))
    assert subs.members(ps, happy, 1, 1).members == ((1, "zed"),)


def test_a_still_room_costs_its_subscriptions_nothing_a_tick() -> None:
    """Each subscription group was looked at every tick, its viewers asked, its window (with
    ids: rebuilt) compared, in a room where nothing moved: 500 viewers each with a SUBSCRIBE of
    their own held a hub's core. A tick without news now asks nobody; news still arrives."""
    subs = Subscriptions(2)
    ps = room(subs, *(seat(pid, f"p{pid:04d}") for pid in range(1, 1001)))
    for conn in range(100):                         # 100 groups: windows, one with ids each
        subs.subscribe(conn, Want(conn, 900, (1000 - conn,)))
    asked: list[int] = []

    def ready(conn: int) -> bool:
        asked.append(conn)
        return True
    first = subs.tick(1, ps, D(), 1, ready)
    assert len(first) == 100 and len(asked) == 100  # each viewer's FULL frame
    asked.clear()
    for t in range(2, 22):                          # a second of still ticks
        assert subs.tick(t, ps, D(), 1, ready) == []
    assert asked == []
    ps[950] = seat(950, "p0950", 0.5, 0.5)
    got = frames(subs.tick(22, ps, D(points={950}), 1, ready))
    assert set(got) == set(range(50, 100)) and len(asked) == 100  # the windows holding 950
