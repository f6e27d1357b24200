"""The codec, fed byte literals: round trips, budgets, and every malformed-input class."""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from emolink.errors import ProtocolError
from emolink.protocol import (
    MAX_CLIENT_MESSAGE_BYTES,
    ConnState,
    ErrorCode,
    ErrorMsg,
    Frame,
    Hello,
    ModelMsg,
    Point,
    Status,
    Welcome,
    dequantise,
    next_state,
    parse_client,
    parse_hub,
    quantise,
    record_dtype,
)


def pack(v: object) -> bytes:
    return msgpack.packb(v, use_bin_type=True)  # type: ignore[no-any-return]


def code_of(data: bytes, hub: bool = False, dims: int | None = None) -> int:
    with pytest.raises(ProtocolError) as info:
        (parse_hub if hub else parse_client)(data, dims)
    return info.value.code


def test_quantisation_formula_and_inverse() -> None:
    assert quantise([-1.0, 0.0, 1.0]) == bytes([0, 127, 254])
    assert quantise([-7.0, 9.0]) == bytes([0, 254])
    np.testing.assert_array_equal(dequantise(bytes([0, 127, 254])), [-1.0, 0.0, 1.0])
    v = np.linspace(-1, 1, 1001)
    assert np.abs(dequantise(quantise(v)) - v).max() <= 0.5 / 127 + 1e-6
    with pytest.raises(ValueError):
        quantise([math.nan, 0.0])


def test_point_is_four_bytes_and_round_trips() -> None:
    data = Point.of(1.0, 0.0).serialize()
    assert data == b"\xc4\x02\xfe\x7f" and len(data) <= 6
    assert parse_client(data) == Point(b"\xfe\x7f")
    assert len(Point.of(0.3, -0.2, 0.9).serialize()) == 5


@pytest.mark.parametrize("msg", [
    Hello("room", "Aiko", 3, "abc", None), Hello("r", "名前", 1, None, "tok")])
def test_hello_round_trip(msg: Hello) -> None:
    assert parse_client(msg.serialize()) == msg


def test_hub_messages_round_trip() -> None:
    for msg in (Welcome(7, 3, "8a8c7e4ed973", 2, 20.0, 12.0), ModelMsg("x", b"EMOW"),
                Status(3, 9), ErrorMsg(4, "nope")):
        assert parse_hub(msg.serialize()) == msg
    f = Frame(9, 1, bytes.fromhex("0005fe7f0009007f"), ((5, "a"), (9, "b")), (3,), (9,), 4)
    g = parse_hub(f.serialize(), dims=2)
    assert isinstance(g, Frame)
    assert (g.tick, g.flags, g.points, g.joins, g.leaves, g.stale, g.watchers) == (
        9, 1, f.points, f.joins, (3,), (9,), 4)
    rec = g.records(2)
    assert rec["id"].tolist() == [5, 9] and rec["q"].tolist() == [[254, 127], [0, 127]]


def test_frame_costs_at_most_five_bytes_per_changed_participant() -> None:
    for dims in (2, 3):
        assert record_dtype(dims).itemsize <= 5
    base = len(Frame(1, 0, b"").serialize())
    n = 1000
    rec = np.zeros(n, dtype=record_dtype(2))
    rec["id"] = np.arange(1, n + 1)
    big = len(Frame(1, 0, rec.tobytes()).serialize())
    assert (big - base) / n <= 5


@pytest.mark.parametrize("data, code", [
    (b"", ErrorCode.MALFORMED),                                   # nothing
    (b"\xc1", ErrorCode.MALFORMED),                               # never-used msgpack byte
    (b"\xc4\x02\xfe\x7f\x00", ErrorCode.MALFORMED),               # trailing byte
    (b"\x93\x01", ErrorCode.MALFORMED),                           # truncated array
    (pack("text"), ErrorCode.MALFORMED),                          # neither bin nor array
    (pack([]), ErrorCode.MALFORMED),
    (pack({"t": 1}), ErrorCode.MALFORMED),
    (pack([99]), ErrorCode.UNKNOWN_TYPE),
    (pack([True]), ErrorCode.UNKNOWN_TYPE),                       # bool is not a type
    (pack([16, 1, 1, 1, "m", 2, 20.0, 12.0]), ErrorCode.UNKNOWN_TYPE),   # hub-only message
    (pack([1, 1, "r", "n"]), ErrorCode.MALFORMED),                # HELLO too short
    (pack([1, 2, "r", "n", 1, None, None]), ErrorCode.VERSION),
    (pack([1, True, "r", "n", 1, None, None]), ErrorCode.BAD_FIELD),
    (pack([1, 1, "", "n", 1, None, None]), ErrorCode.BAD_FIELD),  # empty room
    (pack([1, 1, "r", "x" * 65, 1, None, None]), ErrorCode.BAD_FIELD),
    (pack([1, 1, "r", "a\nb", 1, None, None]), ErrorCode.BAD_FIELD),
    (pack([1, 1, "r", b"n", 1, None, None]), ErrorCode.BAD_FIELD),
    (pack([1, 1, "r", "n", 0, None, None]), ErrorCode.BAD_FIELD),   # no role
    (pack([1, 1, "r", "n", 4, None, None]), ErrorCode.BAD_FIELD),
    (pack([1, 1, "r", "n", True, None, None]), ErrorCode.BAD_FIELD),
    (pack([1, 1, "r", "n", 1.0, None, None]), ErrorCode.BAD_FIELD),
    (pack([1, 1, "r", "n", 1, 5, None]), ErrorCode.BAD_FIELD),
    (pack([1, 1, "r", "n", 1, None, "t" * 1025]), ErrorCode.BAD_FIELD),
    (b"\xa4\xff\xfe\xfd\xfc", ErrorCode.MALFORMED),               # invalid UTF-8
    (pack(b"\x01"), ErrorCode.BAD_FIELD),                         # 1-coordinate point
    (pack(b"\x01\x02\x03\x04"), ErrorCode.BAD_FIELD),
    (pack(b"\xff\x00"), ErrorCode.BAD_FIELD),                     # q = 255
    (b"\xc4\x02" + bytes(MAX_CLIENT_MESSAGE_BYTES), ErrorCode.TOO_LARGE),
])
def test_malformed_client_input_raises_protocol_error_with_code(data: bytes, code: int) -> None:
    assert code_of(data) == code


def test_point_length_must_match_room_dims() -> None:
    assert code_of(Point.of(0, 0, 0).serialize(), dims=2) == ErrorCode.BAD_FIELD
    assert parse_client(Point.of(0, 0, 0).serialize(), dims=3) == Point(b"\x7f\x7f\x7f")


def test_text_frames_are_malformed() -> None:
    with pytest.raises(ProtocolError) as info:
        parse_client("hello")  # type: ignore[arg-type]
    assert info.value.code == ErrorCode.MALFORMED


@pytest.mark.parametrize("value", [
    [17, 1, 0, b"\x00\x05\xfe", [], [], [], 0],           # partial record
    [17, 1, 0, b"\x00\x05\xff\x00", [], [], [], 0],       # q = 255
    [17, 1, 0, b"", [5], [], [], 0],                      # odd joins
    [17, 1, 0, b"", [], [0], [], 0],                      # id 0
    [17, 1, 0, b"", [], [], [70000], 0],
    [16, 1, 1, 1, "m", 4, 20.0, 12.0],                    # dims 4
    [16, 1, 1, 1, "m", 2, math.nan, 12.0],                # non-finite
    [16, 1, 1, 1, "m", 2, math.inf, 12.0],
    [19, -1, 0],
])
def test_malformed_hub_input(value: list[object]) -> None:
    assert code_of(pack(value), hub=True, dims=2) == ErrorCode.BAD_FIELD


def test_state_table() -> None:
    hello, point = Hello("r", "n", 1), Point(b"\x00\x00")
    assert next_state(ConnState.CONNECTED, hello) is ConnState.JOINED
    assert next_state(ConnState.JOINED, point) is ConnState.JOINED
    for state, msg in ((ConnState.CONNECTED, point), (ConnState.JOINED, hello),
                       (ConnState.CLOSED, point)):
        with pytest.raises(ProtocolError, match="can't handle") as info:
            next_state(state, msg)
        assert info.value.code == ErrorCode.BAD_STATE


@given(st.binary(max_size=64))
def test_arbitrary_bytes_never_raise_anything_but_protocol_error(data: bytes) -> None:
    for parse in (parse_client, parse_hub):
        try:
            parse(data, 2)
        except ProtocolError as exc:
            assert isinstance(exc.code, int) and exc.code in ErrorCode.__members__.values()


msgpack_values = st.recursive(
    st.none() | st.booleans() | st.integers(-2**63, 2**64 - 1) | st.floats() | st.text(max_size=8)
    | st.binary(max_size=8),
    lambda children: st.lists(children, max_size=8), max_leaves=20)


@given(st.lists(msgpack_values, max_size=9), st.sampled_from([1, 16, 17, 18, 19, 20]))
def test_arbitrary_arrays_with_a_real_type_only_raise_protocol_error(
        rest: list[object], kind: int) -> None:
    data = pack([kind, *rest])
    for parse in (parse_client, parse_hub):
        try:
            parse(data, 2)
        except ProtocolError:
            pass


@given(st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1)), min_size=1, max_size=20))
def test_points_round_trip_within_half_a_step(points: list[tuple[float, float]]) -> None:
    for p in points:
        msg = parse_client(Point.of(*p).serialize(), 2)
        assert isinstance(msg, Point)
        assert np.abs(dequantise(msg.q) - np.array(p)).max() <= 0.5 / 127 + 1e-6
