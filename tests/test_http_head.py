"""The HTTP request head's limits and rules (RFC 9112 sections 2-5), however the head arrives.

A real hub on 127.0.0.1 port 0 is sent each case in one write and split at several points (one
byte at a time too): the answer is the same every way, the connection is closed after it and
the peer reads all of it (no reset).
"""

from __future__ import annotations

import asyncio
import socket

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from websockets.http11 import Request
from websockets.server import ServerProtocol

from benchmarks.hostile import UPGRADE
from emolink.hub import httphead as hh

from .helpers import run, running_hub

HEAD_LIMIT = 8192                   # protocol.md, *HTTP on the hub's port*
HOST = b"Host: x\r\n"


def get(target: bytes = b"/", headers: bytes = HOST, line_end: bytes = b" HTTP/1.1\r\n") -> bytes:
    return b"GET " + target + line_end + headers + b"\r\n"


def padded(total: int) -> bytes:
    """A GET / whose head is exactly ``total`` bytes, made long by one header."""
    bare = get(headers=HOST + b"X-Pad: \r\n")
    return get(headers=HOST + b"X-Pad: " + b"p" * (total - len(bare)) + b"\r\n")


def fields(n: int) -> bytes:
    return b"".join(b"X-%d: v\r\n" % i for i in range(n))


# (the head, the status, what the body says). Before httphead, each was served, or answered with
# a bare "bad request", or with 431 only when it came split.
REFUSED = {
    "a 9000-byte header": (get(headers=HOST + b"X-Big: " + b"a" * 9000 + b"\r\n"), 431,
                           b"8192"),
    "a 9000-byte request target": (get(b"/" + b"a" * 9000), 414, b"4096"),
    "a 9000-byte request line, no end": (b"GET /" + b"a" * 9000, 414, b"4096"),
    "a query over 4096 bytes": (get(b"/?q=" + b"a" * 4097), 414, b"4096"),
    "a target of 4097 bytes": (get(b"/?q=" + b"a" * 4093), 414, b"4096"),
    "200 short headers": (get(headers=HOST + fields(199)), 431, b"100 header fields"),
    "101 headers": (get(headers=HOST + fields(100)), 431, b"100 header fields"),
    "a 10 KB head": (get(headers=HOST + b"".join(b"X-%d: %s\r\n" % (i, b"v" * 990)
                                                 for i in range(10))), 431, b"8192"),
    "a 60 KB head": (get(headers=HOST + b"".join(b"X-%d: %s\r\n" % (i, b"v" * 990)
                                                 for i in range(60))), 431, b"8192"),
    "a head of 8193 bytes": (padded(HEAD_LIMIT + 1), 431, b"8192"),
    "a bare CR in the request target": (get(b"/\r"), 400, b"bare CR"),
    "a bare CR after the version": (get(line_end=b" HTTP/1.1\rX\r\n"), 400, b"bare CR"),
    "a bare CR in a header": (get(headers=HOST + b"X-A: a\rb\r\n"), 400, b"bare CR"),
    "a bare LF": (b"GET / HTTP/1.1\nHost: x\n\n", 400, b"bare LF"),
    "a folded header": (get(headers=HOST + b"X-A: a\r\n b\r\n"), 400, b"folding"),
    "a space before the colon": (get(headers=b"Host : x\r\n"), 400, b"colon"),
    "a control character in a header": (get(headers=HOST + b"X-A: a\x01b\r\n"), 400,
                                        b"control"),
    "a request body": (get(headers=HOST + b"Content-Length: 5\r\n"), 400, b"body"),
    "two spaces in the request line": (get(b" /"), 400, b"request line"),
    "a POST": (b"POST / HTTP/1.1\r\nHost: x\r\n\r\n", 405, b"GET"),
    "HTTP/1.0": (get(line_end=b" HTTP/1.0\r\n"), 505, b"HTTP/1.1"),
}

# Heads at the limits, answered as a request: the limits are where protocol.md says.
SERVED = {
    "a GET /": (get(), 200),
    "a head of exactly 8192 bytes": (padded(HEAD_LIMIT), 200),
    "100 headers": (get(headers=HOST + fields(99)), 200),
    "a target of exactly 4096 bytes": (get(b"/?q=" + b"a" * 4092), 200),
    "a path of 4096 bytes": (get(b"/" + b"a" * 4095), 404),
}


# -- the pure check, fed byte literals -------------------------------------------------------


def verdict(data: bytes, cuts: list[int] | None = None) -> hh.Head | hh.Refusal | None:
    """What a HeadReader says once ``data`` is fed, cut at ``cuts``: the first verdict (a head
    with all that came after it, in its read or later)."""
    reader = hh.HeadReader()
    points = sorted(cuts or [])
    for a, b in zip([0, *points], [*points, len(data)], strict=True):
        if (got := reader.feed(data[a:b])) is not None:
            return hh.Head(got.head, got.rest + data[b:]) if isinstance(got, hh.Head) else got
    return None


def test_the_limits_are_where_protocol_md_says() -> None:
    assert (hh.MAX_HEAD_BYTES, hh.MAX_TARGET_BYTES, hh.MAX_FIELDS) == (8192, 4096, 100)
    assert verdict(padded(8192)) == hh.Head(padded(8192), b"")
    assert verdict(padded(8193)) is hh.HEAD_TOO_LONG
    assert isinstance(verdict(get(b"/" + b"a" * 4095)), hh.Head)
    assert verdict(get(b"/" + b"a" * 4096)) is hh.TARGET_TOO_LONG
    assert isinstance(verdict(get(headers=HOST + fields(99))), hh.Head)
    assert verdict(get(headers=HOST + fields(100))) is hh.TOO_MANY_FIELDS
    assert verdict(get(headers=fields(3))) is hh.NO_HOST


@pytest.mark.parametrize(("data", "refusal"), [
    (b"GET /\r HTTP/1.1\r\nHost: x\r\n\r\n", hh.BARE_CR),
    (b"GET\r/ HTTP/1.1\r\n\r\n", hh.BARE_CR),
    (b"GET / HTTP/1.1\rHost: x\r\n\r\n", hh.BARE_CR),
    (b"GET / HTTP/1.1\r\nHost: x\ry\r\n\r\n", hh.BARE_CR),
    (b"GET / HTTP/1.1\r\nHo\rst: x\r\n\r\n", hh.BARE_CR),
    (b"GET / HTTP/1.1\n\n", hh.BARE_LF),
    (b"GET / HTTP/1.1\r\nHost: x\n\r\n", hh.BARE_LF),
    (b"GET / HTTP/1.1\r\nHost: x\r\n\n", hh.BARE_LF),
    (b"\r\nGET / HTTP/1.1\r\n\r\n", hh.BAD_REQUEST_LINE),
    (b"GET  / HTTP/1.1\r\n\r\n", hh.BAD_REQUEST_LINE),
    (b"GET / HTTP/1.1 \r\n\r\n", hh.BAD_VERSION),
    (b"GET /\r\n\r\n", hh.BAD_REQUEST_LINE),
    (b"GET /caf\xc3\xa9 HTTP/1.1\r\n\r\n", hh.BAD_TARGET),
    (b"GET /\x00 HTTP/1.1\r\n\r\n", hh.BAD_TARGET),
    (b"GET / HTTP/1\r\n\r\n", hh.BAD_VERSION),
    (b"GET / http/1.1\r\n\r\n", hh.BAD_VERSION),
    (b"GET / HTTP/1.0\r\n\r\n", hh.NOT_HTTP_11),
    (b"GET / HTTP/2.0\r\n\r\n", hh.NOT_HTTP_11),
    (b"POST / HTTP/1.1\r\n\r\n", hh.NOT_GET),
    (b"get / HTTP/1.1\r\n\r\n", hh.NOT_GET),
    (b"G" * 17 + b" / HTTP/1.1\r\n\r\n", hh.NOT_GET),
    (b"\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03\n", hh.BAD_REQUEST_LINE),   # TLS
    (b"GET / HTTP/1.1\r\n Host: x\r\n\r\n", hh.FOLDED),
    (b"GET / HTTP/1.1\r\nHost: x\r\n\tmore\r\n\r\n", hh.FOLDED),
    (b"GET / HTTP/1.1\r\nHost : x\r\n\r\n", hh.SPACE_BEFORE_COLON),
    (b"GET / HTTP/1.1\r\nHost\r\n\r\n", hh.BAD_FIELD_NAME),
    (b"GET / HTTP/1.1\r\n: x\r\n\r\n", hh.BAD_FIELD_NAME),
    (b"GET / HTTP/1.1\r\nH(o)st: x\r\n\r\n", hh.BAD_FIELD_NAME),
    (b"GET / HTTP/1.1\r\nHost: x\x00y\r\n\r\n", hh.BAD_FIELD_VALUE),
    (b"GET / HTTP/1.1\r\nHost: x\x7f\r\n\r\n", hh.BAD_FIELD_VALUE),
    (b"GET / HTTP/1.1\r\nContent-Length: 1\r\n\r\nx", hh.BODY),
    (b"GET / HTTP/1.1\r\ncontent-length: 00\r\n\r\n", hh.BODY),
    (b"GET / HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\n", hh.BODY),
    (b"GET /" + b"a" * 9000, hh.TARGET_TOO_LONG),
    (b"GET / HTTP/1.1\r\nX: " + b"a" * 9000, hh.HEAD_TOO_LONG),
    (b"GET / HTTP/1.1\r\n" + b"X: y\r\n" * 200, hh.TOO_MANY_FIELDS),
])
def test_each_rule_is_refused_with_its_own_reason(data: bytes, refusal: hh.Refusal) -> None:
    assert verdict(data) is refusal
    assert {verdict(data, [i]) for i in range(1, len(data))} <= {refusal}


def test_the_first_rule_broken_decides() -> None:
    # In line order, and in byte order within a line: the CR in the target comes before the
    # version, the overlong target before the bad byte after it, line 2 before line 3.
    assert verdict(b"GET /\r HTTP/9\r\n\r\n") is hh.BARE_CR
    assert verdict(b"GET /" + b"a" * 4096 + b"\x00 HTTP/1.1\r\n\r\n") is hh.TARGET_TOO_LONG
    assert verdict(b"GET / HTTP/1.1\r\nX\x01: y\r\nX: \x01\r\n\r\n") is hh.BAD_FIELD_NAME
    # Past the limit only the first 8192 bytes count, whatever follows.
    long = get(headers=HOST + b"X: " + b"v" * 9000 + b"\r\n")
    assert verdict(long) is verdict(long[:8193]) is verdict(long[:8193] + b"\r\n\r\n")


def test_what_follows_the_head_is_handed_back_unread() -> None:
    frames = b"\x82\x84abcd" * 3
    assert verdict(UPGRADE + frames) == hh.Head(UPGRADE, frames)
    assert verdict(get() * 3) == hh.Head(get(), get() * 2)


def test_a_refusal_is_a_whole_response_that_closes() -> None:
    for refusal in (hh.NOT_GET, hh.BARE_CR, hh.TARGET_TOO_LONG):
        status, headers, body = parse(refusal.response())
        assert status == refusal.status and body == refusal.reason.encode() + b"\n"
        assert int(headers[b"content-length"]) == len(body)
        assert headers[b"connection"] == b"close"
        assert (b"allow" in headers) == (refusal.status == 405)
    with pytest.raises(ValueError):
        hh.Refusal(418, "not one of ours")


# Valid heads at sizes around each limit, then a few bytes inserted, dropped or changed: each
# rule is broken now and then, and often enough a head is left that breaks none.
_TCHARS = st.sampled_from(b"!#$%&'*+-.^_`|~09AZaz")
_VALUE_BYTES = st.sampled_from(b"\t azAZ09:;\"=\x80\xff")
_TARGET_BYTES = st.sampled_from(b"/?=&%azAZ09-._~:@")
_NASTY = st.sampled_from([b"\r", b"\n", b" ", b"\t", b"\x00", b"\x7f", b"\x80", b":", b"\r\n",
                          b"\r\n ", b"\r\n\r\n", b"POST", b"HTTP/1.0", b"Content-Length: 1\r\n"])


def _text(alphabet: st.SearchStrategy[int], lo: int, hi: int) -> st.SearchStrategy[bytes]:
    return st.lists(alphabet, min_size=lo, max_size=hi).map(bytes)


@st.composite
def heads(draw: st.DrawFn) -> bytes:
    target = b"/" + draw(_text(_TARGET_BYTES, 0, 20))
    target += b"q" * draw(st.sampled_from([0, 0, 0, 4070, 4075, 4080]))
    n = draw(st.sampled_from([0, 1, 2, 5, 99, 100, 101]))
    fields_ = [draw(_text(_TCHARS, 1, 8)) + b":" + draw(_text(_VALUE_BYTES, 0, 12)) + b"\r\n"
               for _ in range(min(n, 5))]
    fields_ += [b"X-%d: v\r\n" % i for i in range(n - len(fields_))]
    if draw(st.integers(0, 5)) == 0:
        fields_.append(b"X-Long: " + b"v" * draw(st.integers(3900, 8200)) + b"\r\n")
    data = bytearray(b"GET " + target + b" HTTP/1.1\r\n" + b"".join(fields_) + b"\r\n")
    for _ in range(draw(st.sampled_from([0, 0, 1, 1, 2]))):
        at = draw(st.integers(0, len(data)))
        how = draw(st.integers(0, 2))
        if how == 0:
            data[at:at] = draw(_NASTY)
        elif how == 1:
            del data[at:at + 1]
        else:
            data[at:at + 1] = draw(_NASTY)
    return bytes(data) + draw(st.sampled_from([b"", b"\x82\x80abcd", b"GET / HTTP/1.1\r\n"]))


@settings(max_examples=400, deadline=None)
@given(heads(), st.lists(st.integers(0, 9000), max_size=5))
def test_any_split_of_a_head_gets_the_same_verdict(data: bytes, cuts: list[int]) -> None:
    assert verdict(data, [c for c in cuts if c <= len(data)]) == verdict(data)


def undecoded(value: str) -> bytes:
    """A header value's bytes: websockets 14 decodes obs-text as surrogates, 17 as latin-1."""
    try:
        return value.encode("latin-1")
    except UnicodeEncodeError:
        return value.encode("ascii", "surrogateescape")


@settings(max_examples=400, deadline=None)
@given(heads())
def test_every_head_that_passes_is_one_websockets_parses(data: bytes) -> None:
    # The check is a filter in front of websockets' parser, not a second one: what it passes,
    # websockets' public sans-I/O ServerProtocol turns into the same request.
    got = verdict(data)
    if not isinstance(got, hh.Head):
        return
    proto = ServerProtocol()
    proto.receive_data(got.head)
    events = proto.events_received()
    assert len(events) == 1 and isinstance(events[0], Request), proto.handshake_exc
    line, *lines = got.head[:-4].split(b"\r\n")
    assert events[0].path == line.split(b" ")[1].decode()
    assert [f"{k}: ".encode() + undecoded(v) for k, v in events[0].headers.raw_items()] == [
        b"%s: %s" % (k, v.strip(b" \t")) for k, _, v in (x.partition(b":") for x in lines)]


# -- the real hub, sent each head whole and in pieces --------------------------------------


def splits(data: bytes) -> dict[str, list[bytes]]:
    """The same bytes as one write, cut at fixed points, cut between every CR and LF, and one
    byte at a time (up to just past the limit; the rest in one write)."""
    def cut(points: list[int]) -> list[bytes]:
        points = sorted({p for p in points if 0 < p < len(data)})
        return [data[a:b] for a, b in zip([0, *points], [*points, len(data)], strict=True)]
    crlf = [i + 1 for i in range(len(data)) if data[i:i + 2] == b"\r\n"]
    n = min(len(data), HEAD_LIMIT + 10)
    bytewise = [data[i:i + 1] for i in range(n)] + ([data[n:]] if n < len(data) else [])
    return {"one write": [data],
            "after 8200": cut([8200]),
            "at 3, 4096, 8192 and 8193": cut([3, 4096, HEAD_LIMIT, HEAD_LIMIT + 1]),
            "between CR and LF": cut(crlf),
            "a byte at a time": bytewise}


async def exchange(port: int, pieces: list[bytes], until_eof: bool = True) -> bytes:
    """Write ``pieces`` (each its own segment, the hub reading between them) while reading;
    stop writing once the hub has closed its side. Returns all the hub sent up to its FIN (or,
    with ``until_eof`` false, up to the end of its response head)."""
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    writer.get_extra_info("socket").setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    got = bytearray()

    async def read() -> None:
        while chunk := await reader.read(65536):
            got.extend(chunk)
            if not until_eof and b"\r\n\r\n" in got:
                return

    task = asyncio.create_task(read())
    try:
        for i, piece in enumerate(pieces):
            if task.done():
                break
            writer.write(piece)
            await writer.drain()
            # A few turns of the loop let the hub (in this process) read each piece apart; a
            # longer pause now and then keeps the cuts where they are under load.
            for _ in range(3):
                await asyncio.sleep(0)
            if len(pieces) < 50 or i % 512 == 0:
                await asyncio.sleep(0.005)
        await asyncio.wait_for(task, 10)          # a reset raises ConnectionResetError here
    finally:
        task.cancel()
        writer.close()
    return bytes(got)


def parse(answer: bytes) -> tuple[int, dict[bytes, bytes], bytes]:
    head, _, body = answer.partition(b"\r\n\r\n")
    lines = head.split(b"\r\n")
    status = int(lines[0].split(b" ")[1])
    headers = {}
    for line in lines[1:]:
        name, value = line.split(b": ", 1)
        headers[name.lower()] = value
    return status, headers, body


@pytest.mark.parametrize("case", list(REFUSED))
def test_a_head_that_breaks_a_rule_gets_the_same_answer_however_it_arrives(case: str) -> None:
    data, status, says = REFUSED[case]

    async def main() -> None:
        async with running_hub() as hub:
            for how, pieces in splits(data).items():
                answer = await exchange(hub.port, pieces)
                assert answer, f"{how}: no answer"
                got, headers, body = parse(answer)
                assert (got, says in body) == (status, True), (how, answer[:300])
                # The whole answer arrived, then the hub's FIN: no reset lost any of it.
                assert int(headers[b"content-length"]) == len(body), (how, answer)
                assert headers[b"connection"] == b"close"
                if status == 405:
                    assert headers[b"allow"] == b"GET"
    run(main())


@pytest.mark.parametrize("case", list(SERVED))
def test_a_head_within_the_limits_is_served_however_it_arrives(case: str) -> None:
    data, status = SERVED[case]

    async def main() -> None:
        async with running_hub() as hub:
            for how, pieces in splits(data).items():
                got, headers, body = parse(await exchange(hub.port, pieces))
                assert got == status, (how, body[:200])
                assert int(headers[b"content-length"]) == len(body), how
    run(main())


def test_a_websocket_handshake_still_opens_however_it_arrives() -> None:
    async def main() -> None:
        async with running_hub() as hub:
            for how, pieces in splits(UPGRADE).items():
                answer = await exchange(hub.port, pieces, until_eof=False)
                assert answer.startswith(b"HTTP/1.1 101 "), (how, answer[:200])
    run(main())
