"""HELLO's and WELCOME's optional options maps (resume): both forms parse, bad maps are refused
with BAD_FIELD, unknown keys are ignored, and a secret never shows in a repr or an error."""

from __future__ import annotations

import msgpack
import pytest
from hypothesis import given
from hypothesis import strategies as st

from emolink.errors import ProtocolError
from emolink.protocol import (
    ErrorCode,
    Hello,
    HelloOptions,
    Welcome,
    WelcomeOptions,
    parse_client,
    parse_hub,
)

SECRET = bytes.fromhex("00112233445566778899aabbccddeeff")
HELLO7 = [1, 1, "room", "Aiko", 1, None, None]
WELCOME8 = [16, 1, 7, 5, "8a8c7e4ed973", 2, 20.0, 12.0]


def pack(value: object) -> bytes:
    return msgpack.packb(value, use_bin_type=True)  # type: ignore[no-any-return]


def test_the_short_forms_still_parse_with_no_options() -> None:
    hello = parse_client(pack(HELLO7))
    assert isinstance(hello, Hello) and hello.options is None
    assert hello.serialize() == pack(HELLO7)
    welcome = parse_hub(pack(WELCOME8))
    assert isinstance(welcome, Welcome) and welcome.options is None
    assert welcome.serialize() == pack(WELCOME8)


@pytest.mark.parametrize("options", [HelloOptions(), HelloOptions(resume=SECRET),
                                     HelloOptions(resume_asked=False)])
def test_hello_options_round_trip(options: HelloOptions) -> None:
    hello = Hello("room", "Aiko", 1, options=options)
    assert parse_client(hello.serialize()) == hello


@pytest.mark.parametrize("options", [WelcomeOptions(SECRET, 30.0), WelcomeOptions(),
                                     WelcomeOptions(grace=5.0),
                                     WelcomeOptions(SECRET, 30.0, resumed=True)])
def test_welcome_options_round_trip(options: WelcomeOptions) -> None:
    welcome = Welcome(7, 5, "8a8c7e4ed973", 2, 20.0, 12.0, options=options)
    assert parse_hub(welcome.serialize()) == welcome


def test_the_hello_map_says_ask_or_present() -> None:
    asked = parse_client(pack([*HELLO7, {"resume": None}]))
    assert isinstance(asked, Hello) and asked.options == HelloOptions(resume=None)
    shown = parse_client(pack([*HELLO7, {"resume": SECRET}]))
    assert isinstance(shown, Hello) and shown.options is not None
    assert shown.options.resume == SECRET
    empty = parse_client(pack([*HELLO7, {}]))
    assert isinstance(empty, Hello) and empty.options == HelloOptions(resume_asked=False)


def test_unknown_keys_are_ignored() -> None:
    hello = parse_client(pack([*HELLO7, {"resume": None, "later": [1, {"x": 2}]}]))
    assert isinstance(hello, Hello) and hello.options == HelloOptions()
    welcome = parse_hub(pack([*WELCOME8, {"resume": SECRET, "grace": 30.0, "rate": 5}]))
    assert isinstance(welcome, Welcome) and welcome.options == WelcomeOptions(SECRET, 30.0)


@pytest.mark.parametrize("extra", [
    None, 3, "resume", [SECRET],                        # not a map
    {b"resume": None},                                  # a key that is not a string
    {"resume": b"short"}, {"resume": SECRET + b"!"},    # not 16 bytes
    {"resume": SECRET.hex()}, {"resume": True},         # not a bin
])
def test_bad_hello_options_are_bad_field(extra: object) -> None:
    with pytest.raises(ProtocolError) as info:
        parse_client(pack([*HELLO7, extra]))
    assert info.value.code == ErrorCode.BAD_FIELD
    assert SECRET.hex() not in str(info.value)


@pytest.mark.parametrize("extra", [
    None, {"resume": b"x" * 15}, {"grace": -1.0}, {"grace": float("nan")}, {"grace": True},
    {"grace": "30"}])
def test_bad_welcome_options_are_bad_field(extra: object) -> None:
    with pytest.raises(ProtocolError) as info:
        parse_hub(pack([*WELCOME8, extra]))
    assert info.value.code == ErrorCode.BAD_FIELD


def test_a_map_key_that_is_no_string_or_bin_is_malformed() -> None:
    for data, parse in ((pack([*HELLO7, {1: 2}]), parse_client),
                        (pack([*WELCOME8, {1: 2}]), parse_hub)):
        with pytest.raises(ProtocolError) as info:
            parse(data)
        assert info.value.code == ErrorCode.MALFORMED


def test_longer_arrays_are_still_malformed() -> None:
    for data in (pack([*HELLO7, {}, {}]), pack([*WELCOME8, {}, {}]), pack(HELLO7[:6])):
        with pytest.raises(ProtocolError) as info:
            (parse_client if data[1] == 1 else parse_hub)(data)
        assert info.value.code == ErrorCode.MALFORMED


def test_what_cannot_be_sent_cannot_be_built() -> None:
    with pytest.raises(ProtocolError):
        HelloOptions(resume=b"x" * 8)
    with pytest.raises(ProtocolError):
        HelloOptions(resume_asked=False, resume=SECRET)   # the map would drop the secret
    with pytest.raises(ProtocolError):
        WelcomeOptions(grace=float("inf"))
    with pytest.raises(ProtocolError):
        Hello("room", "Aiko", 1, options={"resume": None})  # type: ignore[arg-type]


def test_secrets_and_tokens_never_show_in_a_repr() -> None:
    hello = Hello("room", "Aiko", 1, token="tok-" + "x" * 20, options=HelloOptions(SECRET))
    welcome = Welcome(7, 5, "8a8c7e4ed973", 2, 20.0, 12.0, options=WelcomeOptions(SECRET, 30.0))
    for text in (repr(hello), str(hello), repr(welcome), repr(hello.options)):
        assert SECRET.hex() not in text and repr(SECRET) not in text
        assert "x" * 20 not in text
    assert "<secret>" in repr(hello.options)


option_values = st.recursive(
    st.none() | st.booleans() | st.integers(-2**63, 2**64 - 1) | st.floats()
    | st.text(max_size=8) | st.binary(max_size=20),
    lambda children: st.lists(children, max_size=4)
    | st.dictionaries(st.text(max_size=6), children, max_size=4), max_leaves=12)


@given(st.dictionaries(st.sampled_from(["resume", "grace", "x"]) | st.text(max_size=6),
                       option_values, max_size=4))
def test_arbitrary_option_maps_only_raise_protocol_error(options: dict[str, object]) -> None:
    for data, parse in ((pack([*HELLO7, options]), parse_client),
                        (pack([*WELCOME8, options]), parse_hub)):
        try:
            parse(data)
        except ProtocolError as exc:
            assert exc.code in (ErrorCode.BAD_FIELD, ErrorCode.MALFORMED)
