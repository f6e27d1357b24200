"""A connection whose token expires mid-class is warned before it is cut (issue 32, item 1):
protocol.md, NOTICE "expiring", 5 minutes (``EXPIRY_WARNING_S``) before the token's ``exp``, or
at once after WELCOME when less is left. The session's timers (pure, no clock) and a real hub."""

from __future__ import annotations

import asyncio

from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

from emolink.hub.auth import mint_token
from emolink.hub.events import Expiring, Received, StartTimer
from emolink.hub.session import EXPIRY_WARNING_S, expiry_notice
from emolink.protocol import ROLE_SEND, ErrorCode, ErrorMsg, Hello, HubNotice, Welcome, parse_hub

from .helpers import run, running_hub
from .test_session import directory, session

SECRET = "e" * 40


def test_a_token_with_minutes_left_is_warned_five_minutes_before_it_expires() -> None:
    d = directory(secret=SECRET)
    s = session(d, 1)
    token = mint_token(SECRET, "c", "Aiko", "sender", ttl=1800)
    out = s.receive(Received(Hello("c", "Aiko", ROLE_SEND, token=token).serialize()), 0.0)
    warn = [a for a in out if isinstance(a, StartTimer) and a.event == Expiring()]
    assert len(warn) == 1 and abs(warn[0].delay - (1800 - EXPIRY_WARNING_S)) < 2.0
    assert [a.data for a in s.receive(Expiring(), 1500.0)] == [    # type: ignore[attr-defined]
        HubNotice("expiring", "your link expires in 5 minutes").serialize()]


def test_the_warning_says_whole_minutes() -> None:
    for left, words in ((300.0, "5 minutes"), (61.0, "2 minutes"), (0.5, "1 minute")):
        assert expiry_notice(left) == HubNotice("expiring",
                                                f"your link expires in {words}").serialize()


def test_a_real_hub_warns_a_short_token_at_once_then_closes_it_when_it_expires() -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub:
            token = mint_token(SECRET, "c", "Aiko", "sender", ttl=2)
            got: list[object] = []
            async with connect(hub.url, compression=None) as ws:
                await ws.send(Hello("c", "Aiko", ROLE_SEND, token=token).serialize())
                try:
                    while True:
                        got.append(parse_hub(await asyncio.wait_for(ws.recv(), 5), 2))
                except ConnectionClosed:
                    pass
                assert ws.close_code == 1008
            assert isinstance(got[0], Welcome)
            notes = [m for m in got if isinstance(m, HubNotice)]
            assert notes == [HubNotice("expiring", "your link expires in 1 minute")]
            assert got.index(notes[0]) < got.index(ErrorMsg(ErrorCode.AUTH, "token expired"))
    run(main())
