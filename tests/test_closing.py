"""A close always says why, over real sockets: the lingering close, RFC 6455's 1007, the hub's
own configuration errors, and the hub's use of websockets (public API only)."""

from __future__ import annotations

import ast
import asyncio
import subprocess
import sys
from pathlib import Path

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from benchmarks.hostile import UPGRADE, errors_in, frame, hub_messages, read_all
from benchmarks.rawclient import point_frame
from emolink.protocol import CloseCode, ErrorCode, Hello, quantise

from .helpers import run, running_hub, until

TRIALS = 50
FLOOD = 400                      # points sent without reading: over the 30 + 200 the hub allows


def websockets_flood(url: str, i: int) -> tuple[list[int], int | None]:
    """websockets' own (sync) client: HELLO and FLOOD points without reading anything, then
    read: the ERROR codes and the close code it got."""
    errors: list[int] = []
    with connect(url, compression=None, max_queue=None) as ws:
        ws.send(Hello("flood", f"f{i}", 1).serialize())
        point = b"\xc4\x02" + quantise([0.5, 0.5])
        try:
            for _ in range(FLOOD):
                ws.send(point)
        except ConnectionClosed:
            pass
        try:
            while True:
                msg = ws.recv(timeout=5)
                if isinstance(msg, bytes) and msg[:2] == b"\x93\x14":
                    errors.append(msg[2])
        except ConnectionClosed as exc:
            return errors, exc.rcvd.code if exc.rcvd is not None else None
        except TimeoutError:
            return errors, None


def test_a_flooding_websockets_client_always_learns_why_it_was_closed() -> None:
    async def main() -> None:
        async with running_hub() as hub:
            results = [await asyncio.to_thread(websockets_flood, hub.url, i)
                       for i in range(TRIALS)]
        got = [r for r in results if r == ([ErrorCode.RATE], CloseCode.POLICY)]
        assert len(got) == TRIALS, results[:5]
    run(main(), 120)


async def raw_flood(port: int, i: int) -> tuple[list[object], int | None]:
    """A raw client that keeps writing points while it reads, until the hub's close and FIN."""
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    writer.write(UPGRADE + frame(Hello("raw", f"r{i}", 1).serialize()))
    chunk = frame(b"\xc4\x02" + quantise([0.1, 0.2])) * 100
    reading = asyncio.ensure_future(read_all(reader, 5.0))
    while not reading.done():
        try:
            writer.write(chunk)
            await writer.drain()
        except (ConnectionError, RuntimeError):
            break
        await asyncio.sleep(0)
    data = await reading
    writer.close()
    return hub_messages(data)


def test_a_raw_client_that_keeps_writing_always_gets_the_error_and_the_close() -> None:
    async def main() -> None:
        async with running_hub() as hub:
            for i in range(TRIALS):
                messages, close = await raw_flood(hub.port, i)
                assert errors_in(messages) == [ErrorCode.RATE], (i, messages[-3:])
                assert close == CloseCode.POLICY, (i, close)
    run(main(), 120)


def test_invalid_utf8_in_a_text_frame_fails_the_connection_with_1007() -> None:
    async def main() -> None:
        async with running_hub() as hub:
            reader, writer = await asyncio.open_connection("127.0.0.1", hub.port)
            writer.write(UPGRADE + frame(Hello("t", "x", 1).serialize()))
            writer.write(frame(b"ok", opcode=1))                # valid UTF-8: MALFORMED only
            writer.write(frame(b"\xff\xfe not utf-8", opcode=1))
            data = await read_all(reader, 5.0)
            writer.close()
            messages, close = hub_messages(data)
            assert errors_in(messages) == [ErrorCode.MALFORMED]
            assert close == 1007
            await asyncio.sleep(0.05)
            assert not hub.rooms
    run(main())


def test_a_tick_rate_welcome_cannot_carry_is_refused_at_start_in_one_line() -> None:
    for flag, value in (("--tick-hz", "2000"), ("--stale-after", "100000")):
        r = subprocess.run([sys.executable, "-m", "emolink", "hub", "--port", "0", flag, value],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode != 0 and not r.stdout
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "error" in lines[0] and "Traceback" not in r.stderr, r.stderr


# The documented, public websockets API the package may use: module -> names.
PUBLIC_WEBSOCKETS = {
    "websockets.server": {"ServerProtocol"},
    "websockets.http11": {"Request", "Response"},
    "websockets.datastructures": {"Headers"},
    "websockets.asyncio.server": {"serve", "Server", "ServerConnection"},
    "websockets.asyncio.client": {"connect", "ClientConnection"},
    "websockets.exceptions": {"ConnectionClosed", "InvalidHandshake", "InvalidStatus",
                              "InvalidURI"},
    "websockets.uri": {"parse_uri"},
}


def test_the_package_uses_websockets_through_its_public_api_only() -> None:
    root = Path(__file__).resolve().parents[1] / "emolink"
    imported: dict[str, str] = {}
    problems = []
    for path in root.rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("websockets"):
                for alias in node.names:
                    if alias.name not in PUBLIC_WEBSOCKETS.get(node.module or "", set()):
                        problems.append(f"{path.name}: {node.module}.{alias.name}")
                    imported[alias.asname or alias.name] = node.module or ""
            elif isinstance(node, ast.Import) and any(a.name.startswith("websockets")
                                                      for a in node.names):
                problems.append(f"{path.name}: import websockets (name what is used)")
        for node in ast.walk(tree):
            if isinstance(node, ast.ClassDef):
                for base in node.bases:
                    if isinstance(base, ast.Name) and base.id in imported:
                        problems.append(f"{path.name}: {node.name} subclasses {base.id}")
            if (isinstance(node, ast.Attribute) and node.attr.startswith("_")
                    and isinstance(node.value, ast.Name) and node.value.id in imported):
                problems.append(f"{path.name}: {node.value.id}.{node.attr}")
    assert not problems, problems


def test_a_whole_point_inside_an_open_fragmented_message_fails_the_connection() -> None:
    """RFC 6455 5.4: a new data frame while a fragmented message is open is a protocol error.
    The hub's hot path (a whole small frame in one read) must not take it for a POINT."""
    async def main() -> None:
        async with running_hub() as hub:
            reader, writer = await asyncio.open_connection("127.0.0.1", hub.port)
            writer.write(UPGRADE + frame(Hello("t", "x", 1).serialize()))
            await writer.drain()
            await until(lambda: bool(hub.rooms), what="the sender joined")
            writer.write(b"\x02\x80\x00\x00\x00\x00")        # a binary frame without fin
            await writer.drain()
            await asyncio.sleep(0.2)                           # ... read on its own
            writer.write(point_frame(bytes(quantise((0.5, 0.5)))))
            data = await read_all(reader, 5.0)
            writer.close()
            messages, close = hub_messages(data)
            assert close == 1002, (close, messages)
            await asyncio.sleep(0.05)
            assert not hub.rooms
    run(main())
