"""protocol.md's hex examples are exactly what the code produces and parses."""

from __future__ import annotations

import re
from pathlib import Path

from emolink.protocol import (
    Entered,
    ErrorMsg,
    Frame,
    Hello,
    HelloOptions,
    HubNotice,
    Kick,
    Members,
    MembersAsk,
    ModelMsg,
    Notice,
    Point,
    RateMsg,
    Status,
    Subscribe,
    Summary,
    Welcome,
    WelcomeOptions,
    parse_client,
    parse_hub,
)

SECRET = bytes.fromhex("00112233445566778899aabbccddeeff")
SPEC = Path(__file__).resolve().parent.parent / "protocol.md"

EXAMPLES = {
    "point_2d": Point.of(1.0, 0.0),
    "point_3d": Point.of(-1.0, 0.5, 0.0),
    "hello": Hello("class-7b", "Aiko", 3, "8a8c7e4ed973", None),
    "hello_resume": Hello("class-7b", "Aiko", 3, "8a8c7e4ed973", None,
                          options=HelloOptions(resume=None)),
    "hello_presenting": Hello("class-7b", "Aiko", 1, None, None,
                              options=HelloOptions(resume=SECRET)),
    "welcome": Welcome(0x1234ABCD, 5, "8a8c7e4ed973", 2, 20.0, 12.0),
    "welcome_resume": Welcome(0x1234ABCD, 5, "8a8c7e4ed973", 2, 20.0, 12.0,
                              options=WelcomeOptions(SECRET, 30.0)),
    "welcome_resumed": Welcome(0x5678EF01, 5, "8a8c7e4ed973", 2, 20.0, 12.0,
                               options=WelcomeOptions(SECRET[::-1], 30.0, resumed=True)),
    "frame": Frame(42, 0, bytes.fromhex("0005fe7f0009007f"), ((9, "Ben"),), (3,), (), 2),
    "snapshot": Frame(1, 1, bytes.fromhex("0005fe7f"), ((5, "Aiko"),), (), (5,), 1),
    "model": ModelMsg("8a8c7e4ed973", b"EMOW..."),
    "status": Status(2, 31),
    "error": ErrorMsg(10, "this connection has no send role"),
    "kick": Kick(5),
    "notice_end": Notice("end"),
    "hub_notice_end": HubNotice("end", "the class has ended"),
    "notice_readmit": Notice("readmit", "Aiko"),
    "hub_notice_removed": HubNotice("removed", "Aiko"),
    "hub_notice_recorded": HubNotice("recorded", "recorder"),
    "hub_notice_unrecorded": HubNotice("unrecorded", ""),
    "hub_notice_expiring": HubNotice("expiring", "your link expires in 5 minutes"),
    "hello_records": Hello("class-7b", "recorder", 2, None, None,
                           options=HelloOptions(resume_asked=False, records=True)),
    "entered": Entered(((5, 42), (9, 0))),
    "hello_entered": Hello("class-7b", "T", 2, None, None,
                           options=HelloOptions(resume_asked=False, rate=True, entered=True)),
    "rate": RateMsg(5.0),
    "hello_rate": Hello("class-7b", "Ben", 2, "8a8c7e4ed973", None,
                        options=HelloOptions(resume_asked=False, rate=True)),
    "heartbeat": Frame(43, 0, b"", (), (), (), 2),
    "subscribe": Subscribe(0, 30),
    "subscribe_ids": Subscribe(0, 0, (5, 9)),
    "subscribe_none": Subscribe(),
    "members_ask": MembersAsk(1, 0, 50),
    "members": Members(1, 0, 2, ((5, "Aiko"), (9, "Ben"))),
    "summary": Summary(40, 31, 1, ("happy", "sad"), (20, 10), bytes((150, 120)),
                       bytes((60, 40)), bytes(36) + b"\xff" + bytes(27)),
}


def spec_examples() -> dict[str, bytes]:
    text = SPEC.read_text(encoding="utf-8")
    found = {}
    for m in re.finditer(r"Example `(\w+)`(?:[^\n]|\n(?!\n))*\n\n((?:    [0-9a-f ]+\n)+)", text):
        found[m.group(1)] = bytes.fromhex(m.group(2).replace("\n", " "))
    return found


def test_every_example_is_in_the_spec_and_matches_the_code() -> None:
    found = spec_examples()
    assert set(found) == set(EXAMPLES)
    for name, msg in EXAMPLES.items():
        assert found[name] == msg.serialize(), name


def test_spec_examples_parse_back() -> None:
    found = spec_examples()
    for name in ("point_2d", "point_3d", "hello", "hello_resume", "hello_presenting", "kick",
                 "hello_rate", "subscribe", "subscribe_ids", "subscribe_none", "members_ask",
                 "notice_end", "notice_readmit", "hello_records", "hello_entered"):
        assert parse_client(found[name]) == EXAMPLES[name]
    for name in ("welcome", "welcome_resume", "welcome_resumed", "model", "status", "error",
                 "rate", "summary", "members", "hub_notice_end", "hub_notice_removed",
                 "hub_notice_recorded", "hub_notice_unrecorded", "hub_notice_expiring",
                 "entered"):
        assert parse_hub(found[name]) == EXAMPLES[name]
    f = parse_hub(found["frame"], dims=2)
    assert isinstance(f, Frame) and f.joins == ((9, "Ben"),)
    assert f.records(2)["id"].tolist() == [5, 9]


def test_spec_names_every_error_code_and_limit() -> None:
    from emolink.protocol import ErrorCode
    text = SPEC.read_text(encoding="utf-8")
    for code in ErrorCode:
        assert f"| {code.value} | {code.name} |" in text
    for limit in ("2048 bytes", "64 bytes", "16 KiB", "12 s", "20 Hz", "5000"):
        assert limit in text


def test_the_summary_regions_and_grid_are_as_protocol_md_writes_them() -> None:
    """SUMMARY's regions and grid cells by protocol.md's words, against the hub's own code (a
    stranger's client could not place the neutral point's cell, nor a point in a region)."""
    import numpy as np

    from emolink.hub.summary import regions_for, summarise
    from emolink.protocol import dequantise

    rng = np.random.default_rng(7)
    q2 = rng.integers(0, 255, size=(4000, 2), dtype=np.uint8)
    x, y = dequantise(q2).astype(np.float64).T
    by_sign = np.where(x >= 0, np.where(y >= 0, 0, 2), np.where(y >= 0, 1, 3))
    spec2 = np.where(np.hypot(x, y) < 0.3, 4, by_sign)
    regions2 = regions_for(2)
    assert regions2.labels == ("happy", "surprise", "anger", "sadness", "neutral")
    assert (regions2.classify(dequantise(q2)) == spec2).all()
    centres = np.array([(0.95, 0.6, 0.45), (0.5, 0.85, -0.15), (-0.65, 0.75, 0.3),
                        (-0.8, 0.75, -0.55), (-0.75, 0.45, 0.15), (-0.8, -0.35, -0.4),
                        (0, 0, 0)])
    q3 = rng.integers(0, 255, size=(4000, 3), dtype=np.uint8)
    v3 = dequantise(q3).astype(np.float64)
    spec3 = np.argmin(((v3[:, None, :] - centres[None]) ** 2).sum(axis=2), axis=1)
    regions3 = regions_for(3)
    assert regions3.labels == ("happiness", "surprise", "anger", "fear", "disgust", "sadness",
                               "neutral")
    assert (regions3.classify(v3) == spec3).all()
    s = summarise(1, q2[:300], np.zeros(300, bool), regions2)
    counts = np.zeros(64, int)
    for qx, qy in q2[:300].astype(int):
        counts[(qy * 8 // 255) * 8 + qx * 8 // 255] += 1
    top = counts.max()
    spec_grid = [0 if c == 0 else max(1, (c * 255 + top // 2) // top) for c in counts]
    assert list(s.grid) == spec_grid
    neutral = summarise(1, np.array([[127, 127]], np.uint8), np.zeros(1, bool), regions2)
    assert neutral.grid[3 * 8 + 3] == 255
