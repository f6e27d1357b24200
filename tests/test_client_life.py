"""The client life on real sockets: stalls seen and cut through a proxy that stops forwarding,
failures surfaced, the recorder's backoff, and the resume secret carried across reconnections."""

from __future__ import annotations

import asyncio
import logging
import math
import time

import msgpack
import pytest
from websockets.asyncio.server import ServerConnection, serve

from emolink.hub import Hub, HubConfig
from emolink.protocol import (
    ErrorCode,
    ErrorMsg,
    Frame,
    Hello,
    HelloOptions,
    Welcome,
    WelcomeOptions,
    parse_client,
)
from emolink.receiver import Receiver
from emolink.reconnect import ClientFailedError, ClientState, Timing
from emolink.record.recorder import Recorder
from emolink.sender import Sender

from .helpers import MODEL, run, running_hub, until
from .redis_server import free_port


class PausableProxy:
    """A TCP proxy on 127.0.0.1 port 0 that can stop forwarding in both directions while keeping
    every connection open: a stalled link (a train in a tunnel), not a closed one."""

    def __init__(self, upstream_port: int) -> None:
        self.upstream_port = upstream_port
        self.flowing = asyncio.Event()
        self.flowing.set()
        self.accepted = 0
        self.server: asyncio.Server | None = None
        self._tasks: set[asyncio.Task[None]] = set()

    @property
    def url(self) -> str:
        assert self.server is not None
        return f"ws://127.0.0.1:{self.server.sockets[0].getsockname()[1]}"

    async def __aenter__(self) -> PausableProxy:
        self.server = await asyncio.start_server(self._accept, "127.0.0.1", 0)
        return self

    async def __aexit__(self, *exc: object) -> None:
        assert self.server is not None
        self.server.close()
        for task in list(self._tasks):
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)

    def pause(self) -> None:
        self.flowing.clear()

    def resume(self) -> None:
        self.flowing.set()

    async def _accept(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.accepted += 1
        up_reader, up_writer = await asyncio.open_connection("127.0.0.1", self.upstream_port)
        for src, dst in ((reader, up_writer), (up_reader, writer)):
            task = asyncio.create_task(self._pump(src, dst))
            self._tasks.add(task)
            task.add_done_callback(self._tasks.discard)

    async def _pump(self, src: asyncio.StreamReader, dst: asyncio.StreamWriter) -> None:
        try:
            while True:
                await self.flowing.wait()
                data = await src.read(65536)
                if not data:
                    break
                await self.flowing.wait()       # bytes read before a pause wait for the resume
                dst.write(data)
                await dst.drain()
        except (ConnectionError, OSError):
            pass
        finally:
            dst.close()


async def watch_states(client: Sender | Receiver, seen: list[ClientState],
                       stop: asyncio.Event) -> None:
    while not stop.is_set():
        if not seen or seen[-1] is not client.state:
            seen.append(client.state)
        await asyncio.sleep(0.02)


async def keep_moving(sender: Sender) -> None:
    """Move at 10 Hz, so the room's viewers hear a frame every tick or two."""
    for i in range(10_000):
        sender.set_point(math.sin(i / 5), math.cos(i / 7))
        await asyncio.sleep(0.1)


def test_a_stalled_link_is_seen_within_stall_after_and_cut_at_reconnect_after() -> None:
    async def main() -> None:
        async with running_hub() as hub, PausableProxy(hub.port) as proxy:
            async with Sender(hub.url, "r", "mover") as mover, \
                    Receiver(proxy.url, "r") as r, Sender(proxy.url, "r", "rider") as s:
                await mover.wait_connected()
                await r.wait_connected()
                await s.wait_connected()
                moving = asyncio.create_task(keep_moving(mover))
                t = r.core.timing
                await asyncio.sleep(0.5)
                proxy.pause()
                t0 = time.monotonic()
                await until(lambda: r.stalled, t.stall_after + 1.0, "stalled")
                noticed = time.monotonic() - t0
                silent = time.monotonic() - r.core.last_heard
                assert noticed <= t.stall_after + 0.5
                assert t.stall_after <= silent <= t.stall_after + 0.5
                assert "link stalled" in (r.reason or "") and r.connected.is_set()
                await until(lambda: s.stalled or s.core.stall_cuts == 1, 1.0, "sender stalled")
                await until(lambda: r.core.stall_cuts == 1, t.reconnect_after, "dropped")
                cut = time.monotonic() - t0
                assert t.reconnect_after - 0.3 <= cut <= t.reconnect_after + 0.6
                await asyncio.sleep(t0 + 7.0 - time.monotonic())   # the link is still down
                assert not r.connected.is_set() and not s.connected.is_set()
                proxy.resume()
                t1 = time.monotonic()
                await until(lambda: r.state is ClientState.JOINED
                            and s.state is ClientState.JOINED, 5.0, "back once it flows")
                back = time.monotonic() - t1
                assert back <= 2.0, back
                assert r.core.stall_cuts == 1 and s.core.stall_cuts == 1
                assert mover.reconnects == 0       # the direct link never noticed anything
                moving.cancel()
                print(f"noticed {noticed:.2f} s, cut {cut:.2f} s, back {back:.2f} s after")
    run(main())


def test_a_short_stall_recovers_on_the_same_socket() -> None:
    async def main() -> None:
        async with running_hub() as hub, PausableProxy(hub.port) as proxy:
            async with Sender(hub.url, "r", "mover") as mover, Receiver(proxy.url, "r") as r:
                await mover.wait_connected()
                await r.wait_connected()
                seen: list[ClientState] = []
                stop = asyncio.Event()
                watcher = asyncio.create_task(watch_states(r, seen, stop))
                proxy.pause()
                await until(lambda: r.stalled, 4.0, "stalled")
                mover.set_point(0.5, 0.5)          # moves while the viewer is cut off
                await asyncio.sleep(0.5)
                proxy.resume()
                await until(lambda: r.state is ClientState.JOINED, 2.0, "live again")
                await until(lambda: r.table.point_of(mover.participant_id) is not None
                            and r.table.point_of(mover.participant_id) == bytes([190, 190]),
                            2.0, "the fresh point")
                stop.set()
                await watcher
                seen.append(r.state)
                assert [k for i, k in enumerate(seen) if i == 0 or seen[i - 1] is not k] == [
                    ClientState.JOINED, ClientState.STALLED, ClientState.JOINED]
                assert r.reconnects == 0 and proxy.accepted == 1
    run(main())


def test_a_quiet_room_does_not_stall() -> None:
    """Nobody moves for longer than reconnect_after: nobody stalls or reconnects."""
    async def main() -> None:
        async with running_hub() as hub:
            async with Sender(hub.url, "r", "still") as s, Receiver(hub.url, "r") as r:
                await s.wait_connected()
                await r.wait_connected()
                s.set_point(0.1, 0.1)
                states: list[ClientState] = []
                stop = asyncio.Event()
                watchers = [asyncio.create_task(watch_states(c, states, stop)) for c in (s, r)]
                await asyncio.sleep(r.core.timing.reconnect_after + 1.5)
                stop.set()
                await asyncio.gather(*watchers)
                assert set(states) == {ClientState.JOINED}
                assert (s.reconnects, r.reconnects, s.core.stalls, r.core.stalls) == (0, 0, 0, 0)
    run(main())


def test_the_hubs_heartbeat_keeps_quiet_clients_hearing() -> None:
    """Needs the hub's heartbeat (protocol.md: something at least once a second): a quiet room's
    clients hear the hub often enough that they never need to ping it."""
    async def main() -> None:
        async with running_hub() as hub:
            async with Sender(hub.url, "r", "still") as s, Receiver(hub.url, "r") as r:
                await s.wait_connected()
                await r.wait_connected()
                s.set_point(0.1, 0.1)
                await asyncio.sleep(4.0)
                assert (s.core.probes, r.core.probes) == (0, 0)
                assert time.monotonic() - s.core.last_heard < 1.5
                assert time.monotonic() - r.core.last_heard < 1.5
    run(main())


def test_an_unexpected_exception_is_logged_and_surfaced(caplog: pytest.LogCaptureFixture) -> None:
    def broken(frame: Frame, now: float) -> None:
        raise KeyError("a bug in a callback")

    async def main() -> None:
        async with running_hub() as hub:
            r = Receiver(hub.url, "r", on_frame=broken)
            r.start()
            with pytest.raises(ClientFailedError, match="KeyError") as info:
                await r.wait_connected()
            assert isinstance(info.value.__cause__, KeyError)
            assert r.state is ClientState.FAILED and "a bug in a callback" in (r.reason or "")
            assert not r.connected.is_set()
            await until(lambda: not hub.rooms, 3.0, "its connection closed")
            with pytest.raises(ClientFailedError):
                await r.close()
        failures = [rec for rec in caplog.records if rec.levelno == logging.ERROR]
        assert len(failures) == 1 and failures[0].exc_info is not None
        assert failures[0].exc_info[0] is KeyError

    with caplog.at_level(logging.INFO, "emolink"):
        run(main())


def test_a_recorder_that_cannot_write_fails_loudly(caplog: pytest.LogCaptureFixture) -> None:
    async def main() -> None:
        async with running_hub() as hub:
            rec = Recorder(hub.url, "r", "/dev/full", flush_s=0.2)   # every write: ENOSPC
            rec.start()
            async with Sender(hub.url, "r", "a") as s:
                await s.wait_connected()
                s.set_point(0.3, 0.3)
                await until(lambda: rec.state is ClientState.FAILED, 5.0, "the recorder failed")
            assert "No space left" in (rec.reason or "") and not rec.connected.is_set()
            with pytest.raises(ClientFailedError) as info:
                await rec.close()
            assert isinstance(info.value.__cause__, OSError)
        assert any(r.exc_info for r in caplog.records if r.levelno == logging.ERROR)

    with caplog.at_level(logging.INFO, "emolink"):
        run(main())


def test_the_recorder_starts_its_backoff_over_after_a_welcome(tmp_path) -> None:  # type: ignore[no-untyped-def]
    port = free_port()

    async def main() -> None:
        rec = Recorder(f"ws://127.0.0.1:{port}", "r", tmp_path / "a.mcap")
        rec.start()
        await asyncio.sleep(3.0)           # no hub yet: the delays grow past 1 s
        assert rec.reconnects >= 3
        hub = Hub(HubConfig(host="127.0.0.1", port=port))
        async with hub.running():
            await rec.wait_connected(10)
        await until(lambda: not rec.connected.is_set(), 5.0, "the hub gone")
        before = rec.reconnects
        await asyncio.sleep(1.0)           # the first delays again: <= 0.25 s, <= 0.5 s
        assert rec.reconnects - before >= 2
        await rec.close()
    run(main())


class ScriptedHub:
    """A websocket peer that answers HELLO with a WELCOME carrying a resume secret, records
    every HELLO, cuts the first connection, then says nothing more: for the client side of
    resume before any hub grants it, and for a hub that never speaks after WELCOME."""

    def __init__(self) -> None:
        self.hellos: list[Hello] = []
        self.secrets = [bytes([n]) * 16 for n in range(1, 10)]

    async def handler(self, ws: ServerConnection) -> None:
        hello = parse_client(await ws.recv())      # type: ignore[arg-type]
        assert isinstance(hello, Hello)
        n = len(self.hellos)
        self.hellos.append(hello)
        options = WelcomeOptions(self.secrets[n], 30.0) if hello.options else None
        await ws.send(Welcome(7, 5, MODEL.id, 2, 20.0, 12.0, options=options).serialize())
        if n == 0:
            await asyncio.sleep(0.3)
            await ws.close(1011)
        else:
            await ws.wait_closed()


def test_the_sender_presents_its_latest_resume_secret_and_never_logs_it(
        caplog: pytest.LogCaptureFixture) -> None:
    script = ScriptedHub()

    async def main() -> None:
        async with serve(script.handler, "127.0.0.1", 0) as server:
            port = server.sockets[0].getsockname()[1]
            timing = Timing(probe_after=0.5, stall_after=2.0, reconnect_after=3.0)
            async with Sender(f"ws://127.0.0.1:{port}", "r", "Aiko", timing=timing) as s:
                await until(lambda: len(script.hellos) == 2 and s.connected.is_set(), 5.0,
                            "the second join")
                assert s.resumes == 1 and s.participant_id == 5 and s.resume_grace == 30.0
                # The peer now says nothing at all: pings keep the silent link alive.
                await asyncio.sleep(timing.reconnect_after + 1.0)
                assert s.state is ClientState.JOINED and s.core.probes >= 2
                assert len(script.hellos) == 2
        first, second = script.hellos
        assert first.options == HelloOptions(resume=None)          # asks for a secret
        assert second.options == HelloOptions(resume=script.secrets[0])
        # What the client side logs (the scripted peer's own server logger is not ours).
        logged = "\n".join(r.getMessage() + repr(r.args) for r in caplog.records
                           if not r.name.startswith("websockets.server"))
        assert "BINARY" not in logged        # no frame dumps, whatever the level
        for secret in script.secrets[:2]:
            spaced = " ".join(f"{b:02x}" for b in secret[:8])
            assert secret.hex() not in logged and repr(secret) not in logged
            assert spaced not in logged
            assert secret.hex() not in repr(second) and repr(secret) not in repr(second)

    with caplog.at_level(logging.DEBUG):
        run(main())


def test_a_hub_that_refuses_hello_options_gets_the_short_hello() -> None:
    hellos: list[bytes] = []

    async def old_hub(ws: ServerConnection) -> None:
        data = await ws.recv()
        assert isinstance(data, bytes)
        hellos.append(data)
        if msgpack.unpackb(data)[7:]:          # what a hub before options answered
            await ws.send(ErrorMsg(ErrorCode.MALFORMED, "HELLO must be an array of 7 "
                                   "elements").serialize())
            await ws.close(1002)
            return
        await ws.send(Welcome(7, 5, MODEL.id, 2, 20.0, 12.0).serialize())
        await ws.wait_closed()

    async def main() -> None:
        async with serve(old_hub, "127.0.0.1", 0) as server:
            port = server.sockets[0].getsockname()[1]
            async with Sender(f"ws://127.0.0.1:{port}", "r", "Aiko") as s:
                await s.wait_connected(5.0)
                assert s.participant_id == 5 and s.reconnects == 1
        assert [len(msgpack.unpackb(h)) for h in hellos] == [8, 7]
    run(main())


def test_a_sender_keeps_its_id_across_a_stall() -> None:
    """Needs the hub's resume (issue: "the same face after an outage"): a sender cut off for
    longer than reconnect_after comes back under its old id, and viewers never see it leave."""
    async def main() -> None:
        async with running_hub() as hub, PausableProxy(hub.port) as proxy:
            left: list[int] = []
            r = Receiver(hub.url, "r", on_frame=lambda f, now: left.extend(f.leaves))
            async with r, Sender(proxy.url, "r", "rider") as s:
                await s.wait_connected()
                await r.wait_connected()
                pid = s.participant_id
                proxy.pause()
                await until(lambda: s.core.stall_cuts == 1, 7.0, "the sender cut")
                await asyncio.sleep(1.0)
                proxy.resume()
                await until(lambda: s.state is ClientState.JOINED, 5.0, "the sender back")
                assert s.participant_id == pid and s.resumes == 1
                await asyncio.sleep(0.5)
                assert pid not in left
    run(main())



def test_a_seat_taken_with_our_secret_stops_the_client_instead_of_fighting() -> None:
    """Two clients with one secret (a duplicated browser tab; here a copied secret): the newer
    takes the seat, the hub closes the older "resumed on a newer connection", and the older
    stops (REFUSED) instead of coming back with its spent secret as a second participant."""
    async def main() -> None:
        async with running_hub() as hub, Receiver(hub.url, "r") as rx:
            await rx.wait_connected()
            async with Sender(hub.url, "r", "Aiko") as first:
                await first.wait_connected()
                pid = first.participant_id
                await until(lambda: rx.table.names == ["Aiko"], what="Aiko joins")
                second = Sender(hub.url, "r", "Aiko")
                second.core.secret = first.core.secret
                async with second:
                    await second.wait_connected()
                    assert second.participant_id == pid and second.resumes == 1
                    await until(lambda: first.state is ClientState.REFUSED, 5.0,
                                "the first stops")
                    assert "took this participant's seat" in (first.reason or "")
                    await asyncio.sleep(1.5)           # it came back within 0.25 s before
                    assert first.state is ClientState.REFUSED and first.reconnects == 0
                    assert rx.table.names == ["Aiko"] and int(rx.table.ids[0]) == pid
    run(main())
