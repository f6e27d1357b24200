"""Round four of the attacks on the seats, over real sockets on a real hub: class-link ghosts,
a classmate typing seated names, one address opening every room, ghost seats filling a room,
the snapshot budget and the teacher, and /metrics labels. The accounting itself is tested in
memory in test_attacks4_seats.py."""

from __future__ import annotations

import asyncio
import re
import urllib.request

from benchmarks.hostile import UPGRADE, errors_in, frame, ghost_joins, hello_answer
from emolink.clientcore import ClientState
from emolink.hub.auth import mint_class_token, mint_token
from emolink.protocol import CloseCode, ErrorCode, Hello, HelloOptions
from emolink.receiver import Receiver
from emolink.sender import Sender

from .helpers import run, running_hub, until

SECRET = "a-test-secret-that-is-long-enough-0123456789"


def resuming(room: str, name: str, token: str | None = None, roles: int = 1) -> bytes:
    return Hello(room, name, roles, token=token, options=HelloOptions()).serialize()


def test_forty_ghosts_of_a_class_link_for_ten_leave_the_eleventh_name_refused() -> None:
    link = mint_class_token(SECRET, "7b", 10)

    async def main() -> None:
        async with running_hub(secret=SECRET, resume_grace=30.0) as hub:
            host = mint_token(SECRET, "7b", "teacher", "host")
            async with Receiver(hub.url, "7b", token=host) as rx:
                await rx.wait_connected()
                await ghost_joins(hub.port, 40, lambda i: resuming("7b", f"g{i:02d}", link),
                                  "rst")
                await until(lambda: len(hub.rooms["7b"].held) >= 10, what="held seats")
                await asyncio.sleep(0.3)
                assert len(hub.rooms["7b"].participants) == 10      # the ghosts: held seats
                got, close = await hello_answer(hub.port, Hello("7b", "late", 1, token=link))
                assert errors_in(got) == [ErrorCode.AUTH] and close == CloseCode.POLICY
                assert "class link is full" in got[-1][2]             # type: ignore[index]
                await until(lambda: len(rx.table.names) == 10, what="the grid")
    run(main())


def test_typing_a_seated_classmates_name_evicts_nobody() -> None:
    link = mint_class_token(SECRET, "7b", 30)

    async def main() -> None:
        async with running_hub(secret=SECRET) as hub:
            victims = [Sender(hub.url, "7b", n, token=link) for n in ("Aiko", "Ben", "Chloé")]
            for v in victims:
                await v.__aenter__()
            try:
                for v in victims:
                    await v.wait_connected()
                for name in ("Aiko", "ben", "Chloe\u0301", "AIKO"):
                    got, close = await hello_answer(hub.port, Hello("7b", name, 1, token=link))
                    assert close == CloseCode.POLICY, name
                    assert got and got[-1][2] == "that name is taken: choose another"  # type: ignore[index]
                await asyncio.sleep(0.5)
                assert all(v.state is ClientState.JOINED and not v.reconnects
                           for v in victims), [v.reason for v in victims]
                assert sorted(p.name for p in hub.rooms["7b"].participants.values()) == [
                    "Aiko", "Ben", "Chloé"]
            finally:
                for v in victims:
                    await v.__aexit__(None, None, None)
    run(main(), timeout=60)


def test_one_address_cannot_take_every_room_and_a_teacher_still_opens_one() -> None:
    async def main() -> None:
        async with running_hub(max_rooms=100, rooms_per_address=20,
                               resume_grace=2.0) as hub:
            await ghost_joins(hub.port, 60, lambda i: resuming(f"r{i}", "x"), "rst")
            await until(lambda: len(hub.rooms) >= 20, what="rooms")
            await asyncio.sleep(0.3)
            assert len(hub.rooms) == 20
            got, _ = await hello_answer(hub.port, Hello("r99", "x", 1))
            assert errors_in(got) == [ErrorCode.FULL] and "rooms already" in got[-1][2]  # type: ignore[index]
            # The teacher, from another address, opens the class's room.
            reader, writer = await asyncio.open_connection("127.0.0.1", hub.port,
                                                           local_addr=("127.0.0.2", 0))
            writer.write(UPGRADE + frame(Hello("class", "teacher", 3).serialize()))
            await until(lambda: "class" in hub.rooms, what="the teacher's room")
            writer.close()
    run(main())


def test_metrics_keep_a_bounded_label_set_whatever_peers_send() -> None:
    async def main() -> None:
        async with running_hub() as hub:
            for n in range(60):
                reader, writer = await asyncio.open_connection("127.0.0.1", hub.port)
                writer.write(UPGRADE + frame(Hello("m", "x", 1).serialize()))
                # A binary frame whose declared length (over the limit) the peer chose.
                writer.write(bytes((0x82, 0x80 | 127)) + (3000 + n).to_bytes(8, "big")
                             + b"mask")
                await asyncio.sleep(0.01)
                writer.close()
            await asyncio.sleep(0.3)
            url = f"http://127.0.0.1:{hub.port}/metrics"
            text = (await asyncio.to_thread(lambda: urllib.request.urlopen(url).read())).decode()
            series = [ln for ln in text.splitlines() if ln.startswith("emolink_hub_closes")]
            assert series and len(series) < 40, series
            assert not re.search(r'reason="[^"]*\d', "\n".join(series)), series
    run(main())
