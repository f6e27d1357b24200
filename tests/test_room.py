"""The pure room logic, driven through memory: no sockets."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from emolink.errors import LimitError, ProtocolError
from emolink.protocol import ErrorCode, Frame, Hello, ModelMsg, Status, Welcome, parse_hub, quantise

from .helpers import MODEL, MemoryViewer, make_room, tick

MODEL_ID = MODEL.id


def join_sender(room, key: str, now: float = 0.0) -> int:  # type: ignore[no-untyped-def]
    msgs = [parse_hub(d, 2) for d in room.join(key, Hello("r", key, 1), now)]
    assert isinstance(msgs[0], Welcome) and isinstance(msgs[1], Status)
    return msgs[0].participant_id


def test_join_update_tick_delivers_only_changes() -> None:
    room = make_room()
    v = MemoryViewer(room, "v")
    welcome = v.messages[0]
    assert isinstance(welcome, Welcome) and welcome.participant_id == 0 and welcome.dims == 2
    assert isinstance(v.messages[1], Frame) and v.messages[1].full
    a = join_sender(room, "a")
    b = join_sender(room, "b")
    assert {a, b} == {1, 2}
    room.point("a", quantise([1, 1]), 0.1)
    tick(room, [v], 0.1)
    f = v.frames()[-1]
    assert not f.full and dict(f.joins) == {a: "a", b: "b"} and f.watchers == 1
    assert v.table.snapshot() == {a: quantise([1, 1]), b: quantise([0, 0])}
    n = len(v.messages)
    tick(room, [v], 0.15)                      # nothing changed: nothing sent
    assert len(v.messages) == n
    room.point("b", quantise([-1, 0]), 0.2)
    tick(room, [v], 0.2)
    f = v.frames()[-1]
    assert f.joins == () and f.records(2)["id"].tolist() == [b]


def test_many_updates_in_one_tick_coalesce_to_the_latest() -> None:
    room = make_room()
    v = MemoryViewer(room, "v")
    a = join_sender(room, "a")
    for i in range(50):
        room.point("a", quantise([i / 50, 0]), 0.01 * i)
    tick(room, [v], 0.5)
    rec = v.frames()[-1].records(2)
    assert rec["id"].tolist() == [a] and bytes(rec["q"][0]) == quantise([49 / 50, 0])


def test_unchanged_point_is_not_resent() -> None:
    room = make_room()
    v = MemoryViewer(room, "v")
    join_sender(room, "a")
    assert room.point("a", quantise([0.5, 0.5]), 0.0)
    tick(room, [v], 0.05)
    assert not room.point("a", quantise([0.5, 0.5]), 0.1)
    n = len(v.messages)
    tick(room, [v], 0.1)
    assert len(v.messages) == n


def test_late_joiner_gets_full_snapshot_at_once() -> None:
    room = make_room()
    early = MemoryViewer(room, "early")
    for i in range(5):
        join_sender(room, f"s{i}")
        room.point(f"s{i}", quantise([i / 5, -i / 5]), 0.0)
    tick(room, [early], 0.05)
    late = MemoryViewer(room, "late", now=0.06)
    assert late.frames()[0].full
    assert late.table.snapshot() == early.table.snapshot()
    assert sorted(late.table.names) == [f"s{i}" for i in range(5)]


def test_leave_reaches_viewers_and_frees_the_participant() -> None:
    room = make_room()
    v = MemoryViewer(room, "v")
    a = join_sender(room, "a")
    join_sender(room, "b")
    tick(room, [v], 0.05)
    assert len(v.table) == 2
    room.leave("a")
    tick(room, [v], 0.1)
    assert v.frames()[-1].leaves == (a,)
    assert a not in v.table.snapshot() and len(v.table) == 1
    assert join_sender(room, "c") == 3        # ids are not reused soon


def test_silent_participant_goes_stale_and_a_point_refreshes_it() -> None:
    room = make_room(stale_after=5.0)
    v = MemoryViewer(room, "v")
    a = join_sender(room, "a")
    room.point("a", quantise([0.2, 0.2]), 0.0)
    tick(room, [v], 1.0)
    tick(room, [v], 6.5)
    assert v.frames()[-1].stale == (a,)
    assert v.table.stale[v.table.row_of[a]]
    room.point("a", quantise([0.2, 0.2]), 7.0)   # same point, but a sign of life
    tick(room, [v], 7.1)
    assert not v.table.stale[v.table.row_of[a]]


def test_blocked_viewer_is_skipped_then_gets_the_latest_state_once() -> None:
    room = make_room(slow_close=3.0)
    fast, slow = MemoryViewer(room, "fast"), MemoryViewer(room, "slow")
    ids = [join_sender(room, f"s{i}") for i in range(3)]
    tick(room, [fast, slow], 0.0)
    slow.blocked = True
    n_slow = len(slow.messages)
    for t in range(1, 20):
        for i in range(3):
            room.point(f"s{i}", quantise([t / 20, i / 3]), t * 0.05)
        tick(room, [fast, slow], t * 0.05)
    room.leave("s2")
    tick(room, [fast, slow], 1.0)
    assert len(slow.messages) == n_slow           # nothing queued for it
    slow.blocked = False
    tick(room, [fast, slow], 1.05)
    assert len(slow.messages) == n_slow + 1       # one frame carrying everything missed
    assert slow.table.snapshot() == fast.table.snapshot()
    assert set(slow.table.snapshot()) == set(ids[:2])


def test_viewer_blocked_too_long_is_closed() -> None:
    room = make_room(slow_close=2.0)
    v = MemoryViewer(room, "v")
    join_sender(room, "a")
    v.blocked = True
    assert tick(room, [v], 0.0) == []
    assert tick(room, [v], 1.5) == []
    assert tick(room, [v], 2.5) == ["v"]


def test_send_only_connections_get_status_once_a_second_with_the_counts_as_they_are() -> None:
    room = make_room()
    join_sender(room, "a")
    statuses = []
    for k in range(0, 41):               # viewers churning in and out, every tick for 2 s
        if k % 2:
            MemoryViewer(room, f"v{k}", k * 0.05)
        elif k:
            room.leave(f"v{k - 1}")
        out = room.tick(k * 0.05, lambda c: False)
        statuses += [(k, parse_hub(d)) for d, keys in out.sends if keys == ["a"]]
    ticks = [k for k, _ in statuses]     # once a second (in its own slot), not once a change
    assert len(ticks) == 2 and ticks[1] - ticks[0] == 20, ticks
    assert all(st == Status(k % 2, 1) for k, st in statuses)     # the counts as they are
    MemoryViewer(room, "last", 2.1)
    out = room.tick(3.0, lambda c: False)
    assert [parse_hub(d) for d, keys in out.sends if keys == ["a"]] == [Status(1, 1)]


def test_viewer_without_the_model_gets_it() -> None:
    room = make_room()
    msgs = [parse_hub(d, 2) for d in room.join("v", Hello("r", "v", 2, None), 0.0)]
    assert isinstance(msgs[1], ModelMsg) and msgs[1].weights == room.model_data


def test_points_need_the_send_role_and_the_right_dims() -> None:
    room = make_room()
    MemoryViewer(room, "v")
    with pytest.raises(ProtocolError) as info:
        room.point("v", quantise([0, 0]), 0.0)
    assert info.value.code == ErrorCode.NOT_SENDER
    join_sender(room, "a")
    with pytest.raises(ProtocolError) as info:
        room.point("a", quantise([0, 0, 0]), 0.0)
    assert info.value.code == ErrorCode.BAD_FIELD
    with pytest.raises(ProtocolError):
        room.join("a", Hello("r", "a", 1), 0.0)


def test_room_full() -> None:
    room = make_room(max_participants=2)
    join_sender(room, "a")
    join_sender(room, "b")
    with pytest.raises(LimitError) as info:
        join_sender(room, "c")
    assert info.value.code == ErrorCode.FULL


ops = st.lists(st.one_of(
    st.tuples(st.just("join"), st.integers(0, 7)),
    st.tuples(st.just("leave"), st.integers(0, 7)),
    st.tuples(st.just("point"), st.integers(0, 7), st.integers(0, 254), st.integers(0, 254)),
    st.tuples(st.just("tick"), st.sets(st.integers(0, 2))),
    st.tuples(st.just("viewer"), st.integers(0, 2)),
), max_size=60)


@settings(max_examples=150, deadline=None)
@given(ops)
def test_any_history_converges_every_viewer_to_the_room_state(history: list[tuple]) -> None:  # type: ignore[type-arg]
    """Whatever happens, and however viewers are blocked, once they drain they hold exactly the
    latest point and name of every participant present, and nobody else."""
    room = make_room(slow_close=1e9, stale_after=3600.0)
    viewers: dict[int, MemoryViewer] = {}
    now = 0.0
    for op in history:
        now += 0.01
        kind = op[0]
        key = f"s{op[1]}"
        if kind == "join" and key not in room.by_conn:
            room.join(key, Hello("r", key, 1), now)
        elif kind == "leave":
            room.leave(key)
        elif kind == "point" and key in room.by_conn:
            room.point(key, bytes([op[2], op[3]]), now)
        elif kind == "viewer" and op[1] not in viewers:
            viewers[op[1]] = MemoryViewer(room, f"v{op[1]}", now)
        elif kind == "tick":
            for i, v in viewers.items():
                v.blocked = i in op[1]
            tick(room, list(viewers.values()), now)
    for v in viewers.values():
        v.blocked = False
    tick(room, list(viewers.values()), now + 1)
    want = {p.pid: (p.record[2:] if p.record else quantise([0, 0]))
            for p in room.participants.values()}
    names = sorted(p.name for p in room.participants.values())
    for v in viewers.values():
        assert v.table.snapshot() == want
        assert sorted(v.table.names) == names


def test_viewers_joining_in_a_loop_share_one_snapshot_per_tick() -> None:
    # A big room's snapshot costs milliseconds to encode: a viewer that joins and leaves in a
    # loop must not make the room encode it again each time (within a tick, same counts).
    room = make_room()
    for i in range(300):
        room.join(f"s{i}", Hello("r", f"participant-{i:03d}", 1), 0.0)
        room.point(f"s{i}", quantise([i / 300, -0.5]), 0.0)
    builds: list[bool] = []
    build = room.build
    room.build = lambda *a, **k: builds.append(True) or build(*a, **k)  # type: ignore[method-assign]
    first = room.join("v1", Hello("r", "v", 2, MODEL_ID), 0.0)[-1]
    again = room.join("v2", Hello("r", "v", 2, MODEL_ID), 0.0)[-1]   # another watcher count
    assert len(builds) == 1                             # encoded once, whoever joins
    f1, frame = parse_hub(first, 2), parse_hub(again, 2)
    assert isinstance(f1, Frame) and isinstance(frame, Frame)
    assert (f1.watchers, frame.watchers) == (1, 2)      # each counts itself
    assert frame.full and len(frame.joins) == 300 and f1.points == frame.points
    # A change after the snapshot reaches the new viewer in the next tick's frame.
    room.point("s7", quantise([1, 1]), 0.0)
    v = MemoryViewer(room, "v3")
    tick(room, [v], 0.05)
    assert v.table.point_of(8) == quantise([1, 1])
    room.join("v4", Hello("r", "v", 2, MODEL_ID), 0.1)
    assert len(builds) == 3                             # the tick's frame, then a new snapshot


def test_a_viewer_far_behind_a_big_room_gets_every_point_but_no_names_and_keeps_stale_marks(
        ) -> None:
    room = make_room(stale_after=1.0)
    fast, slow = MemoryViewer(room, "fast"), MemoryViewer(room, "slow")
    for i in range(200):
        join_sender(room, f"s{i}")
    tick(room, [fast, slow], 0.05)
    slow.blocked = True
    for k in range(2, 30):                     # everyone moves, s0 goes silent and stale
        for i in range(1, 200):
            room.point(f"s{i}", quantise([(k + i) % 50 / 50, 0.0]), k * 0.05)
        tick(room, [fast, slow], k * 0.05)
    v = room.viewers["slow"]
    assert v.pending is not None and v.pending.all_points and not v.pending.points
    slow.blocked = False
    tick(room, [fast, slow], 1.6)
    last = slow.frames()[-1]
    assert not last.full and not last.joins and len(last.points) == 199 * 4
    assert slow.table.snapshot() == fast.table.snapshot()
    assert list(slow.table.stale[:slow.table.n]) == list(fast.table.stale[:fast.table.n])


def test_a_remote_participant_marked_stale_stays_stale_when_its_hub_resends_its_part() -> None:
    """A hub's whole part of a room, resent after an outage (a FULL frame, or the room loaded
    from Redis), carries every point and the stale marks. A stale participant's unchanged point
    came back as fresh news: every viewer was sent it again, undimmed for a tick, and in the
    lecture benchmark it read as a point 30 s late."""
    room = make_room()
    v = MemoryViewer(room, "v")
    a, b = quantise([0.5, 0.5]), quantise([-0.5, 0.5])
    room.remote_join(5, "Aiko", "B")
    room.remote_join(6, "Ben", "B")
    room.remote_points(b"\x00\x05" + a + b"\x00\x06" + a)
    room.remote_stale((5,))                         # B's tick: Aiko went quiet
    tick(room, [v], 0.05)
    assert room.remote[5].stale and not room.remote[6].stale
    before = len(v.frames())
    # B's part again: Aiko unchanged and still stale, Ben moved.
    room.remote_points(b"\x00\x05" + a + b"\x00\x06" + b, stale=(5,))
    room.remote_stale((5,))
    tick(room, [v], 0.10)
    sent = v.frames()[before:]
    ids = {int.from_bytes(f.points[i:i + 2], "big") for f in sent
           for i in range(0, len(f.points), 4)}
    assert ids == {6} and not any(5 in f.stale for f in sent), sent
    assert room.remote[5].stale and room.remote[6].record == b"\x00\x06" + b
    room.remote_points(b"\x00\x05" + b, stale=(5,))  # a changed point is news, still stale
    tick(room, [v], 0.15)
    assert v.table.point_of(5) == b and room.remote[5].stale


def test_viewers_that_come_and_go_in_a_busy_room_leave_nothing_behind() -> None:
    """The heartbeat wheel forgot a departed viewer only in an idle tick, so a room with news
    every tick kept every viewer that ever joined (~230 B each, without bound)."""
    import tracemalloc

    room = make_room()
    join_sender(room, "busy")
    room.join("watch", Hello("r", "watch", 2, MODEL.id), 0.0)
    tracemalloc.start()
    now, base = 0.0, 0
    for t in range(2000):
        now += 0.05
        room.point("busy", bytes((t % 250, 127)), now)
        for k in range(5):                          # 100 viewers a second come and go
            conn = f"v{t}-{k}"                      # (five names: the names' cache is bounded)
            room.join(conn, Hello("r", f"v{k}", 2, MODEL.id), now)
            room.leave(conn)
        room.tick(now, lambda c: False)
        if t == 199:
            base = tracemalloc.get_traced_memory()[0]
    grown = tracemalloc.get_traced_memory()[0] - base
    tracemalloc.stop()
    assert len(room.viewers) == 1
    assert grown < 400_000, f"{grown} bytes kept for 9000 viewers gone"
