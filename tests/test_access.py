"""Private rooms, origins, TLS and limits, against a real hub."""

from __future__ import annotations

import asyncio
import shutil
import ssl
import subprocess
import time
from pathlib import Path

import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed, InvalidStatus

from emolink.errors import AuthError
from emolink.hub.auth import ROLE_HOST, admit, mint_token, verify_token
from emolink.protocol import (
    ROLE_SEND,
    ROLE_VIEW,
    CloseCode,
    ErrorCode,
    ErrorMsg,
    Frame,
    Hello,
    Kick,
    Point,
    Welcome,
    parse_hub,
    quantise,
)
from emolink.receiver import Receiver
from emolink.sender import Sender

from .helpers import run, running_hub, until

SECRET = "s3cret-for-tests-only-0123456789abcdef"




def test_tokens_round_trip_and_refuse_forgery_expiry_room_and_role() -> None:
    tok = mint_token(SECRET, "class", "Aiko", "sender", ttl=60)
    claims = verify_token(SECRET, tok)
    assert (claims.room, claims.name, claims.roles) == ("class", "Aiko", ROLE_SEND)
    admit(claims, "class", ROLE_SEND)
    with pytest.raises(AuthError, match="another room"):
        admit(claims, "other", ROLE_SEND)
    with pytest.raises(AuthError, match="role"):
        admit(claims, "class", ROLE_VIEW)
    host = verify_token(SECRET, mint_token(SECRET, "class", "T", "host"))
    assert host.roles & ROLE_HOST and host.roles & ROLE_VIEW
    forged = mint_token("another-secret-of-the-same-length-000", "class", "Aiko", "host")
    for bad, why in ((forged, "invalid"), (tok[:-3] + "abc", "invalid"), ("junk", "invalid"),
                     (None, "needs a token"),
                     (mint_token(SECRET, "class", "A", "sender", ttl=-10), "expired")):
        with pytest.raises(AuthError, match=why) as info:
            verify_token(SECRET, bad)
        assert info.value.code == ErrorCode.AUTH
    with pytest.raises(AuthError):
        mint_token(SECRET, "class", "A", "admin")
    with pytest.raises(AuthError, match="at least 32"):
        mint_token("short", "class", "A", "sender")


async def first_messages(url: str, hello: Hello, n: int = 3) -> list[object]:
    """Everything the hub sends a connection saying ``hello``, until it closes (or n messages)."""
    out: list[object] = []
    async with connect(url, compression=None) as ws:
        await ws.send(hello.serialize())
        try:
            while len(out) < n:
                out.append(parse_hub(await asyncio.wait_for(ws.recv(), 3)))
        except (ConnectionClosed, TimeoutError):
            pass
        out.append(("closed", ws.close_code))
    return out


def test_private_hub_refuses_before_any_state_and_takes_identity_from_the_token() -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub, \
                Sender(hub.url, "class", "someone", token=mint_token(
                    SECRET, "class", "Aiko", "sender")) as aiko:
            await aiko.wait_connected()
            aiko.set_point(1, 1)
            refused = [
                Hello("class", "x", ROLE_VIEW),                                    # no token
                Hello("class", "x", ROLE_VIEW, token="not.a.token"),               # forged
                Hello("class", "x", ROLE_VIEW, token=mint_token(
                    SECRET, "class", "x", "viewer", ttl=-5)),                       # expired
                Hello("class", "x", ROLE_VIEW, token=mint_token(
                    SECRET, "other", "x", "viewer")),                               # wrong room
                Hello("class", "x", ROLE_SEND, token=mint_token(
                    SECRET, "class", "x", "viewer")),                               # wrong role
            ]
            for hello in refused:
                msgs = await first_messages(hub.url, hello)
                # Exactly one ERROR, then the close: no WELCOME, no FRAME, nothing of the room.
                assert isinstance(msgs[0], ErrorMsg) and msgs[0].code == ErrorCode.AUTH, msgs
                assert msgs[1] == ("closed", CloseCode.POLICY)
                assert not any(isinstance(m, (Welcome, Frame)) for m in msgs)
            # A bad token in the URL is refused at the handshake, with 401.
            with pytest.raises(InvalidStatus) as info:
                await connect(hub.url + "/?token=forged", compression=None)
            assert info.value.response.status_code == 401
            # A good one: the viewer sees the token's name, not what the HELLO said.
            async with Receiver(hub.url, "class", token=mint_token(
                    SECRET, "class", "teacher", "viewer")) as r:
                await until(lambda: r.table.names == ["Aiko"] and
                            r.table.point_of(aiko.participant_id) == quantise([1, 1]))
    run(main())


def test_host_removes_a_participant_and_others_may_not() -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub:
            pupil = Sender(hub.url, "c", "p", token=mint_token(SECRET, "c", "pupil", "sender"))
            async with pupil, Receiver(hub.url, "c", token=mint_token(SECRET, "c", "v",
                                                                      "viewer")) as view:
                await pupil.wait_connected()
                pid = pupil.participant_id
                await until(lambda: "pupil" in view.table.names)
                url = hub.url
                async with connect(url, compression=None) as other:      # a mere sender
                    await other.send(Hello("c", "x", ROLE_SEND, token=mint_token(
                        SECRET, "c", "other", "sender")).serialize())
                    await other.recv()
                    await other.send(Kick(pid).serialize())
                    msgs = [parse_hub(await other.recv()) for _ in range(2)]
                    assert any(isinstance(m, ErrorMsg) and m.code == ErrorCode.AUTH
                               for m in msgs)
                assert "pupil" in view.table.names
                async with connect(url, compression=None) as host:
                    await host.send(Hello("c", "x", ROLE_VIEW, token=mint_token(
                        SECRET, "c", "teacher", "host")).serialize())
                    await host.recv()
                    await host.send(Kick(pid).serialize())
                    await until(lambda: "pupil" not in view.table.names, what="kicked")
    run(main())


def test_bad_origin_is_refused_with_403() -> None:
    async def main() -> None:
        async with running_hub(origins=["https://class.example"]) as hub:
            with pytest.raises(InvalidStatus) as info:
                await connect(hub.url, origin="https://evil.example", compression=None)
            assert info.value.response.status_code == 403
            ws = await connect(hub.url, origin="https://class.example", compression=None)
            await ws.close()
            ws = await connect(hub.url, compression=None)       # a native client: no Origin
            await ws.close()
        async with running_hub(origins=["https://class.example"], require_origin=True) as hub:
            with pytest.raises(InvalidStatus) as info:
                await connect(hub.url, compression=None)
            assert info.value.response.status_code == 403
    run(main())


def test_connection_cap_answers_503() -> None:
    async def main() -> None:
        async with running_hub(max_connections=3) as hub:
            held = [await connect(hub.url, compression=None) for _ in range(3)]
            with pytest.raises(InvalidStatus) as info:
                await connect(hub.url, compression=None)
            assert info.value.response.status_code == 503
            await held[0].close()
            await asyncio.sleep(0.2)
            again = await connect(hub.url, compression=None)   # room again after one leaves
            for ws in [*held[1:], again]:
                await ws.close()
    run(main())


def test_point_flood_is_coalesced_then_closed() -> None:
    async def main() -> None:
        async with running_hub(point_rate=20.0, point_burst=10.0, abuse_limit=50) as hub, \
                Receiver(hub.url, "r") as view:
            await view.wait_connected()
            async with connect(hub.url, compression=None) as ws:
                await ws.send(Hello("r", "flood", ROLE_SEND).serialize())
                welcome = parse_hub(await ws.recv())
                assert isinstance(welcome, Welcome)
                t0 = time.monotonic()
                try:
                    for i in range(2000):
                        await ws.send(Point.of(i % 200 / 100 - 1, 0).serialize())
                except ConnectionClosed:
                    pass
                with pytest.raises(ConnectionClosed):
                    while True:
                        await asyncio.wait_for(ws.recv(), 5)
                assert ws.close_code == CloseCode.POLICY and time.monotonic() - t0 < 5
            await until(lambda: len(view.table) == 0, what="flooder gone")
    run(main())


def test_vanished_peer_is_removed_by_keepalive() -> None:
    async def main() -> None:
        async with running_hub(ping_interval=0.3, ping_timeout=0.3) as hub, \
                Receiver(hub.url, "r") as view:
            reader, writer = await asyncio.open_connection("127.0.0.1", hub.port)
            writer.write(b"GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: "
                         b"Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                         b"Sec-WebSocket-Version: 13\r\n\r\n")
            await reader.readuntil(b"\r\n\r\n")
            hello = Hello("r", "ghost", ROLE_SEND).serialize()
            writer.write(bytes([0x82, 0x80 | len(hello)]) + b"\0\0\0\0" + hello)
            await until(lambda: "ghost" in view.table.names)
            # It never answers a ping and never closes: the hub must drop it by itself.
            took = await until(lambda: "ghost" not in view.table.names, timeout=10,
                               what="the ghost removed")
            assert took < 5
            writer.close()
    run(main())


@pytest.fixture(scope="module")
def certificate(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    assert shutil.which("openssl"), "openssl makes the test certificate"
    d = tmp_path_factory.mktemp("tls")
    cert, key = d / "cert.pem", d / "key.pem"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1",
                    "-subj", "/CN=127.0.0.1", "-addext", "subjectAltName=IP:127.0.0.1",
                    "-keyout", str(key), "-out", str(cert)], check=True, capture_output=True,
                   timeout=60)
    return cert, key


def test_tls_hub_serves_wss(certificate: tuple[Path, Path]) -> None:
    cert, key = certificate

    async def main() -> None:
        async with running_hub(certfile=str(cert), keyfile=str(key)) as hub:
            assert hub.url.startswith("wss://")
            trust = ssl.create_default_context(cafile=str(cert))
            async with Sender(hub.url, "r", "a", ssl=trust) as s, \
                    Receiver(hub.url, "r", ssl=trust) as r:
                await asyncio.gather(s.wait_connected(), r.wait_connected())
                s.set_point(-1, 1)
                await until(lambda: r.table.point_of(s.participant_id) == quantise([-1, 1]))
            # Without trusting the certificate, the client refuses the hub.
            with pytest.raises(ssl.SSLCertVerificationError):
                await connect(hub.url, compression=None)
    run(main())


def test_failed_tls_handshakes_leave_no_connection_behind(certificate: tuple[Path, Path]) -> None:
    """A plain-HTTP client (a port scanner) at a TLS hub: asyncio makes the protocol before the
    handshake and, when it fails, neither makes nor loses the connection, so every attempt left
    a connection in the hub's table (and in its sweep) for ever."""
    cert, key = certificate

    async def main() -> None:
        async with running_hub(certfile=str(cert), keyfile=str(key)) as hub:
            for _ in range(20):
                reader, writer = await asyncio.open_connection("127.0.0.1", hub.port)
                writer.write(b"GET / HTTP/1.1\r\nHost: x\r\n\r\n")
                await asyncio.wait_for(reader.read(), 5.0)      # the hub ends it
                writer.close()
            await until(lambda: not hub.connections, what="no connection held")
            trust = ssl.create_default_context(cafile=str(cert))
            async with Receiver(hub.url, "r", ssl=trust) as r:   # still serving
                await r.wait_connected()
                assert len(hub.connections) == 1
    run(main())


def test_a_second_connection_with_the_same_token_replaces_the_first() -> None:
    async def main() -> None:
        tok = mint_token(SECRET, "c", "Aiko", "sender")
        async with running_hub(secret=SECRET) as hub, Receiver(
                hub.url, "c", token=mint_token(SECRET, "c", "v", "viewer")) as view:
            async with Sender(hub.url, "c", "a", token=tok) as a:
                await a.wait_connected()
                a.set_point(1, 1)
                await until(lambda: view.table.snapshot() == {a.participant_id: quantise([1, 1])})
                async with Sender(hub.url, "c", "b", token=tok) as b:
                    await b.wait_connected()
                    b.set_point(-1, -1)
                    # a is told why and stops: retrying would only replace b in turn.
                    await until(lambda: a.refused, what="the first connection refused")
                    assert a.reason is not None and "replaced" in a.reason
                    await until(lambda: view.table.snapshot() == {
                        b.participant_id: quantise([-1, -1])}, what="only b in the room")
                    assert len(hub.rooms["c"].participants) == 1 and len(hub.by_token) == 2
                    # Whatever a connection sends, only its own entry moves: a POINT carries no
                    # id to spoof.
                    other = mint_token(SECRET, "c", "Ben", "sender")
                    async with connect(hub.url, compression=None) as raw:
                        await raw.send(Hello("c", "x", ROLE_SEND, token=other).serialize())
                        await raw.recv()
                        await raw.send(bytes([0xC4, 0x04]) + b.participant_id.to_bytes(2, "big")
                                       + b"\x00\x00")             # an "id" smuggled in a point
                        err = parse_hub(await raw.recv())
                        while not isinstance(err, ErrorMsg):
                            err = parse_hub(await raw.recv())
                        assert err.code == ErrorCode.BAD_FIELD
                    await asyncio.sleep(0.2)
                    assert view.table.point_of(b.participant_id) == quantise([-1, -1])
    run(main())


def test_token_times_are_read_on_the_clock_the_hub_gives() -> None:
    tok = mint_token(SECRET, "class", "Aiko", "sender", ttl=60, now=1000.0)
    assert verify_token(SECRET, tok, now=1059.0).expires == 1060.0
    for now in (1060.0, 5000.0):                     # expired at exp itself, as PyJWT has it
        with pytest.raises(AuthError, match="expired"):
            verify_token(SECRET, tok, now=now)
    from emolink.hub.config import HubConfig, HubStats
    from emolink.hub.directory import HubDirectory
    from emolink.hub.events import Expired, Received, StartTimer
    from emolink.hub.limits import SessionLimits
    from emolink.hub.session import Session
    from emolink.model import EmotionModel
    from emolink.protocol import Hello

    d = HubDirectory(HubConfig(secret=SECRET), EmotionModel.builtin(), 7, HubStats(),
                     wall=lambda: 1030.0)
    out = Session(1, d, SessionLimits()).receive(
        Received(Hello("class", "x", 1, token=tok).serialize()), 0.0)
    assert StartTimer(Expired(), 30.0) in out          # 1060 - 1030, on the directory's clock
