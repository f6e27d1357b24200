"""The session core, fed events in memory: no sockets, no loop, no clock (h11's way).

Each test drives ``Session.receive`` with a real ``HubDirectory`` (rooms, token seats) and
checks the actions it returns and the state it leaves; the same behaviour over real sockets is
in test_hub.py, test_hostile.py and test_access.py.
"""

from __future__ import annotations

import dataclasses

import pytest
from hypothesis import given
from hypothesis import strategies as st

from emolink.errors import LimitError
from emolink.hub.auth import mint_token
from emolink.hub.config import HubConfig, HubStats
from emolink.hub.directory import HubDirectory
from emolink.hub.events import (
    Abandon,
    Action,
    Admit,
    AdmitFailed,
    Admitted,
    Broken,
    Close,
    Deadline,
    Ended,
    Expired,
    Expiring,
    Failure,
    Fragment,
    Kicked,
    Lost,
    MembersAsked,
    Noticed,
    Notify,
    Overflow,
    PeerClose,
    PingIn,
    Pong,
    PongIn,
    Received,
    Refused,
    Replaced,
    Restart,
    Resumed,
    Send,
    SendShared,
    Shutdown,
    Silent,
    StartTimer,
    Stuck,
    Subscribed,
)
from emolink.hub.limits import SessionLimits
from emolink.hub.options import ConfigError
from emolink.hub.server import check_config
from emolink.hub.session import TABLE, Session, State
from emolink.model import EmotionModel
from emolink.protocol import (
    CloseCode,
    ErrorCode,
    ErrorMsg,
    Frame,
    Hello,
    HelloOptions,
    HubNotice,
    Kick,
    MembersAsk,
    Notice,
    Subscribe,
    Welcome,
    parse_hub,
    quantise,
)

MODEL = EmotionModel.builtin()
SECRET = "a-test-secret-that-is-long-enough-0123456789"


def directory(**config: object) -> HubDirectory:
    return HubDirectory(HubConfig(**config), MODEL, 7, HubStats())  # type: ignore[arg-type]


def session(d: HubDirectory, conn: int = 1, **limits: object) -> Session:
    return Session(conn, d, SessionLimits(**limits))  # type: ignore[arg-type]


def sent(actions: list[Action]) -> list[object]:
    return [parse_hub(a.data if isinstance(a, Send) else a.body + a.tail) for a in actions
            if isinstance(a, Send | SendShared)]


def closes(actions: list[Action]) -> list[int]:
    return [a.code for a in actions if isinstance(a, Close)]


def hello(room: str = "r", name: str = "a", roles: int = 3, **kw: object) -> Received:
    return Received(Hello(room, name, roles, **kw).serialize())  # type: ignore[arg-type]


def point(x: float, y: float) -> Received:
    return Received(b"\xc4\x02" + quantise([x, y]))


def test_hello_joins_and_every_way_out_leaves_nothing() -> None:
    for way_out in (Lost(), PeerClose(1000, "bye"), Stuck(), Kicked(), Restart(),
                    Broken(1007, "bad text")):
        d = directory()
        s = session(d)
        assert s.start() == [StartTimer(Deadline(), 10.0)]
        out = s.receive(hello(), 0.0)
        assert s.state is State.JOINED
        kinds = [type(m).__name__ for m in sent(out)]
        assert kinds == ["Welcome", "ModelMsg", "Frame"]
        assert len(d.rooms["r"].participants) == 1
        s.receive(way_out, 1.0)
        assert not d.rooms, f"{way_out} left the room behind"
        assert s.state in (State.CLOSING, State.CLOSED)


def test_first_message_refusals_close_with_the_documented_codes() -> None:
    cases = [(point(0, 0), ErrorCode.BAD_STATE, CloseCode.PROTOCOL_ERROR),
             (Refused("messages must be binary frames"), ErrorCode.MALFORMED,
              CloseCode.PROTOCOL_ERROR),
             (Received(b"\x93\x01\x02"), ErrorCode.MALFORMED, CloseCode.PROTOCOL_ERROR),
             (Received(bytes.fromhex("9701 02 a172 a161 03 c0 c0")), ErrorCode.VERSION,
              CloseCode.PROTOCOL_ERROR)]
    for event, code, close in cases:
        d = directory()
        s = session(d)
        out = s.receive(event, 0.0)
        errors = sent(out)
        assert [e.code for e in errors] == [code]  # type: ignore[attr-defined]
        assert closes(out) == [close] and s.state is State.CLOSING
        assert s.receive(hello(), 0.1) == []          # nothing handled after the decision


def test_the_21st_invalid_message_closes_and_nothing_after_is_handled() -> None:
    d = directory()
    s = session(d)
    s.receive(hello(), 0.0)
    errors: list[int] = []
    out: list[Action] = []
    for i in range(40):
        out = s.receive(Refused("messages must be binary frames") if i % 2 else
                        Received(b"\xc1"), 0.1)
        errors += [e.code for e in sent(out)]  # type: ignore[attr-defined]
        if s.state is not State.JOINED:
            break
    assert errors == [ErrorCode.MALFORMED] * 20 + [ErrorCode.RATE]
    assert closes(out) == [CloseCode.POLICY] and i == 20
    assert s.receive(point(1, 1), 0.2) == [] and not d.rooms


def test_a_point_flood_is_coalesced_then_closed_and_pings_are_limited() -> None:
    d = directory()
    s = session(d, abuse_limit=50)
    s.receive(hello(), 0.0)
    n = 0
    while s.state is State.JOINED and n < 1000:
        s.receive(point(n % 2, 0), 0.0)          # all at once
        n += 1
    assert s.state is State.CLOSING and n == 30 + 51
    p = session(directory(), ping_burst=3)
    p.receive(hello(), 0.0)
    outs = [p.receive(PingIn(b"x"), 0.0) for _ in range(4)]
    assert [type(o[0]) for o in outs[:3]] == [Pong] * 3
    assert sent(outs[3])[0] == ErrorMsg(ErrorCode.RATE, "too many pings")


def test_framing_errors_close_with_their_own_code_and_no_error_message() -> None:
    s = session(directory())
    s.receive(hello(), 0.0)
    out = s.receive(Broken(1007, "text frame is not valid UTF-8"), 0.0)
    assert out == [Close(1007, "text frame is not valid UTF-8")] and s.state is State.CLOSING


def test_a_peer_close_is_echoed_and_the_shell_closes_after_it() -> None:
    s = session(directory())
    s.receive(hello(), 0.0)
    assert s.receive(PeerClose(4001, "done"), 0.0) == [Close(4001, "", peer_closed=True)]
    assert s.receive(Lost(), 0.1) == [] and s.state is State.CLOSED


def test_deadline_closes_only_before_hello() -> None:
    s = session(directory())
    assert closes(s.receive(Deadline(), 10.0)) == [CloseCode.POLICY]
    j = session(directory())
    j.receive(hello(), 0.0)
    assert j.receive(Deadline(), 10.0) == [] and j.state is State.JOINED


def test_a_second_connection_with_a_token_replaces_the_first() -> None:
    d = directory(secret=SECRET)
    tok = mint_token(SECRET, "c", "Aiko", "sender")
    first, second = session(d, 1), session(d, 2)
    out1 = first.receive(hello("c", "x", 1, token=tok), 0.0)
    assert any(isinstance(a, StartTimer) and a.event == Expired() for a in out1)
    out2 = second.receive(hello("c", "y", 1, token=tok), 0.0)
    assert Notify(1, Replaced()) in out2
    out = first.receive(Replaced(), 0.1)
    assert sent(out) == [ErrorMsg(ErrorCode.AUTH,
                                  "replaced by a newer connection with this token")]
    assert closes(out) == [CloseCode.POLICY]
    assert d.by_token == {tok: 2} and list(d.rooms["c"].participants) == [2]
    welcome = sent(out2)[0]
    assert isinstance(welcome, Welcome) and welcome.participant_id == 2


def test_kick_is_for_hosts_and_names_the_target_connection() -> None:
    d = directory(secret=SECRET)
    host = session(d, 1)
    student = session(d, 2)
    host.receive(hello("c", "t", 3, token=mint_token(SECRET, "c", "T", "host")), 0.0)
    student.receive(hello("c", "s", 1, token=mint_token(SECRET, "c", "S", "sender")), 0.0)
    assert student.receive(Received(Kick(1).serialize()), 0.0) == [
        Send(ErrorMsg(ErrorCode.AUTH, "only a host may remove participants").serialize())]
    assert host.receive(Received(Kick(2).serialize()), 0.0) == [
        Notify(2, Kicked()), Notify(1, Noticed(HubNotice("removed", "S").serialize()))]
    out = host.receive(Received(Kick(99).serialize()), 0.0)
    assert [e.code for e in sent(out)] == [ErrorCode.BAD_FIELD]  # type: ignore[attr-defined]


def test_a_host_is_never_barred_by_removing_a_student_under_its_name() -> None:
    """This session's attack: a student who joined as "Teacher" before the host was removed,
    which barred the name, and the teacher's own reload was refused "removed by the host"."""
    d = directory(secret=SECRET)
    squatter, host = session(d, 1), session(d, 2)
    squatter.receive(hello("c", "s", 1, token=mint_token(SECRET, "c", "Teacher", "sender")), 0.0)
    host.receive(hello("c", "t", 3, token=mint_token(SECRET, "c", "Teacher", "host")), 0.0)
    assert Notify(1, Kicked()) in host.receive(Received(Kick(1).serialize()), 1.0)
    host.receive(Lost(), 2.0)                          # the teacher reloads the grid
    again = session(d, 3)
    again.receive(hello("c", "t", 3, token=mint_token(SECRET, "c", "Teacher", "host")), 2.5)
    assert again.state is State.JOINED
    back = session(d, 4)                               # the student stays out
    out = back.receive(hello("c", "s", 1, token=mint_token(SECRET, "c", "Teacher", "sender")),
                       3.0)
    assert [e.code for e in sent(out)] == [ErrorCode.AUTH]  # type: ignore[attr-defined]


def test_the_end_of_class_is_for_hosts_closes_every_connection_and_drops_held_seats() -> None:
    d = directory(secret=SECRET, resume_grace=30.0)
    host, student, viewer, gone = (session(d, c) for c in (1, 2, 3, 4))
    host.receive(hello("c", "t", 3, token=mint_token(SECRET, "c", "T", "host")), 0.0)
    student.receive(hello("c", "s", 1, token=mint_token(SECRET, "c", "S", "sender")), 0.0)
    viewer.receive(hello("c", "v", 2, token=mint_token(SECRET, "c", "V", "viewer")), 0.0)
    from emolink.protocol import HelloOptions
    gone.receive(hello("c", "g", 1, token=mint_token(SECRET, "c", "G", "sender"),
                       options=HelloOptions(resume=None)), 0.0)
    gone.receive(Lost(), 0.5)                       # its seat is held for a resume
    assert d.rooms["c"].held and d.holding
    end = Received(Notice("end").serialize())
    assert sent(student.receive(end, 1.0)) == [
        ErrorMsg(ErrorCode.AUTH, "only a host may end the class or send it a notice")]
    out = host.receive(end, 1.0)
    assert out == [Notify(c, Ended()) for c in (1, 2, 3)]
    assert not d.holding and not d.rooms["c"].held     # the held seat went at once
    for s in (host, student, viewer):
        out = s.receive(Ended(), 1.0)
        assert sent(out) == [HubNotice("end", "the class has ended")]
        assert [(a.code, a.reason) for a in out if isinstance(a, Close)] == [
            (1000, "the class has ended")]
    assert not d.rooms and not d.resumes
    late = session(d, 5)                            # the room is closed for a while
    out = late.receive(hello("c", "s", 1, token=mint_token(SECRET, "c", "S", "sender")), 30.0)
    assert sent(out) == [ErrorMsg(ErrorCode.AUTH, "the class has ended")]
    again = session(d, 6)                           # ... then a class may begin in it again
    again.receive(hello("c", "s", 1, token=mint_token(SECRET, "c", "S", "sender")), 62.0)
    assert again.state is State.JOINED


def test_a_hosts_notice_goes_to_every_connection_and_is_rate_limited() -> None:
    d = directory(secret=SECRET)
    host, student = session(d, 1), session(d, 2)
    host.receive(hello("c", "t", 3, token=mint_token(SECRET, "c", "T", "host")), 0.0)
    student.receive(hello("c", "s", 1, token=mint_token(SECRET, "c", "S", "sender")), 0.0)
    note = Received(Notice("notice", "look at slide 3").serialize())
    assert [e.code for e in sent(student.receive(note, 0.0))] == [  # type: ignore[attr-defined]
        ErrorCode.AUTH]
    data = HubNotice("notice", "look at slide 3").serialize()
    for _ in range(3):                              # a burst of three ...
        assert host.receive(note, 1.0) == [Notify(1, Noticed(data)), Notify(2, Noticed(data))]
    out = host.receive(note, 1.0)                   # ... then one every 10 s
    assert sent(out) == [ErrorMsg(ErrorCode.RATE, "too many notices: one every 10 seconds")]
    assert len(host.receive(note, 11.5)) == 2
    assert sent(student.receive(Noticed(data), 1.0)) == [HubNotice("notice", "look at slide 3")]
    assert student.state is State.JOINED


def test_requests_over_their_rate_are_refused_but_not_invalid_and_a_flood_closes() -> None:
    """protocol.md, Limits: a SUBSCRIBE or MEMBERS over the rate gets ERROR RATE and is not
    applied, the connection stays open (a teacher scrolling fast: they were counted as invalid
    messages, and the 21st closed the viewer); more than 50 over the rate within 10 s is a
    flood: ERROR RATE, close 1008."""
    d = directory()
    viewer = session(d, 1)
    viewer.receive(hello("c", "v", 2), 0.0)
    ask = Received(Subscribe(0, 30, ()).serialize())
    refusals = []
    for _ in range(60):                              # 10 at once, then 50 over the rate
        refusals += [e for e in sent(viewer.receive(ask, 1.0)) if isinstance(e, ErrorMsg)]
    assert len(refusals) == 50 and {e.code for e in refusals} == {ErrorCode.RATE}
    assert viewer.state is State.JOINED and viewer.bad == 0
    out = viewer.receive(Received(MembersAsk(0, 0, 10).serialize()), 1.0)   # the 51st
    assert sent(out) == [ErrorMsg(ErrorCode.RATE, "too many SUBSCRIBE and MEMBERS requests")]
    assert closes(out) == [CloseCode.POLICY]
    scroller = session(d, 2)                         # 6 a second for 60 s: served at 5
    scroller.receive(hello("c", "w", 2), 0.0)
    for k in range(360):
        scroller.receive(ask, 1.0 + k / 6)
    assert scroller.state is State.JOINED


def test_an_end_with_text_is_refused_and_the_class_goes_on() -> None:
    """protocol.md: NOTICE "end" has an empty text; [5, "end", "not empty"] ended the class."""
    import msgpack

    d = directory(secret=SECRET)
    host = session(d, 1)
    host.receive(hello("c", "t", 3, token=mint_token(SECRET, "c", "T", "host")), 0.0)
    out = host.receive(Received(msgpack.packb([5, "end", "not empty"])), 1.0)
    assert [e.code for e in sent(out)] == [ErrorCode.BAD_FIELD]  # type: ignore[attr-defined]
    assert host.state is State.JOINED and "c" in d.rooms


def test_a_hello_whose_name_is_not_utf8_is_malformed_as_protocol_md_says() -> None:
    """protocol.md, Text fields: a str whose bytes are not UTF-8 is no valid message (a
    stranger's client expected BAD_FIELD "name must be valid UTF-8": the spec said so)."""
    import msgpack

    good = msgpack.packb([1, "r", "x", 1, None, None])
    for bad in (b"\xff\xfe", b"\xed\xa0\x80"):             # not UTF-8; a lone surrogate
        s = session(directory())
        out = s.receive(Received(good.replace(b"\xa1x", bytes([0xA0 | len(bad)]) + bad)), 0.0)
        assert sent(out) == [ErrorMsg(ErrorCode.MALFORMED, "not a single valid msgpack value")]
        assert closes(out) == [CloseCode.PROTOCOL_ERROR]


def test_a_hosts_notices_over_the_rate_keep_the_host() -> None:
    d = directory(secret=SECRET)
    host = session(d, 1)
    host.receive(hello("c", "t", 3, token=mint_token(SECRET, "c", "T", "host")), 0.0)
    note = Received(Notice("notice", "look at slide 3").serialize())
    for k in range(25):                             # 3 sent, 22 refused: not invalid messages
        host.receive(note, 1.0 + k / 10)
    assert host.state is State.JOINED and host.bad == 0


def test_recorders_joining_and_leaving_cost_the_room_one_notice_a_second() -> None:
    """A recorder's HELLO made the hub write NOTICE "recorded" to every connection of the room
    at once, and its leave "unrecorded": 30 joins a second cost a room of 2000 a core. The
    room is told with a tick, at most once a second; a joiner while it is recorded is told
    itself (protocol.md, NOTICE)."""
    d = directory()
    others = [session(d, c) for c in range(1, 101)]
    for k, s in enumerate(others):
        s.receive(hello("c", f"s{k}", 1), 0.0)
    room = d.rooms["c"]
    recorded = HubNotice("recorded", "rec").serialize()
    told: list[tuple[float, bytes, int]] = []
    conn = 200
    for step in range(40):                          # 2 s: a recorder joins and leaves 20 a second
        now = 0.05 * (step + 1)
        conn += 1
        rec = session(d, conn)
        out = rec.receive(hello("c", "rec", 2, options=HelloOptions(records=True)), now)
        assert not [a for a in out if isinstance(a, Notify)], "a join tells nobody else"
        if step % 2:
            assert not [a for a in rec.receive(PeerClose(1000, "bye"), now)
                        if isinstance(a, Notify)]
        told += [(now, data, len(to)) for data, to in room.tick(now, lambda c: False).sends
                 if isinstance(parse_hub(data), HubNotice)]
    times = [t for t, _, _ in told]
    assert told and all(b - a >= 0.99 for a, b in zip(times, times[1:], strict=False)), times
    assert told[0][1] == recorded and told[0][2] >= 100     # everyone, at the first tick
    late = session(d, 999)
    assert HubNotice("recorded", "rec") in sent(late.receive(hello("c", "late", 2), 2.1))


def test_a_change_of_recorder_and_a_short_recording_are_told() -> None:
    """From this session's review: the room was told only when it went from unrecorded to
    recorded and back, so a second recorder taking over was never named (joiners were told the
    first, gone), and a recorder that came and went between two ticks was never told."""
    d = directory()
    student = session(d, 1)
    student.receive(hello("c", "s", 1), 0.0)
    room = d.rooms["c"]

    def told(now: float) -> list[object]:
        return [m for data, to in room.tick(now, lambda c: False).sends if 1 in to
                for m in [parse_hub(data)] if isinstance(m, HubNotice)]
    a, b = session(d, 2), session(d, 3)
    a.receive(hello("c", "A", 2, options=HelloOptions(records=True)), 0.1)
    assert told(0.15) == [HubNotice("recorded", "A")]
    b.receive(hello("c", "B", 2, options=HelloOptions(records=True)), 0.2)
    a.receive(PeerClose(1000, "bye"), 0.3)
    assert told(0.35) == []                                 # a second apart at most
    assert told(1.2) == [HubNotice("recorded", "B")]
    late = session(d, 4)
    assert HubNotice("recorded", "B") in sent(late.receive(hello("c", "late", 2), 1.3))
    b.receive(PeerClose(1000, "bye"), 1.4)
    assert told(2.3) == [HubNotice("unrecorded", "")]
    c = session(d, 5)                                       # in and out within a tick
    c.receive(hello("c", "C", 2, options=HelloOptions(records=True)), 3.5)
    c.receive(PeerClose(1000, "bye"), 3.52)
    assert told(3.55) == [HubNotice("recorded", "C")]
    assert told(4.6) == [HubNotice("unrecorded", "")]


def test_a_failed_join_leaves_no_participant_and_no_room() -> None:
    d = directory(max_participants=1)
    a, b = session(d, 1), session(d, 2)
    a.receive(hello(name="a", roles=1), 0.0)
    out = b.receive(hello(name="b", roles=1), 0.0)
    assert [e.code for e in sent(out)] == [ErrorCode.FULL]  # type: ignore[attr-defined]
    assert closes(out) == [CloseCode.TRY_AGAIN]
    assert list(d.rooms["r"].participants) == [1]
    a.receive(Lost(), 1.0)
    assert not d.rooms


def test_our_own_bug_is_internal_never_the_peers() -> None:
    class Broken(HubDirectory):
        def join(self, *args: object, **kw: object):  # type: ignore[no-untyped-def,override]
            raise RuntimeError("a bug")

    d = Broken(HubConfig(), MODEL, 7, HubStats())
    s = session(d)
    out = s.receive(hello(), 0.0)
    failures = [a for a in out if isinstance(a, Failure)]
    assert len(failures) == 1 and isinstance(failures[0].error, RuntimeError)
    assert sent(out) == [ErrorMsg(ErrorCode.INTERNAL, "internal error")]
    assert closes(out) == [CloseCode.INTERNAL] and not d.rooms


def test_cluster_admission_holds_messages_and_gives_back_an_abandoned_id() -> None:
    d = directory()
    d.clustered = True
    s = session(d)
    out = s.receive(hello(roles=1), 0.0)
    assert [type(a) for a in out] == [Admit] and s.state is State.ADMITTING
    assert s.receive(point(1, 1), 0.01) == [] and s.receive(Deadline(), 0.02) == []
    out = s.receive(Admitted(42), 0.05)
    welcome = sent(out)[0]
    assert isinstance(welcome, Welcome) and welcome.participant_id == 42
    assert d.rooms["r"].participants[42].record == b"\x00\x2a" + quantise([1, 1])
    gone = session(d, 2)
    gone.receive(hello(name="b", roles=1), 0.0)
    gone.receive(Lost(), 0.01)
    assert gone.receive(Admitted(43), 0.05) == [Abandon("r", 43)]
    refused = session(d, 3)
    refused.receive(hello(name="c", roles=1), 0.0)
    out = refused.receive(AdmitFailed(LimitError("room full", ErrorCode.FULL)), 0.05)
    assert closes(out) == [CloseCode.TRY_AGAIN]
    flood = session(d, 4)
    flood.receive(hello(name="d", roles=1), 0.0)
    outs = [flood.receive(point(0, 0), 0.01) for _ in range(9)]
    assert closes(outs[-1]) == [CloseCode.POLICY] and 43 not in d.rooms["r"].participants


def test_the_table_names_every_live_transition_and_closing_costs_nothing() -> None:
    s = session(directory())
    s.receive(hello(), 0.0)
    s.receive(Restart(), 0.0)
    assert s.state is State.CLOSING
    for event in (point(0, 0), Refused("x"), PingIn(b""), Kicked(), Stuck(), Deadline()):
        assert s.receive(event, 0.1) == []
    states = [state for state, _ in TABLE]
    assert states == sorted(states, key=list(State).index), "rows grouped by state, in order"
    assert set(states) == set(State)


EXAMPLES: dict[type, object] = {
    Received: point(0, 0), Refused: Refused("x"), Broken: Broken(1002, "bad"),
    PingIn: PingIn(b""), PongIn: PongIn(), Fragment: Fragment(), PeerClose: PeerClose(1000, ""),
    Lost: Lost(), Overflow: Overflow(), Deadline: Deadline(), Expired: Expired(),
    Expiring: Expiring(),
    Admitted: Admitted(None), AdmitFailed: AdmitFailed(LimitError("full", ErrorCode.FULL)),
    Replaced: Replaced(), Resumed: Resumed(), Kicked: Kicked(), Stuck: Stuck(),
    Silent: Silent(), Restart: Restart(), Shutdown: Shutdown(), Ended: Ended(),
    Noticed: Noticed(b"\x93\x18\xa6notice\xa2hi"),
    Subscribed: Subscribed(Subscribe(0, 30, ())), MembersAsked: MembersAsked(MembersAsk(0, 0, 10))}


def in_state(state: State) -> Session:
    d = directory()
    d.clustered = state is State.ADMITTING
    s = session(d)
    if state is not State.CONNECTED:
        s.receive(hello(), 0.0)
    if state in (State.CLOSING, State.CLOSED):
        s.receive(Restart() if state is State.CLOSING else Lost(), 0.0)
    assert s.state is state
    return s


@pytest.mark.parametrize("key", list(TABLE), ids=lambda k: f"{k[0].name}-{k[1].__name__}")
def test_every_row_of_the_table_leads_where_it_says(key: tuple[State, type]) -> None:
    state, kind = key
    s = in_state(state)
    out = s.receive(EXAMPLES[kind], 0.5)  # type: ignore[arg-type]
    assert not [a for a in out if isinstance(a, Failure)], out
    assert s.state in (TABLE[key].next, State.CLOSING, State.CLOSED)
    if TABLE[key].next is state:
        assert s.state is state or closes(out), "a row that stays put closed without a word"


def test_the_hub_refuses_at_start_what_welcome_could_not_carry() -> None:
    for bad in ({"tick_hz": 2000.0}, {"stale_after": 100000.0}, {"max_participants": 70000}):
        with pytest.raises(ConfigError):
            check_config(dataclasses.replace(HubConfig(), **bad), MODEL)  # type: ignore[arg-type]
    check_config(HubConfig(), MODEL)


def test_a_frame_for_the_join_counts_the_new_viewer() -> None:
    d = directory()
    a, b = session(d, 1), session(d, 2)
    a.receive(hello(name="a"), 0.0)
    frames = [m for m in sent(b.receive(hello(name="b"), 0.0)) if isinstance(m, Frame)]
    assert frames[0].full and frames[0].watchers == 2
    # A stuck viewer is told (4000, the link stalled): the shell resets it if that is not taken.
    assert any(isinstance(x, Close) and x.code == CloseCode.STALLED
               for x in a.receive(Stuck(), 1.0))


def welcome_of(out: list[Action]) -> Welcome:
    w = sent(out)[0]
    assert isinstance(w, Welcome)
    return w


def resuming(secret: bytes | None, room: str = "r", name: str = "a", roles: int = 1,
             **kw: object) -> Received:
    from emolink.protocol import HelloOptions
    return hello(room, name, roles, options=HelloOptions(resume=secret), **kw)


def test_a_lost_sender_keeps_its_seat_stale_and_its_secret_works_once() -> None:
    d = directory(resume_grace=30.0)
    first = session(d, 1)
    w = welcome_of(first.receive(resuming(None), 0.0))
    assert w.options is not None and w.options.resume and w.options.grace == 30.0
    room = d.rooms["r"]
    first.receive(Lost(), 1.0)                     # the link went: the seat is held, stale
    assert room.participants[w.participant_id].stale and w.participant_id not in room.delta.leaves
    again = session(d, 2)
    w2 = welcome_of(again.receive(resuming(w.options.resume), 5.0))
    assert w2.participant_id == w.participant_id and w2.options is not None
    assert w2.options.resume != w.options.resume   # a new secret for the next outage
    replay = session(d, 3)                          # the old secret is spent
    assert welcome_of(replay.receive(resuming(w.options.resume), 6.0)).participant_id != \
        w.participant_id
    for other in (resuming(w2.options.resume, room="elsewhere"),
                  resuming(w2.options.resume, name="someone else"),
                  resuming(w2.options.resume, roles=3)):
        s = session(d, 9)
        s.receive(other, 7.0)
        assert d.rooms["r"].participants[w.participant_id].conn == 2   # not moved
        s.receive(PeerClose(1000, ""), 7.1)


def test_a_cluster_hub_writes_a_held_seat_out_and_takes_one_back_without_a_leave() -> None:
    import hashlib

    from emolink.hub.directory import Resumable, SeatKept
    from emolink.hub.room import Delta
    a, b = directory(resume_grace=30.0), directory(resume_grace=30.0)
    a.clustered = b.clustered = True
    s = session(a, 1)
    assert any(isinstance(x, Admit) for x in s.receive(resuming(None), 0.0))
    w = welcome_of(s.receive(Admitted(7), 0.0))            # the cluster's id, and a secret
    assert w.participant_id == 7 and w.options is not None and w.options.resume
    key = hashlib.sha256(w.options.resume).digest()
    assert a.take_effects() == [SeatKept(key, Resumable("r", 7, 1, "a"))]   # live: its TTL
    s.receive(Lost(), 1.0)
    [held] = a.take_effects()                              # held: for the grace
    assert isinstance(held, SeatKept) and (held.key, held.ttl) == (key, 30.0)
    assert (held.seat.room, held.seat.pid, held.seat.until) == ("r", 7, 31.0)
    on_b = b.room_for("r")                                 # hub B knew 7 as A's
    on_b.remote_join(7, "a", "A")
    on_b.delta = Delta()
    back = session(b, 1)
    back.receive(resuming(w.options.resume), 2.0)
    w2 = welcome_of(back.receive(Admitted(7, resumed=True), 2.0))
    assert w2.participant_id == 7 and w2.options is not None and w2.options.resumed
    assert not w.options.resumed
    assert on_b.local[7].conn == 1 and 7 not in on_b.remote
    assert not (on_b.delta.joins or on_b.delta.leaves)     # B's viewers: nothing happened
    on_a = a.rooms["r"]
    on_a.delta = Delta()
    assert on_a.hand_over(7, "a", "B") and on_a.remote[7].hub == "B"   # A hears of it
    a.expire(40.0)                                         # A's grace: nothing leaves
    assert not on_a.delta.leaves and 7 in on_a.participants


def test_a_cluster_hub_writes_a_seat_at_its_welcome_and_lets_a_lingering_one_go() -> None:
    import hashlib

    from emolink.hub.directory import Resumable, SeatKept, SeatSpent
    from emolink.hub.room import Delta
    d = directory(resume_grace=30.0)
    d.clustered = True
    s = session(d, 1)
    s.receive(resuming(None), 0.0)
    w = welcome_of(s.receive(Admitted(7), 0.0))
    assert w.options is not None and w.options.resume
    key = hashlib.sha256(w.options.resume).digest()
    assert d.take_effects() == [SeatKept(key, Resumable("r", 7, 1, "a"))]   # live: no grace yet
    room = d.rooms["r"]
    room.delta = Delta()
    # Another hub took the seat off the lingering connection: it is that hub's, no leave.
    assert not room.hand_over(7, "a", "B")                 # not without ``live``
    assert room.hand_over(7, "a", "B", live=True)
    assert room.remote[7].hub == "B" and 7 not in room.local and 1 not in room.by_conn
    assert not (room.delta.leaves or room.delta.joins)
    out = s.receive(Resumed(), 1.0)                        # the backplane's notice
    assert any(isinstance(x, Close) and x.code == 1000
               and x.reason == "resumed on a newer connection" for x in out)
    assert not any(isinstance(x, Send) for x in out)       # no ERROR before it
    assert not room.delta.leaves and d.take_effects() == [SeatSpent("r", key)]   # spent


def test_a_failed_cluster_resume_gives_back_only_what_it_took() -> None:
    """A join that fails after the cluster admitted a resume (here: the hub's snapshot budget
    is spent, so a viewer's join is refused FULL). A seat taken off a connection still up here
    stays that connection's: no Abandon (the cluster would free it on every hub). A seat
    claimed from another hub leaves here too: no ghost of it stays in this hub's room."""
    from emolink.hub.limits import SnapshotBudget
    from emolink.hub.room import Delta
    d = directory(resume_grace=30.0)
    d.clustered = True
    first = session(d, 1)
    first.receive(resuming(None), 0.0)
    w = welcome_of(first.receive(Admitted(7), 0.0))
    assert w.options is not None and w.options.resume
    d.snapshots = SnapshotBudget(1)
    d.snapshots.take(99, b"x" * 10)                # a viewer that does not read holds it
    again = session(d, 2)
    again.receive(resuming(w.options.resume, roles=3), 0.1)
    out = again.receive(Admitted(7, resumed=True, lingering=True), 0.1)
    assert closes(out) == [CloseCode.TRY_AGAIN]
    assert not [a for a in out if isinstance(a, Abandon) and a.pid]
    room = d.rooms["r"]
    assert room.local[7].conn == 1 and room.by_conn[1].pid == 7
    gone = session(d, 3)                           # the same, its connection gone first
    gone.receive(resuming(w.options.resume), 0.2)
    gone.receive(Lost(), 0.2)
    # Nothing to give back: the seat stays the older connection's.
    assert gone.receive(Admitted(7, resumed=True, lingering=True), 0.2) == []
    room.remote_join(8, "b", "B")                  # known here as hub B's
    room.delta = Delta()
    third = session(d, 4)
    third.receive(resuming(b"s" * 16, name="b", roles=3), 0.3)
    out = third.receive(Admitted(8, resumed=True), 0.3)
    assert Abandon("r", 8) in out                  # the cluster frees it everywhere ...
    assert 8 not in room.remote and 8 not in room.participants   # ... and here
    assert 8 in room.delta.leaves                  # this hub's viewers see it leave


def test_a_held_seat_leaves_after_the_grace_and_a_close_is_a_leave() -> None:
    d = directory(resume_grace=10.0)
    s = session(d, 1)
    pid = welcome_of(s.receive(resuming(None), 0.0)).participant_id
    s.receive(Lost(), 1.0)
    d.expire(5.0)
    assert pid in d.rooms["r"].participants
    d.expire(11.5)
    assert not d.rooms                              # gone, and the room with it
    bye = session(d, 2)
    bye.receive(resuming(None), 20.0)
    bye.receive(PeerClose(1000, "bye"), 21.0)       # a client that means to leave
    assert not d.rooms
    stalled = session(d, 3)
    stalled.receive(resuming(None), 30.0)
    stalled.receive(PeerClose(CloseCode.STALLED, "link stalled"), 31.0)
    assert len(d.rooms["r"].participants) == 1      # 4000: dropped a silent link, held


def test_a_resume_while_the_old_connection_lingers_moves_the_seat() -> None:
    d = directory()
    old = session(d, 1)
    w = welcome_of(old.receive(resuming(None), 0.0))
    new = session(d, 2)
    out = new.receive(resuming(w.options.resume if w.options else None), 3.0)
    assert welcome_of(out).participant_id == w.participant_id and Notify(1, Resumed()) in out
    assert closes(old.receive(Resumed(), 3.0)) == [CloseCode.NORMAL]
    room = d.rooms["r"]
    assert room.participants[w.participant_id].conn == 2 and not room.delta.leaves
    assert list(room.by_conn) == [2]


def test_a_private_hub_resumes_only_with_a_valid_token_for_that_name() -> None:
    d = directory(secret=SECRET)
    tok = mint_token(SECRET, "c", "Aiko", "sender")
    s = session(d, 1)
    w = welcome_of(s.receive(resuming(None, "c", "x", token=tok), 0.0))
    s.receive(Lost(), 1.0)
    thief = session(d, 2)                  # the secret without a token: refused at the door
    out = thief.receive(resuming(w.options.resume if w.options else None, "c", "x"), 2.0)
    assert closes(out) == [CloseCode.POLICY]
    other = mint_token(SECRET, "c", "Ben", "sender")   # a token for someone else
    b = session(d, 3)
    assert welcome_of(b.receive(resuming(w.options.resume if w.options else None, "c", "x",
                                         token=other), 2.0)).participant_id != w.participant_id
    back = session(d, 4)
    assert welcome_of(back.receive(resuming(w.options.resume if w.options else None, "c", "x",
                                            token=tok), 3.0)).participant_id == w.participant_id


@given(st.lists(st.integers(0, 4096), min_size=1, max_size=200),
       st.sampled_from([1, 2, 4, 8, 32]), st.integers(1, 40))
def test_the_point_bucket_allows_what_a_token_bucket_allows(gaps: list[int], rate: int,
                                                            burst: int) -> None:
    """The bucket kept as one time (GCRA) against a plain token count; times in 1/1024 s and
    rates in powers of two keep both exact."""
    from emolink.hub.limits import TokenBucket

    bucket = TokenBucket(float(rate), float(burst), limit=3)
    tokens, last, now = float(burst), 0.0, 0.0
    for gap in gaps:
        now += gap / 1024
        tokens, last = min(float(burst), tokens + (now - last) * rate), now
        allowed = tokens >= 1.0
        if allowed:
            tokens -= 1.0
        assert bucket.take(now) is allowed


def test_the_point_bucket_is_abusive_past_its_limit_within_one_window() -> None:
    from emolink.hub.limits import TokenBucket

    bucket = TokenBucket(10.0, 2.0, window=10.0, limit=3)
    results = [bucket.take(0.0) for _ in range(6)]          # 2 allowed, 4 refused
    assert results == [True, True, False, False, False, False] and bucket.abusive
    later = TokenBucket(10.0, 2.0, window=10.0, limit=3)
    assert [later.take(t) for t in (0.0, 0.0, 0.0, 0.0, 0.0)][2:] == [False] * 3
    assert not later.abusive                                 # 3 refusals: not over 3
    assert later.take(10.0) and later.take(10.0) and not later.take(10.0)
    assert not later.abusive                                 # a new window: 1 refusal


@given(st.floats(0.0, 1e7), st.sampled_from([1.5, 3.0, 30.0, 100.0, 7.0]),
       st.sampled_from([1, 5, 30, 1000]))
def test_a_full_bucket_gives_its_whole_burst_at_any_clock_value(now: float, rate: float,
                                                                 burst: int) -> None:
    """At a monotonic clock's large values the sum of steps rounds: the burst's last take must
    not be refused for it (30 of 30 at 70000.0, 1000 of 1000 at 40000.0 were one short)."""
    from emolink.hub.limits import TokenBucket

    bucket = TokenBucket(rate, float(burst), limit=0)
    assert [bucket.take(now) for _ in range(burst + 1)] == [True] * burst + [False]
    assert bucket.take(now + 1.0 / rate)               # one more a step later
    assert TokenBucket(30.0, 30.0).take(70000.0)


def test_a_bucket_without_a_positive_rate_is_refused() -> None:
    from emolink.hub.limits import TokenBucket

    with pytest.raises(ValueError, match="positive"):
        TokenBucket(0.0, 5.0)


def test_a_point_the_room_refuses_on_the_fast_path_is_answered_not_raised() -> None:
    """Were the room ever to lack a sender's connection (our bug), its POINT gets the general
    path's answer (ERROR NOT_SENDER), not an exception out of the shell's read."""
    d = directory()
    s = session(d)
    s.receive(hello(), 0.0)
    del d.rooms["r"].by_conn[1]
    out = s.point(quantise([0.5, 0.5]), 1.0)
    assert [m.code for m in sent(out) if isinstance(m, ErrorMsg)] == [ErrorCode.NOT_SENDER]


def _observed(d: HubDirectory, s: Session, outs: list[list[Action]]) -> object:
    room = d.rooms.get("r")
    b = s.points
    return ([[repr(a) for a in out] for out in outs], s.state, s.bad,
            d.stats.points_in, dict(d.stats.errors), dict(d.stats.closes),
            (b.due, b.window_start, b.excess),
            None if room is None else sorted((p.pid, p.record, p.stale)
                                             for p in room.participants.values()))


POINT_PAYLOADS = st.one_of(
    st.binary(min_size=2, max_size=2).filter(lambda q: max(q) <= 254),   # a room's points
    st.binary(min_size=1, max_size=4))                                    # anything else
PACES = st.one_of(st.sampled_from([0.0, 0.001, 0.05, 0.3, 11.0]),
                  st.floats(min_value=0.0, max_value=0.5))


@given(st.lists(st.tuples(POINT_PAYLOADS, PACES), max_size=80), st.booleans())
def test_the_point_fast_path_is_the_tables_way_on_any_stream(
        stream: list[tuple[bytes, float]], sender: bool) -> None:
    """``Session.point`` (what the shell calls for a small frame) against (JOINED, Received)
    for the same POINT payloads, any length, any byte, at any pace (floods included): the same
    actions, state, counters, bucket and room, point for point. The fast path took from the
    bucket twice for a point it handed to the table (the bucket ran out twice as fast)."""
    seen = []
    for fast in (True, False):
        d = directory()
        s = session(d, abuse_limit=3, point_burst=2.0, point_rate=5.0)   # floods come soon
        s.receive(hello(roles=3 if sender else 2), 0.0)
        now, outs = 0.0, []
        for q, dt in stream:
            now += dt
            outs.append(s.point(q, now) if fast else
                        s.receive(Received(bytes((0xC4, len(q))) + q), now))
        seen.append(_observed(d, s, outs))
    assert seen[0] == seen[1]


def test_a_welcome_the_hub_cannot_build_is_its_own_error_not_the_peers() -> None:
    """A WELCOME our configuration cannot carry (check_config refuses it at start; here the
    directory is made without it) is INTERNAL and logged: never BAD_FIELD, a permanent refusal
    the client would give up on, for a HELLO that broke no rule."""
    s = session(directory(tick_hz=2000.0))
    out = s.receive(hello(), 0.0)
    errors = [m for m in sent(out) if isinstance(m, ErrorMsg)]
    assert [e.code for e in errors] == [ErrorCode.INTERNAL]
    assert [a for a in out if isinstance(a, Failure)] and closes(out) == [CloseCode.INTERNAL]


def test_a_single_hub_keeps_no_seat_effects() -> None:
    """Seat effects are for a cluster's Redis; a single hub must not collect them (nothing would
    take them: a list that grows with every join)."""
    d = directory(resume_grace=30.0)
    for conn in range(1, 30):
        s = session(d, conn)
        welcome_of(s.receive(resuming(None, name=f"n{conn}"), 0.0))
        s.receive(Lost(), 1.0)
    d.expire(40.0)
    assert d.effects == [] and not d.resumes


def test_an_open_hub_takes_no_notice_and_a_rooms_hosts_share_one_allowance() -> None:
    """On an open hub anyone could end every class: NOTICE needs a host's token. And a notice
    costs a send to everyone in the room, so its allowance is the room's, not a host's."""
    d = directory()
    anyone = session(d, 1)
    anyone.receive(hello("c", "x", 3), 0.0)
    for kind, text in (("end", ""), ("notice", "hi")):
        out = anyone.receive(Received(Notice(kind, text).serialize()), 0.5)
        assert [e.code for e in sent(out)] == [ErrorCode.AUTH]  # type: ignore[attr-defined]
    assert anyone.state is State.JOINED and "c" in d.rooms
    d = directory(secret=SECRET)
    hosts = [session(d, n) for n in (1, 2)]
    for n, h in enumerate(hosts):
        h.receive(hello("c", f"t{n}", 3, token=mint_token(SECRET, "c", f"T{n}", "host")), 0.0)
    note = Received(Notice("notice", "slide 3").serialize())
    took = [bool([a for a in h.receive(note, 1.0) if isinstance(a, Notify)])
            for h in (hosts[0], hosts[1], hosts[0], hosts[1])]
    assert took == [True, True, True, False]         # three between them, not three each


def test_a_kick_of_a_held_seat_removes_it_and_spends_its_secret() -> None:
    d = directory(resume_grace=30.0, secret=SECRET)
    host, gone = session(d, 1), session(d, 2)
    host.receive(hello("r", "t", 3, token=mint_token(SECRET, "r", "t", "host")), 0.0)
    g = mint_token(SECRET, "r", "g", "sender")
    w = welcome_of(gone.receive(resuming(None, name="g", token=g), 0.0))
    gone.receive(Lost(), 0.5)                        # held for its secret, no connection
    pid = w.participant_id
    assert pid in d.rooms["r"].held
    host.receive(Received(Kick(pid).serialize()), 1.0)
    assert pid not in d.rooms["r"].participants and not d.holding
    assert w.options is not None
    out = session(d, 3).receive(resuming(w.options.resume, name="g", token=g), 2.0)
    assert sent(out) == [ErrorMsg(ErrorCode.AUTH, "removed by the host")]   # barred, not back
    host.receive(Received(Notice("readmit", "g").serialize()), 3.0)        # let back in
    back = welcome_of(session(d, 4).receive(resuming(w.options.resume, name="g", token=g), 4.0))
    assert back.participant_id != pid and back.options is not None and not back.options.resumed
