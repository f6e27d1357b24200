"""Round four of the attacks, the seats' side, fed to the session core in memory: class-link
seats past N (held ones count), a classmate evicting classmates by typing their names, names
that read as a seated one, one address taking every room, ghost seats, ids after the wrap, the
snapshot budget charged per viewer, and /metrics labels chosen by peers. The same attacks over
real sockets: test_attacks4_hub.py."""

from __future__ import annotations

import pytest

from emolink.errors import LimitError
from emolink.hub.admission import Admission, address_key
from emolink.hub.auth import mint_class_token, mint_token
from emolink.hub.config import HubConfig, HubStats
from emolink.hub.directory import HubDirectory
from emolink.hub.events import Lost, PeerClose, Received
from emolink.hub.limits import SnapshotBudget
from emolink.hub.metrics import HubMetrics
from emolink.hub.room import Room
from emolink.hub.session import State
from emolink.protocol import (
    MAX_ID,
    CloseCode,
    ErrorCode,
    ErrorMsg,
    Frame,
    Hello,
    HelloOptions,
    parse_hub,
)

from .test_session import MODEL, SECRET, closes, sent, session, welcome_of


def directory(**config: object) -> HubDirectory:
    return HubDirectory(HubConfig(**config), MODEL, 7, HubStats())  # type: ignore[arg-type]


def with_addresses(d: HubDirectory, **limits: object) -> Admission:
    adm = Admission(**limits)  # type: ignore[arg-type]
    d.addresses = adm
    return adm


def student(name: str, token: str, secret: bytes | None = None, asked: bool = True
            ) -> Received:
    opts = HelloOptions(resume=secret, resume_asked=asked)
    return Received(Hello("7b", name, 1, MODEL.id, token, options=opts).serialize())


def errors(out: list[object]) -> list[str]:
    return [m.text for m in sent(out) if isinstance(m, ErrorMsg)]  # type: ignore[arg-type]


def test_held_class_seats_count_and_the_next_name_is_told_the_link_is_full() -> None:
    d = directory(secret=SECRET, resume_grace=30.0)
    link = mint_class_token(SECRET, "7b", 10)
    for i in range(10):                        # ten names join with a secret, then vanish
        s = session(d, i + 1)
        welcome_of(s.receive(student(f"s{i}", link), 0.0))
        s.receive(Lost(), 1.0)
    assert len(d.rooms["7b"].held) == 10
    for i, name in enumerate(("s10", "s11", "late")):
        s = session(d, 100 + i)
        out = s.receive(student(name, link), 2.0)
        assert closes(out) == [CloseCode.POLICY] and s.state is State.CLOSING
        assert errors(out) == ["this class link is full (10 have joined)"]
    assert len(d.rooms["7b"].participants) == 10
    d.expire(40.0)                             # past the grace: the seats are free again
    s = session(d, 200)
    welcome_of(s.receive(student("late", link), 41.0))


def test_a_seated_name_is_taken_back_only_with_its_seats_secret() -> None:
    d = directory(secret=SECRET, resume_grace=30.0)
    link = mint_class_token(SECRET, "7b", 10)
    aiko = session(d, 1)
    secret = welcome_of(aiko.receive(student("Aiko", link), 0.0)).options.resume  # type: ignore[union-attr]
    assert secret
    for i, name in enumerate(("Aiko", "aiko", "ＡＩＫＯ", " Aiko")):   # typed, no secret
        thief = session(d, 10 + i)
        out = thief.receive(student(name, link, asked=i % 2 == 0), 1.0)
        assert errors(out) == ["that name is taken: choose another"], name
        assert aiko.state is State.JOINED, "a classmate evicted Aiko"
    back = session(d, 20)                     # Aiko's own second connection, with the secret
    w = welcome_of(back.receive(student("Aiko", link, secret), 2.0))
    assert w.options is not None and w.options.resumed
    assert [p.name for p in d.rooms["7b"].participants.values()] == ["Aiko"]


def test_a_class_name_may_not_read_as_another_seat_of_the_room() -> None:
    d = directory(secret=SECRET)
    host = session(d, 1)
    welcome_of(host.receive(Received(Hello("7b", "x", 3, MODEL.id, mint_token(
        SECRET, "7b", "teacher", "host")).serialize()), 0.0))
    link = mint_class_token(SECRET, "7b", 30)
    welcome_of(session(d, 2).receive(student("José", link), 0.0))     # NFC
    for i, name in enumerate(("teacher", "Teacher", "Jose\u0301", "JOSÉ")):
        out = session(d, 10 + i).receive(student(name, link), 0.0)
        assert errors(out) == ["that name is taken: choose another"], name
    welcome_of(session(d, 30).receive(student("Josefa", link), 0.0))


def test_a_name_left_by_a_closed_seat_is_free_and_its_seat_counts_no_more() -> None:
    d = directory(secret=SECRET)
    link = mint_class_token(SECRET, "7b", 1)
    first = session(d, 1)
    welcome_of(first.receive(student("Aiko", link, asked=False), 0.0))
    first.receive(PeerClose(1000, "bye"), 1.0)
    welcome_of(session(d, 2).receive(student("Aiko", link, asked=False), 2.0))
    assert d.class_seats and len(next(iter(d.class_seats.values()))) == 1


def test_an_address_in_many_rooms_opens_no_more_and_another_still_can() -> None:
    d = directory(rooms_per_address=3, resume_grace=30.0)
    adm = with_addresses(d)
    conn = 0
    for room in ("a", "b", "c"):
        conn += 1
        adm.admit(conn, "10.0.0.2", 0.0)
        s = session(d, conn)
        welcome_of(s.receive(Received(Hello(room, "x", 1, MODEL.id, None,
                                            options=HelloOptions()).serialize()), 0.0))
        s.receive(Lost(), 0.5)                 # held seats keep the rooms: still counted
    adm.admit(conn + 1, "10.0.0.2", 0.0)
    out = session(d, conn + 1).receive(Received(Hello("d", "x", 1).serialize()), 1.0)
    assert closes(out) == [CloseCode.TRY_AGAIN]
    assert "rooms already" in errors(out)[0]
    adm.admit(conn + 2, "10.0.0.2", 0.0)      # a room it is in: still fine
    welcome_of(session(d, conn + 2).receive(Received(Hello("a", "y", 1).serialize()), 1.0))
    adm.admit(conn + 3, "10.0.0.3", 0.0)      # another address opens a room
    welcome_of(session(d, conn + 3).receive(Received(Hello("e", "t", 3).serialize()), 1.0))
    d.expire(40.0)                             # the held seats went: rooms b, c are gone
    assert sorted(d.rooms) == ["a", "e"] and d.presence.count(address_key("10.0.0.2")) == 1


def test_held_seats_count_against_the_address_that_left_them() -> None:
    d = directory(resume_grace=30.0)
    adm = with_addresses(d, per_address=5)
    for conn in range(1, 6):
        assert adm.admit(conn, "10.0.0.9", 0.0).ok
        s = session(d, conn)
        welcome_of(s.receive(Received(Hello("r", f"g{conn}", 1, MODEL.id, None,
                                            options=HelloOptions()).serialize()), 0.0))
        s.receive(Lost(), 0.1)
        adm.closed(conn)
    assert adm.held["10.0.0.9"] == 5
    verdict = adm.admit(9, "10.0.0.9", 1.0)   # five ghosts: no sixth connection
    assert not verdict.ok and "too many connections" in verdict.why
    assert adm.admit(10, "10.0.0.10", 1.0).ok
    d.expire(31.0)
    assert not adm.held and adm.admit(11, "10.0.0.9", 31.0).ok


def test_a_resumed_seat_stops_counting_as_held() -> None:
    d = directory(resume_grace=30.0)
    adm = with_addresses(d)
    adm.admit(1, "10.0.0.9", 0.0)
    s = session(d, 1)
    w = welcome_of(s.receive(Received(Hello("r", "g", 1, MODEL.id, None,
                                            options=HelloOptions()).serialize()), 0.0))
    s.receive(Lost(), 0.1)
    adm.closed(1)
    assert adm.open["10.0.0.9"] == 1
    adm.admit(2, "10.0.0.9", 1.0)
    assert w.options is not None
    w2 = welcome_of(session(d, 2).receive(Received(Hello(
        "r", "g", 1, MODEL.id, None, options=HelloOptions(w.options.resume)).serialize()), 1.0))
    assert w2.options is not None and w2.options.resumed
    assert adm.open["10.0.0.9"] == 1 and not adm.held


def test_ipv6_addresses_count_by_their_64() -> None:
    assert address_key("2001:db8:1:2::1") == address_key("2001:db8:1:2:ffff::9") \
        == "2001:db8:1:2::/64"
    assert address_key("2001:db8:1:3::1") != address_key("2001:db8:1:2::1")
    assert address_key("2001:db8:1:2::1", 128) == "2001:db8:1:2::1"
    assert address_key("::ffff:10.0.0.1") == "10.0.0.1" == address_key("10.0.0.1")
    adm = Admission(per_address=2)
    assert adm.admit(1, "2001:db8::1", 0.0).ok and adm.admit(2, "2001:db8::2", 0.0).ok
    assert not adm.admit(3, "2001:db8::3", 0.0).ok


def test_ids_after_the_wrap_are_reused_without_full_frames() -> None:
    room = Room("r", model_id="m", model_data=b"", dims=2, epoch=1, tick_hz=20.0)
    hello = Hello("r", "a", 1)
    room.join(2, Hello("r", "v", 2), 0.0)
    for i in range(3, 40):
        room.join(i, hello, 0.0)
    room.tick(0.0, lambda c: False)
    room._next_id = MAX_ID + 1               # as after 65535 joins
    with pytest.raises(LimitError):            # no id freed yet
        room.join(99, hello, 0.0)
    sizes = []
    for step in range(30):
        room.leave(3 + step)
        room.tick(0.05 * step, lambda c: False)
        room.join(100 + step, Hello("r", "b", 1), 0.05 * step)
        out = room.tick(0.05 * step + 0.01, lambda c: False)
        frames = [parse_hub(data) for data, to in out.sends if 2 in to]
        assert frames and all(isinstance(f, Frame) and not f.flags for f in frames)
        sizes.append(max(len(data) for data, to in out.sends if 2 in to))
    assert max(sizes) <= 170, sizes          # 10x a 17-byte join
    assert len(set(p.pid for p in room.participants.values())) == len(room.participants)


def test_a_reused_id_a_behind_viewer_missed_the_leave_of_gets_it_a_snapshot() -> None:
    room = Room("r", model_id="m", model_data=b"", dims=2, epoch=1, tick_hz=20.0)
    room.join(1, Hello("r", "a", 1), 0.0)
    room.join(2, Hello("r", "v", 2), 0.0)
    room.tick(0.0, lambda c: False)
    room._next_id = MAX_ID + 1
    room.leave(1)
    room.tick(0.1, lambda c: True)             # the viewer is behind: the leave waits
    room.join(3, Hello("r", "b", 1), 0.1)
    out = room.tick(0.2, lambda c: False)
    [data] = [data for data, to in out.sends if 2 in to]     # (the sender may get a STATUS)
    frame = parse_hub(data)
    assert isinstance(frame, Frame) and frame.flags == 1 and frame.joins == ((1, "b"),)


def test_a_shared_snapshot_is_charged_once_and_one_address_holds_a_share() -> None:
    budget = SnapshotBudget(1000)
    body = b"s" * 200
    for conn in range(50):                     # one buffer, fifty viewers that never read
        assert budget.fits(200, body, "10.0.0.51")
        budget.take(conn, body, "10.0.0.51")
    assert budget.total == 200
    other = b"t" * 200
    assert not budget.fits(200, other, "10.0.0.51")   # its share (a quarter) is spent
    assert budget.fits(200, other, "10.0.0.1")        # the teacher's address gets in
    for conn in range(50):
        budget.release(conn)
    assert budget.total == 0 and not budget.pending


def test_close_reasons_on_metrics_come_from_a_fixed_set() -> None:
    d = directory()
    for n in range(2000):                      # frame errors whose texts carry peers' numbers
        s = session(d, n + 1)
        s.receive(Received(Hello("r", "a", 1).serialize()), 0.0)
        from emolink.hub.events import Broken
        s.receive(Broken(1009 if n % 2 else 1002, f"frame of {n} bytes exceeds 2048"), 0.1)
    assert len(d.stats.closes) < 40 and all(
        str(n) not in label for (_, label) in d.stats.closes for n in range(10, 2000, 97))

    class Source:
        stats = d.stats
        open_sessions = 0
        rooms: dict[str, Room] = {}

        def blocked(self, conn: int) -> bool:
            return False

    text = HubMetrics(Source(), lambda: False, lambda: True).render().decode()
    series = [ln for ln in text.splitlines() if ln.startswith("emolink_hub_closes_total")]
    assert 0 < len(series) < 40, series
    assert ErrorCode.RATE  # (the errors metric is by ErrorCode name: a fixed set already)


def test_every_close_reason_the_session_gives_is_a_label_of_its_own() -> None:
    """The fixed set holds every reason the session writes itself (a reason missing from it
    was counted as its code's name: a stall as 'other')."""
    import re
    from pathlib import Path

    from emolink.hub.directory import CLOSE_REASONS

    src = Path(__file__).resolve().parent.parent / "emolink" / "hub" / "session.py"
    text = src.read_text(encoding="utf-8")
    given = set(re.findall(r'_close\(CloseCode\.\w+, "([^"]+)"', text))
    given |= set(re.findall(r'_flooded\("([^"]+)"\)', text))
    assert given and given <= CLOSE_REASONS, given - CLOSE_REASONS


def test_the_teachers_grid_a_viewer_holds_its_name_too() -> None:
    d = directory(secret=SECRET)
    grid = session(d, 1)                       # the teacher's grid: a viewer, roles 2
    welcome_of(grid.receive(Received(Hello("7b", "x", 2, MODEL.id, mint_token(
        SECRET, "7b", "teacher", "host")).serialize()), 0.0))
    link = mint_class_token(SECRET, "7b", 30)
    out = session(d, 2).receive(student("Teacher", link), 0.5)
    assert errors(out) == ["that name is taken: choose another"]
    grid.receive(PeerClose(1000, "bye"), 1.0)
    welcome_of(session(d, 3).receive(student("Teacher", link), 1.5))   # free once it left


def test_where_the_transport_copies_every_holder_is_charged() -> None:
    """asyncio's selector transport (Python 3.11) copies what the kernel did not take: k
    viewers that never read hold k copies, and the budget must say so."""
    budget = SnapshotBudget(1000, shared=False)
    body = b"s" * 200
    held = 0
    for conn in range(10):
        if budget.fits(200, body, f"10.0.0.{conn}"):
            budget.take(conn, body, f"10.0.0.{conn}")
            held += 1
    assert held == 5 and budget.total == 1000
    for conn in range(5):
        budget.release(conn)
    assert budget.total == 0 and budget.fits(200, body, "10.0.0.1")
