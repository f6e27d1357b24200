"""Hostile clients against a real hub: each test is a hole that once let one client hurt the hub.

Raw sockets on 127.0.0.1 speak just enough RFC 6455 to do what a well-behaved library never
would: close in the same write as HELLO, never read, pipeline before the 101, burst thousands of
frames in one segment, present validly signed tokens with names the protocol forbids.
"""

from __future__ import annotations

import asyncio
import os
import subprocess
import sys
import time
from dataclasses import replace

import pytest

from benchmarks.hostile import (
    HOSTILE_NAMES,
    UPGRADE,
    burst,
    errors_in,
    flood_pings,
    frame,
    ghost_joins,
    hello_answer,
    hub_messages,
    raw_token,
    read_all,
)
from emolink.errors import ProtocolError
from emolink.hub.auth import mint_token
from emolink.hub.config import MAX_BAD_MESSAGES, MAX_WRITE_BUFFER
from emolink.hub.room import Room
from emolink.protocol import CloseCode, ErrorCode, Hello, Point
from emolink.receiver import Receiver
from emolink.sender import Sender

from .helpers import MODEL, run, running_hub, until

SECRET = "a-test-secret-that-is-long-enough-0123456789"




# -- 1. ghost participants --


@pytest.mark.parametrize("how", ["close frame", "fin", "rst"])
def test_hello_and_close_in_one_write_leaves_no_ghost(how: str) -> None:
    async def main() -> None:
        async with running_hub(max_rooms=5) as hub:
            await ghost_joins(hub.port, 40, lambda i: Hello("ghosts", "g", 3).serialize(), how)
            await until(lambda: not hub.rooms and not hub.connections,  # type: ignore
                        what="every ghost gone")
            # The hub still has room for real participants.
            async with Sender(hub.url, "after", "a") as a:
                await a.wait_connected()
    run(main())


def test_one_sender_token_cannot_fill_a_private_room_with_ghosts() -> None:
    tok = mint_token(SECRET, "class", "Aiko", "sender")

    async def main() -> None:
        async with running_hub(secret=SECRET, max_participants=10) as hub:
            await ghost_joins(hub.port, 40, lambda i: Hello("class", "x", 1, token=tok)
                              .serialize(), "rst")
            await until(lambda: "class" not in hub.rooms, what="the room empties")
    run(main())


# -- 2. a peer that never reads --


async def flood(hub, join: bool) -> tuple[float, int]:  # type: ignore[no-untyped-def]
    """Seconds until the hub cut a pinging non-reader, and the largest write buffer it held."""
    sizes: list[int] = []
    seen = [False]

    def sample() -> None:
        now = [c.buffered() for c in hub.connections.values()]
        seen[0] = seen[0] or bool(now)
        sizes.append(max(now, default=0))

    took = await flood_pings(hub.port, join, 8.0, lambda: seen[0] and not hub.connections,
                             sample)
    return took, max(sizes, default=0)


@pytest.mark.parametrize("join", [False, True])
def test_ping_flood_from_a_non_reader_is_cut_by_the_ping_limit(join: bool) -> None:
    async def main() -> None:
        async with running_hub() as hub:
            took, largest = await flood(hub, join)
            assert took < 4.0, f"not cut in {took:.1f} s"
            assert largest < 2 * MAX_WRITE_BUFFER
            await until(lambda: not hub.rooms, what="the pinger leaves")
    run(main())


@pytest.mark.parametrize("join", [False, True])
def test_write_buffer_is_bounded_whatever_fills_it(join: bool) -> None:
    # With the ping limit lifted, only the write-buffer cap stands between pongs and memory.
    async def main() -> None:
        async with running_hub(ping_rate=1e9, ping_burst=1e9) as hub:
            took, largest = await flood(hub, join)
            assert took < 4.0, f"not cut in {took:.1f} s"
            assert largest <= MAX_WRITE_BUFFER + 4096 + 131 * 64
            await until(lambda: not hub.rooms, what="the pinger leaves")
    run(main())


# -- 3. once condemned, nothing more ---------------------------------------------------------------


def test_a_burst_of_bad_frames_in_one_read_gets_at_most_the_limit_of_errors() -> None:
    async def main() -> None:
        async with running_hub() as hub:
            msgs, close = await burst(hub.port, frame(b"\xc1") * 9000)
            errs = errors_in(msgs)
            assert len(errs) == MAX_BAD_MESSAGES + 1, len(errs)
            assert errs[:-1] == [ErrorCode.MALFORMED] * MAX_BAD_MESSAGES
            assert errs[-1] == ErrorCode.RATE and close == CloseCode.POLICY
            assert hub.stats.bad_messages <= MAX_BAD_MESSAGES + 1
    run(main())


def test_a_burst_of_points_in_one_read_gets_one_rate_error() -> None:
    async def main() -> None:
        async with running_hub() as hub:
            pts = b"".join(frame(Point.of((i % 200) / 100 - 1, 0).serialize())
                           for i in range(6500))
            msgs, close = await burst(hub.port, pts)
            assert errors_in(msgs) == [ErrorCode.RATE] and close == CloseCode.POLICY
            assert hub.stats.points_in < 500
    run(main())


# -- 4. names that break the protocol --


def test_validly_signed_tokens_with_bad_names_are_refused_and_rooms_go_on() -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub, Receiver(
                hub.url, "class", token=mint_token(SECRET, "class", "viewer", "viewer")) as view:
            await view.wait_connected()
            frames0 = view.frames
            for bad in HOSTILE_NAMES:
                msgs, close = await hello_answer(hub.port, Hello(
                    "class", "x", 1, token=raw_token(SECRET, bad)))
                assert errors_in(msgs) == [ErrorCode.AUTH], repr(bad)
                assert close == CloseCode.POLICY
            assert list(hub.rooms) == ["class"] and not hub.rooms["class"].participants
            # The ticker lives: a good sender still reaches the viewer.
            async with Sender(hub.url, "class", "s",
                              token=mint_token(SECRET, "class", "Aiko", "sender")) as s:
                await s.wait_connected()
                s.set_point(1, 1)
                await until(lambda: list(view.table.snapshot().values()) == [b"\xfe\xfe"],
                            what="a good point after the bad names")
            assert view.frames > frames0 and view.reconnects == 0
    run(main())


def test_messages_refuse_to_be_built_with_names_they_could_not_send() -> None:
    hello = Hello("r", "ok", 1)
    for bad in HOSTILE_NAMES:
        with pytest.raises(ProtocolError) as info:
            replace(hello, name=bad)
        assert info.value.code == ErrorCode.BAD_FIELD
    assert replace(hello, name="名前" * 10).name == "名前" * 10       # 60 bytes is fine


def test_token_command_refuses_names_the_hub_would_refuse() -> None:
    env = {**os.environ, "EMOLINK_SECRET": SECRET}
    for bad in ["c1\x85x", "\U0001F600" * 17]:
        r = subprocess.run([sys.executable, "-m", "emolink", "token", "--room", "r", "--name",
                            bad, "--role", "sender"], capture_output=True, text=True, env=env,
                           timeout=30)
        assert r.returncode != 0 and r.stdout == ""
        assert len(r.stderr.strip().splitlines()) == 1 and "name" in r.stderr


class BrokenRoom(Room):
    def tick(self, now, blocked, moving=None):  # type: ignore[no-untyped-def]
        raise RuntimeError("a bug in one room")


def test_a_room_whose_tick_fails_does_not_stop_the_others(caplog: pytest.LogCaptureFixture
                                                          ) -> None:
    async def main() -> None:
        async with running_hub() as hub, Receiver(hub.url, "good") as view, \
                Sender(hub.url, "good", "a") as a:
            await asyncio.gather(view.wait_connected(), a.wait_connected())
            hub.rooms["bad"] = BrokenRoom("bad", model_id=MODEL.id, model_data=MODEL.data,
                                          dims=2, epoch=1, tick_hz=20.0)
            for x in (0.5, -0.5, 1.0):
                a.set_point(x, 0)
                want = Point.of(x, 0).q
                await until(lambda: list(view.table.snapshot().values()) == [want],  # noqa: B023
                            what="points keep flowing")
            assert hub.stats.tick_errors > 2
    run(main())
    assert "a bug in one room" in caplog.text and "Traceback" in caplog.text


# -- 5. one frame parser --


def test_bytes_pipelined_before_the_101_are_parsed_as_websockets_frames() -> None:
    # A 200-byte message whose payload is twenty point frames: split so that its header and the
    # start of its payload arrive with the upgrade, the rest after. Its inside is not points.
    inner = b"".join(frame(Point.of(1, -1).serialize()) for _ in range(20))
    long = frame(inner)

    async def main() -> None:
        async with running_hub() as hub, Receiver(hub.url, "pipe") as view:
            await view.wait_connected()
            reader, writer = await asyncio.open_connection("127.0.0.1", hub.port)
            cut = 8 + 10        # its 8-byte header and the first inner frame: the rest starts
            writer.write(UPGRADE + frame(Hello("pipe", "p", 1).serialize()) + long[:cut])
            await asyncio.sleep(0.3)
            writer.write(long[cut:])            # ... on what looks like a frame boundary
            await asyncio.sleep(0.3)
            writer.write(frame(Point.of(0, 0).serialize()))
            await until(lambda: list(view.table.snapshot().values()) == [b"\x7f\x7f"],
                        what="the one real point")
            msgs, _ = hub_messages(await read_all(reader, 0.5))
            assert errors_in(msgs) == [ErrorCode.MALFORMED]
            assert hub.stats.points_in == 1
            writer.close()
    run(main())


# -- found by attacking the hub from outside, after the five holes ---------------------------


@pytest.mark.parametrize("target", [b"http://[/", b"http://a]b/?token=x", b"//[::1/healthz"])
def test_a_malformed_request_target_is_a_400_not_a_traceback(
        target: bytes, caplog: pytest.LogCaptureFixture) -> None:
    async def main() -> None:
        async with running_hub() as hub:
            for upgrade in (b"", UPGRADE[UPGRADE.index(b"\r\n"):]):
                reader, writer = await asyncio.open_connection("127.0.0.1", hub.port)
                head = upgrade or b"\r\nHost: x\r\n\r\n"
                writer.write(b"GET " + target + b" HTTP/1.1" + head)
                answer = await asyncio.wait_for(reader.read(4096), 5)
                writer.close()
                status = answer.split(b"\r\n", 1)[0]
                assert b" 400 " in status or b" 404 " in status, answer[:200]
    run(main())
    assert "Traceback" not in caplog.text and "process_request failed" not in caplog.text


@pytest.mark.parametrize("env", [{"EMOLINK_SECRET": ""}, {"EMOLINK_SECRET": "none"},
                                 {"EMOLINK_METRICS_TOKEN": " "}, {"EMOLINK_TICK_HZ": "inf"},
                                 {"EMOLINK_JOIN_DEADLINE": "1e308"},
                                 {"EMOLINK_DRAIN_SECONDS": "nan"}])
def test_an_empty_secret_or_a_non_finite_number_stops_the_hub_at_start(env: dict[str, str]
                                                                        ) -> None:
    # An unset deploy variable must not turn a private hub open, nor inf spin the ticker.
    r = subprocess.run([sys.executable, "-m", "emolink", "hub", "--port", "0"],
                       capture_output=True, text=True, timeout=30,
                       env={**os.environ, **env})
    assert r.returncode == 2, r.stderr[-500:]
    assert len(r.stderr.strip().splitlines()) == 1 and next(iter(env)) in r.stderr


def test_a_condemned_connection_is_closed_as_soon_as_its_last_words_are_out() -> None:
    # The hub reads nothing more from a condemned peer, so it cannot wait for its close frame:
    # holding the socket for the close timeout only let a flooder keep the hub reading.
    async def main() -> None:
        async with running_hub() as hub:
            reader, writer = await asyncio.open_connection("127.0.0.1", hub.port)
            writer.write(UPGRADE + frame(Hello("c", "x", 1).serialize()))
            await asyncio.sleep(0.2)
            t0 = time.monotonic()
            writer.write(frame(b"\xc1") * (MAX_BAD_MESSAGES + 1))   # never answers the close
            data = await read_all(reader, 5.0)
            took = time.monotonic() - t0
            writer.close()
            _, close = hub_messages(data)
            assert close == CloseCode.POLICY and took < 1.0, took
            await until(lambda: not hub.connections, 1.0,  # type: ignore[union-attr]
                        "the socket released")
    run(main())
