"""The hub's frame parser, fed byte literals (RFC 6455 section 5 and its examples)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from emolink.hub import wsframe as wf

KEY = b"\x37\xfa\x21\x3d"


def masked(payload: bytes, opcode: int = wf.OP_BINARY, fin: bool = True,
           key: bytes = KEY) -> bytes:
    n = len(payload)
    head = bytes([(0x80 if fin else 0) | opcode])
    if n < 126:
        head += bytes([0x80 | n])
    elif n < 65536:
        head += bytes([0x80 | 126]) + n.to_bytes(2, "big")
    else:
        head += bytes([0x80 | 127]) + n.to_bytes(8, "big")
    return head + key + bytes(b ^ key[i % 4] for i, b in enumerate(payload))


def frames(data: bytes, max_size: int = 2048) -> list[wf.WsFrame]:
    reader = wf.FrameReader(max_size)
    reader.feed(data)
    out = []
    while (f := reader.next()) is not None:
        out.append(f)
    return out


def test_the_rfc_example_of_a_masked_hello() -> None:
    # RFC 6455 5.7: a single-frame masked text message "Hello".
    data = bytes.fromhex("818537fa213d7f9f4d5158")
    assert frames(data) == [wf.WsFrame(wf.OP_TEXT, True, b"Hello")]


def test_lengths_of_7_16_and_64_bits() -> None:
    for n in (0, 125, 126, 2048, 70000):
        (f,) = frames(masked(b"\xab" * n), max_size=1 << 20)
        assert f.payload == b"\xab" * n


@given(st.lists(st.binary(max_size=300), max_size=8), st.data())
def test_any_split_of_a_stream_gives_the_same_frames(payloads: list[bytes],
                                                     data: st.DataObject) -> None:
    stream = b"".join(masked(p) for p in payloads)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=6)))
    reader = wf.FrameReader(2048)
    got = []
    for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True):
        reader.feed(stream[a:b])
        while (f := reader.next()) is not None:
            got.append(f.payload)
    assert got == payloads and reader.buffered == 0


@pytest.mark.parametrize("data, code", [
    (bytes.fromhex("8205") + b"hello", wf.CLOSE_PROTOCOL_ERROR),       # unmasked
    (bytes.fromhex("c280") + KEY, wf.CLOSE_PROTOCOL_ERROR),            # RSV1 set
    (bytes.fromhex("8380") + KEY, wf.CLOSE_PROTOCOL_ERROR),            # opcode 3
    (bytes.fromhex("09fe00ff") + KEY, wf.CLOSE_PROTOCOL_ERROR),        # fragmented ping
    (bytes.fromhex("89fe007e") + KEY, wf.CLOSE_PROTOCOL_ERROR),        # ping of 126 bytes
    (bytes.fromhex("82fe0801") + KEY, wf.CLOSE_TOO_BIG),               # 2049 > 2048
])
def test_violations_raise_with_their_close_code_from_the_header(data: bytes, code: int) -> None:
    with pytest.raises(wf.FrameError) as err:
        frames(data)
    assert err.value.code == code


def test_a_declared_length_over_the_limit_is_refused_before_its_payload() -> None:
    reader = wf.FrameReader(2048)
    reader.feed(bytes.fromhex("82ff") + (1 << 40).to_bytes(8, "big"))   # no payload at all
    with pytest.raises(wf.FrameError) as err:
        reader.next()
    assert err.value.code == wf.CLOSE_TOO_BIG


def test_messages_one_binary_frame_each_and_utf8_checked_to_the_end() -> None:
    m = wf.Messages()
    assert m.take(wf.WsFrame(wf.OP_BINARY, True, b"\x01")) == (wf.MESSAGE, b"\x01")
    assert m.take(wf.WsFrame(wf.OP_TEXT, True, b"ok"))[0] == wf.REFUSED
    with pytest.raises(wf.FrameError) as err:
        m.take(wf.WsFrame(wf.OP_TEXT, True, b"\xff\xfe"))
    assert err.value.code == wf.CLOSE_INVALID_DATA
    # A fragmented text message: refused once, its UTF-8 still checked across fragments.
    m = wf.Messages()
    assert m.take(wf.WsFrame(wf.OP_TEXT, False, b"\xe2\x82"))[0] == wf.REFUSED
    assert m.take(wf.WsFrame(wf.OP_CONT, True, b"\xac")) == (wf.NOTHING, b"")   # "€": valid
    assert m.take(wf.WsFrame(wf.OP_TEXT, False, b"\xe2\x82"))[0] == wf.REFUSED
    with pytest.raises(wf.FrameError):
        m.take(wf.WsFrame(wf.OP_CONT, True, b"\x41"))
    m = wf.Messages()
    assert m.take(wf.WsFrame(wf.OP_BINARY, False, b"\x01"))[0] == wf.REFUSED
    with pytest.raises(wf.FrameError):
        m.take(wf.WsFrame(wf.OP_BINARY, True, b"\x02"))     # a new message inside it
    with pytest.raises(wf.FrameError):
        wf.Messages().take(wf.WsFrame(wf.OP_CONT, True, b""))


def test_close_frames_both_ways() -> None:
    assert wf.parse_close(b"") == (wf.CLOSE_NO_STATUS, "")
    assert wf.parse_close(b"\x03\xe8bye") == (1000, "bye")
    for bad, code in ((b"\x03", 1002), (b"\x03\xed", 1002), (b"\x03\xe8\xff", 1007),
                      (b"\x13\x88", 1002)):
        with pytest.raises(wf.FrameError) as err:
            wf.parse_close(bad)
        assert err.value.code == code
    payload = wf.close_payload(1008, "é" * 100)          # cut at a character, <= 125 bytes
    assert len(payload) <= 125 and wf.parse_close(payload)[1] == "é" * 61
    assert wf.encode(wf.OP_CLOSE, b"\x03\xe8") == b"\x88\x02\x03\xe8"
    assert wf.encode_binary(b"x" * 200)[:4] == b"\x82\x7e\x00\xc8"
    assert wf.encode_binary(b"x" * 70000)[:2] == b"\x82\x7f"


@given(st.binary(min_size=0, max_size=9), st.binary(min_size=4, max_size=4))
def test_the_hot_path_reads_a_small_point_as_the_parser_does(payload: bytes, key: bytes) -> None:
    data = masked(payload, key=key)
    if len(data) < 7:                     # the hot path has at least a byte of payload
        return
    got = wf.small_point(data)
    (parsed,) = frames(data)
    is_point = (len(parsed.payload) in (4, 5) and parsed.payload[0] == 0xC4
                and parsed.payload[1] == len(parsed.payload) - 2)
    assert got == (parsed.payload[2:] if is_point else None)


def test_a_small_point_of_two_and_of_three_coordinates() -> None:
    assert wf.small_point(masked(b"\xc4\x02\x10\x20")) == b"\x10\x20"
    assert wf.small_point(masked(b"\xc4\x03\x10\x20\x30")) == b"\x10\x20\x30"
    assert wf.small_point(masked(b"\xc4\x03\x10\x20")) is None        # says 3, carries 2
    assert wf.small_point(masked(b"\xc5\x02\x10\x20")) is None        # not a bin 8
