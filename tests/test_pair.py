"""A client core against a hub session, through memory (h11's ``ConnectionPair``): no socket,
no loop, no clock. What the session writes, the client reads; how a connection ends, the
client's core is told. The same lives over real sockets: test_client_life.py."""

from __future__ import annotations

import random
from dataclasses import dataclass, field

from emolink.clientcore import ClientCore, ClientState, Ending
from emolink.hub.auth import mint_class_token
from emolink.hub.config import HubConfig, HubStats
from emolink.hub.directory import HubDirectory
from emolink.hub.events import Action, Close, Event, Lost, Notify, PeerClose, Received, Send
from emolink.hub.limits import SessionLimits
from emolink.hub.session import Session, State
from emolink.model import EmotionModel
from emolink.protocol import CloseCode, ErrorMsg, Hello, Welcome, parse_hub, quantise

MODEL = EmotionModel.builtin()
SECRET = "a-test-secret-that-is-long-enough-0123456789"


@dataclass
class Hub:
    """One directory and the sessions on it, by connection id: ``Notify`` goes between them."""

    directory: HubDirectory
    sessions: dict[int, Session] = field(default_factory=dict)
    ends: dict[int, Ending] = field(default_factory=dict)      # how each connection ended
    ids = iter(range(1, 10_000))

    def open(self) -> int:
        conn = next(self.ids)
        self.sessions[conn] = Session(conn, self.directory, SessionLimits())
        return conn

    def feed(self, conn: int, event: Event, now: float) -> list[Action]:
        out = self.sessions[conn].receive(event, now)
        for a in out:
            if isinstance(a, Notify) and a.conn in self.sessions:
                self.client_side(a.conn, self.feed(a.conn, a.event, now))
        return out

    def client_side(self, conn: int, actions: list[Action]) -> None:
        """What a connection's peer learns from ``actions``: its last ERROR and the close."""
        error = None
        for a in actions:
            if isinstance(a, Send) and isinstance(m := parse_hub(a.data), ErrorMsg):
                error = m
            if isinstance(a, Close):
                self.ends[conn] = Ending(a.reason, error.code if error else None,
                                         close_code=a.code, close_reason=a.reason)


@dataclass
class Client:
    """A sender's core and its current connection to ``hub``."""

    hub: Hub
    name: str
    token: str | None = None
    core: ClientCore = field(default_factory=lambda: ClientCore(rng=random.Random(1),
                                                                resume=True))
    conn: int = 0
    pid: int = 0

    def connect(self, now: float) -> list[object]:
        """An attempt: the HELLO out, the hub's answer read; the messages it got."""
        self.core.connecting(now)
        self.conn = self.hub.open()
        hello = Hello("7b", self.name, 1, MODEL.id, self.token,
                      options=self.core.hello_options())
        out = self.hub.feed(self.conn, Received(hello.serialize()), now)
        msgs: list[object] = [parse_hub(a.data) for a in out if isinstance(a, Send)]
        for m in msgs:
            self.core.heard(now)
            if isinstance(m, Welcome):
                self.core.welcomed(now, m.participant_id, m.epoch, m.options)
                self.pid = m.participant_id
        self.hub.client_side(self.conn, out)
        if self.conn in self.hub.ends:
            self.core.ended(now, self.hub.ends[self.conn])
        return msgs

    def lose_link(self, now: float) -> float | None:
        """The link dies (the hub notices), and the client's core is told: its next delay."""
        self.hub.feed(self.conn, Lost(), now)
        return self.core.ended(now, Ending("link lost", stalled=True))


def hub(**config: object) -> Hub:
    return Hub(HubDirectory(HubConfig(**config), MODEL, 7, HubStats()))  # type: ignore[arg-type]


def test_a_sender_keeps_its_id_through_a_lost_link() -> None:
    h = hub(resume_grace=30.0)
    c = Client(h, "Aiko")
    c.connect(0.0)
    assert c.core.state is ClientState.JOINED and c.pid
    first = c.pid
    h.feed(c.conn, Received(b"\xc4\x02" + quantise([1.0, 1.0])), 0.5)
    delay = c.lose_link(1.0)
    assert delay is not None and 0 <= delay <= 1.0           # a stall cut: uniform [0, 1 s]
    c.connect(1.0 + delay)
    assert c.pid == first and c.core.resumes == 1
    room = h.directory.rooms["7b"]
    assert room.participants[first].record == room.participants[first].head + quantise([1, 1])


def test_a_classmate_typing_my_name_is_refused_for_good_and_i_stay() -> None:
    h = hub(secret=SECRET)
    link = mint_class_token(SECRET, "7b", 30)
    me, thief = Client(h, "Aiko", link), Client(h, "aiko", link)
    me.connect(0.0)
    msgs = thief.connect(0.5)
    assert [m.text for m in msgs if isinstance(m, ErrorMsg)] == [  # type: ignore[attr-defined]
        "that name is taken: choose another"]
    assert thief.core.state is ClientState.REFUSED                 # permanent: it stops
    assert me.core.state is ClientState.JOINED and me.conn not in h.ends
    assert h.sessions[me.conn].state is State.JOINED


def test_my_second_tab_with_my_secret_takes_the_seat_and_the_first_stops() -> None:
    h = hub(resume_grace=30.0)
    tab1 = Client(h, "Aiko")
    tab1.connect(0.0)
    tab2 = Client(h, "Aiko")
    tab2.core.secret = tab1.core.secret            # the same tab's secret (a reload)
    tab2.connect(1.0)
    assert tab2.pid == tab1.pid
    end = h.ends[tab1.conn]
    assert end.close_code == CloseCode.NORMAL and end.taken_over
    assert tab1.core.ended(1.0, end) is None and tab1.core.state is ClientState.REFUSED


def test_a_peer_that_leaves_frees_its_seat_at_once() -> None:
    h = hub(resume_grace=30.0)
    c = Client(h, "Ben")
    c.connect(0.0)
    h.feed(c.conn, PeerClose(1000, "bye"), 1.0)
    assert not h.directory.rooms and not h.directory.resumes
