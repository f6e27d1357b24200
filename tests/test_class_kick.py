"""A host removes a participant, and lets a mistaken one back in (issue 32, item 9): protocol.md,
KICK and NOTICE "readmit". A real hub on 127.0.0.1, real websocket clients: the host a raw
connection speaking the protocol, the student the Python ``Sender`` (whose client core takes the
close 1008 "removed by the host" as final)."""

from __future__ import annotations

import asyncio

import pytest
from websockets.asyncio.client import ClientConnection, connect

from emolink.clientcore import ClientState
from emolink.hub.auth import mint_token
from emolink.protocol import (
    ROLE_SEND,
    ROLE_VIEW,
    ErrorCode,
    ErrorMsg,
    Hello,
    HubMessage,
    HubNotice,
    Kick,
    Notice,
    Welcome,
    parse_hub,
)
from emolink.reconnect import RefusedError
from emolink.sender import Sender

from .helpers import member, run, running_hub, until

SECRET = "k" * 40
REMOVED = "removed by the host"


async def host(url: str, name: str = "T") -> tuple[ClientConnection, list[HubMessage]]:
    """A host's connection (a grid with a host token) and the list its messages go into."""
    return await member(url, Hello("c", name, ROLE_SEND | ROLE_VIEW,
                                   token=mint_token(SECRET, "c", name, "host")))


def notices(got: list[object], kind: str | None = None) -> list[HubNotice]:
    return [m for m in got if isinstance(m, HubNotice) and kind in (None, m.kind)]


async def student(url: str, name: str = "Aiko") -> Sender:
    s = Sender(url, "c", name, token=mint_token(SECRET, "c", name, "sender"))
    s.start()
    await s.wait_connected(5)
    return s


def test_a_removed_student_stays_out_until_the_host_lets_them_back_in() -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub:
            ws, got = await host(hub.url)
            aiko = await student(hub.url)
            assert aiko.welcome is not None
            pid = aiko.welcome.participant_id
            reconnects = aiko.reconnects
            await ws.send(Kick(pid).serialize())
            # The student stops for good, in those words: no reconnection.
            await until(lambda: aiko.core.state is ClientState.CLOSED, what="the student stops")
            assert aiko.reason == REMOVED
            await asyncio.sleep(1.0)
            assert aiko.reconnects == reconnects, "a removed student came back by itself"
            await aiko.close()
            # The hosts are told whom they removed.
            await until(lambda: notices(got, "removed") != [], what="NOTICE removed")
            assert notices(got, "removed") == [HubNotice("removed", "Aiko")]
            # A new connection under that name (a reload, a new tab: a new Sender) is refused.
            again = Sender(hub.url, "c", "Aiko", token=mint_token(SECRET, "c", "Aiko", "sender"))
            again.start()
            with pytest.raises(RefusedError, match=REMOVED):
                await again.wait_connected(5)
            assert again.core.state is ClientState.REFUSED
            await again.close()
            # A host that joins later (a reloaded grid) is told too, after its WELCOME.
            ws2, got2 = await host(hub.url, "T2")
            await until(lambda: notices(got2, "removed") != [], what="the late host's list")
            assert notices(got2, "removed") == [HubNotice("removed", "Aiko")]
            # Let back in: by the name as the hub compares names (case aside).
            await ws.send(Notice("readmit", "aiko").serialize())
            for g in (got, got2):
                await until(lambda g=g: notices(g, "readmitted") != [], what="NOTICE readmitted")
                assert notices(g, "readmitted") == [HubNotice("readmitted", "Aiko")]
            back = await student(hub.url)
            assert back.core.state is ClientState.JOINED
            await back.close()
            # A name nobody removed: BAD_FIELD, and the host's connection stays.
            await ws.send(Notice("readmit", "Ben").serialize())
            await until(lambda: any(isinstance(m, ErrorMsg) for m in got), what="the ERROR")
            err = [m for m in got if isinstance(m, ErrorMsg)]
            assert err == [ErrorMsg(ErrorCode.BAD_FIELD, "nobody of that name was removed")]
            await ws.close()
            await ws2.close()
    run(main())


def test_only_a_host_lets_back_in_and_the_end_of_class_lifts_every_bar() -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub:
            ws, got = await host(hub.url)
            aiko = await student(hub.url)
            ben = await student(hub.url, "Ben")
            assert aiko.welcome is not None
            await ws.send(Kick(aiko.welcome.participant_id).serialize())
            await until(lambda: aiko.core.state is ClientState.CLOSED, what="the student stops")
            await aiko.close()
            # A student may not let anyone back in (nor remove anyone).
            async with connect(hub.url, compression=None) as raw:
                await raw.send(Hello("c", "Cai", ROLE_SEND,
                                     token=mint_token(SECRET, "c", "Cai", "sender")).serialize())
                first = parse_hub(await raw.recv(), 2)
                assert isinstance(first, Welcome)
                await raw.send(Notice("readmit", "Aiko").serialize())
                while not isinstance(m := parse_hub(await raw.recv(), 2), ErrorMsg):
                    pass
                assert m.code == ErrorCode.AUTH
            assert hub.directory.bars.barred("c", "Aiko", 0.0)
            await ws.send(Notice("end").serialize())
            await until(lambda: ben.core.state is ClientState.CLOSED, what="the class ends")
            await ben.close()
            assert not hub.directory.bars.names("c", 0.0), "the end of the class kept a bar"
    run(main())


def test_an_open_hub_refuses_a_kick_since_a_removed_client_stays_away() -> None:
    """Anyone on an open hub could remove everyone for good (a removed client does not come
    back: the mutation fuzzer's KICKs emptied its normal room): only a host token may kick."""
    async def main() -> None:
        async with running_hub() as hub:
            async with connect(hub.url, compression=None) as ws:
                await ws.send(Hello("c", "T", ROLE_VIEW).serialize())
                assert isinstance(parse_hub(await ws.recv(), 2), Welcome)
                aiko = Sender(hub.url, "c", "Aiko")
                aiko.start()
                await aiko.wait_connected(5)
                assert aiko.welcome is not None
                await ws.send(Kick(aiko.welcome.participant_id).serialize())
                while not isinstance(m := parse_hub(await ws.recv(), 2), ErrorMsg):
                    pass
                assert m == ErrorMsg(ErrorCode.AUTH, "only a host may remove participants")
                await asyncio.sleep(0.3)
                assert aiko.core.state is ClientState.JOINED and aiko.reconnects == 0
                await aiko.close()
    run(main())
