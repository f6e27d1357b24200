"""A recording hub tells every participant that the class is recorded, and by whom (issue 32,
item 10): protocol.md, HELLO options ``records`` and NOTICE "recorded" / "unrecorded". A real hub
on 127.0.0.1, the real ``Recorder`` (as ``emolink record`` runs it) and raw student connections;
the pages' side is in tests/test_web_class_controls.py."""

from __future__ import annotations

import asyncio
from pathlib import Path

from websockets.asyncio.client import ClientConnection

from emolink.hub.auth import mint_token
from emolink.protocol import ROLE_SEND, Hello, HubMessage, HubNotice, Status, Welcome
from emolink.record.mcapio import read_recording
from emolink.record.recorder import Recorder

from .helpers import member, run, running_hub, until

SECRET = "r" * 40


async def student(url: str, name: str) -> tuple[ClientConnection, list[HubMessage]]:
    return await member(url, Hello("c", name, ROLE_SEND,
                                   token=mint_token(SECRET, "c", name, "sender")))


def said(got: list[object]) -> list[HubNotice]:
    return [m for m in got if isinstance(m, HubNotice)]


def test_the_room_is_told_who_records_it_and_when_it_no_longer_is(tmp_path: Path) -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub:
            aiko, got = await student(hub.url, "Aiko")
            rec = Recorder(hub.url, "c", tmp_path / "c.mcap", name="Ms Sato",
                           token=mint_token(SECRET, "c", "Ms Sato", "viewer"))
            rec.start()
            await rec.wait_connected(5)
            await until(lambda: said(got) != [], what="NOTICE recorded")
            assert said(got) == [HubNotice("recorded", "Ms Sato")]
            # A student who joins while it records is told after its WELCOME and STATUS.
            ben, got_ben = await student(hub.url, "Ben")
            await until(lambda: said(got_ben) != [], what="the newcomer's NOTICE")
            kinds = [type(m) for m in got_ben[:3]]
            assert kinds == [Welcome, Status, HubNotice], got_ben[:3]
            assert said(got_ben) == [HubNotice("recorded", "Ms Sato")]
            await rec.close()
            for g in (got, got_ben):
                await until(lambda g=g: said(g)[-1].kind == "unrecorded", what="unrecorded")
                assert said(g) == [HubNotice("recorded", "Ms Sato"), HubNotice("unrecorded", "")]
            # A student who joins now is told nothing.
            cai, got_cai = await student(hub.url, "Cai")
            await asyncio.sleep(1.2)
            assert said(got_cai) == []
            for ws in (aiko, ben, cai):
                await ws.close()
        recording = read_recording(tmp_path / "c.mcap")      # the notices are not in it
        assert recording.complete and list(recording.frames()), "the recording is unreadable"
    run(main())
