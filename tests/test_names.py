"""Names that lie (issue 27, attack 2): check_name and name_key, the HELLO and FRAME that use
them, the page's port of the rules (names.js) against the Python ones, and a real hub."""

from __future__ import annotations

import asyncio
import json
import random
import shutil
import subprocess
import unicodedata
from pathlib import Path

import msgpack
import pytest
from hypothesis import given
from hypothesis import strategies as st
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

from emolink.errors import ProtocolError
from emolink.protocol import (
    MAX_NAME_BYTES,
    NAME_EMPTY,
    NAME_INVISIBLE,
    CloseCode,
    ErrorCode,
    ErrorMsg,
    Frame,
    Hello,
    Welcome,
    check_name,
    name_key,
    parse_client,
    parse_hub,
)
from emolink.protocol import names as N

from .helpers import run, running_hub, until

NAMES_JS = Path(__file__).resolve().parent.parent / "emolink" / "web" / "static" / "names.js"


def refusal(name: object) -> str:
    with pytest.raises(ProtocolError) as info:
        check_name(name)
    assert info.value.code == ErrorCode.BAD_FIELD
    return str(info.value)


def in_table(cp: int, table: N.Ranges) -> bool:
    return any(lo <= cp <= hi for lo, hi in table)


# -- the attack, case by case --------------------------------------------------------------

@pytest.mark.parametrize("name", [
    "\u202egpj.exe",            # RLO: "exe.jpg" to a reader
    "\u202dAiko",               # LRO
    "\u2067Aiko\u2069",         # RLI ... PDI
    "Ai\u200eko", "Ai\u200fko", "\u061cAiko", "Ai\u202ako\u202c", "\u2066x\u2069", "\u2068x",
])
def test_direction_controls_are_refused(name: str) -> None:
    assert refusal(name) == NAME_INVISIBLE


@pytest.mark.parametrize("name", ["\u200b", "\u2060", "\ufeff", "\u3164", "\u200b\u200b\u2060",
                                  "\u200d", "\u200c", "\u00ad", "\u034f", "\ufe0f", "\U000e0041"])
def test_names_of_invisible_characters_only_are_refused(name: str) -> None:
    assert refusal(name) == NAME_INVISIBLE


@pytest.mark.parametrize("name", ["\u2800", "\u2800\u2800", " ", "   ", "\u00a0", "\u3000",
                                  " \u2800 ", "\u2002\u2003", ""])
def test_blank_names_are_empty(name: str) -> None:
    assert refusal(name) == NAME_EMPTY


@pytest.mark.parametrize("name", ["Ai\u200bko", "Ai\u200dko", "Ai\u200cko", "Ai\u2060ko",
                                  "Aiko\ufeff", "Ai\u00adko", "Ai\ufe0fko", "A\u180eiko",
                                  "Ai\U000e0020ko", "Ai\u3164ko", "Aiko\u115f", "Ai\u2028ko",
                                  "Ai\u2029ko", "Ai\U000e0100ko"])
def test_look_alikes_of_a_seated_name_are_refused(name: str) -> None:
    assert refusal(name) == NAME_INVISIBLE


def test_nfd_is_relayed_nfc_and_the_bytes_are_those_of_nfc() -> None:
    nfd, nfc = "Jose\u0301", "Jos\u00e9"
    assert check_name(nfd) == nfc and check_name(nfc) == nfc
    assert name_key(nfd) == name_key(nfc)
    assert check_name("e\u0301" * 32) == "\u00e9" * 32           # 96 bytes in, 64 out
    assert refusal("\u00e9" * 32 + "x") == "name must be 1 to 64 bytes of UTF-8"
    # U+0958 is a composition exclusion: NFC writes it as two characters, 6 bytes for 3
    assert len(check_name("\u0958" * 10).encode()) == 60
    assert refusal("\u0958" * 11) == "name must be 1 to 64 bytes of UTF-8"


def test_a_name_like_a_seated_one_has_its_key() -> None:
    teacher = name_key("Teacher")
    for same in ("teacher", "teacher ", " TEACHER", "\uff54\uff45\uff41\uff43\uff48\uff45\uff52",
                 "Teacher\u00a0", "TeAcHeR"):
        assert name_key(check_name(same)) == teacher, same
    assert name_key("Aiko") == name_key("aiko") != name_key("Aika")
    assert name_key("Mary  Ann") == name_key("mary ann") == name_key("Mary\u3000Ann")
    assert name_key("Mary\u2800Ann") == name_key("Mary Ann")
    assert name_key("\u2764") == name_key("\u2764\ufe0f")           # text and emoji heart
    assert name_key("Stra\u00dfe") == name_key("STRASSE")             # full case folding
    assert name_key("\ufb01sh") == name_key("fish")                   # the fi ligature
    assert name_key("\u2460") == name_key("1")                        # circled one


def test_other_rules_and_their_texts() -> None:
    assert refusal(None) == "name must be a string"
    assert refusal(b"Aiko") == "name must be a string"
    assert refusal("Ai\ud800ko") == "name must be valid UTF-8"
    assert refusal("Ai\x00ko") == "name must not contain control characters"
    assert refusal("Ai\x85ko") == "name must not contain control characters"
    assert refusal("x" * 65) == "name must be 1 to 64 bytes of UTF-8"
    assert check_name("x" * 64) == "x" * 64
    assert refusal("x" * 2000) == "name must be 1 to 64 bytes of UTF-8"     # not cached: same
    assert refusal("\ud800" + "x" * 2000) == "name must be valid UTF-8"
    assert refusal("\u202e" + "x" * 2000) == "name must be 1 to 64 bytes of UTF-8"
    assert MAX_NAME_BYTES == 64


# -- what stays a name ---------------------------------------------------------------------

ENGLAND = "\U0001f3f4\U000e0067\U000e0062\U000e0065\U000e006e\U000e0067\U000e007f"
KEPT = [
    "Aiko", "山田 花子", "Zoë", "O'Brien", "Jean-Luc Picard", "Mary Ann", "محمد", "فاطمة الزهراء",
    "דוד", "שרה לוי", "Ελένη", "Дмитрий", "김민준", "Nguyễn Văn An", "Ngũgĩ", "Bjørn", "Łukasz",
    "Ana María", "ครูสมศรี", "अनन्या", "ශ්\u200dරී",          # Sinhala "Sri": ZWJ after a virama
    "\u062d\u0633\u0646\u200c\u0632\u0627\u062f\u0647",        # Persian Hasan-zadeh, with ZWNJ
    "\u0915\u094d\u200c\u0937",                                # Devanagari k-ss, ZWNJ after virama
    "👩\u200d💻", "👨\u200d👩\u200d👧", "👨\u200d👩\u200d👧\u200d👦", "🏳\ufe0f\u200d🌈",
    "👩🏽\u200d💻", "🧑🏻\u200d🤝\u200d🧑🏼", "❤\ufe0f\u200d🔥", "🐻\u200d❄\ufe0f",
    "👁\ufe0f\u200d🗨\ufe0f",
    "🧔🏻\u200d♂\ufe0f", "🏃\u200d➡\ufe0f", "👍🏿", "🇯🇵", "🇺🇦 Olena", "🇧🇷🇵🇹",
    "1\ufe0f\u20e3", "#\ufe0f\u20e3", "☺\ufe0e", "❤\ufe0f Aiko",
    ENGLAND,
    "\U0001f3f4\U000e0067\U000e0062\U000e0073\U000e0063\U000e0074\U000e007f",   # Scotland
    "\u2801\u2800\u2803",          # braille with a blank between letters
    "x", "A B", "\ue000 private use",
]


@pytest.mark.parametrize("name", [
    "Teacher\ufffb", "Ann\ufff9", "\ufff9\ufffa\ufffb", "\u0600Aiko", "Ai\U00013437ko",
])
def test_format_characters_are_refused(name: str) -> None:
    """This session's attack: "Teacher\\uFFFB" joined a class link beside "Teacher", and an
    interlinear annotation mark got a removed "Ann" back in."""
    assert refusal(name) == NAME_INVISIBLE


@pytest.mark.parametrize("name", KEPT)
def test_ordinary_names_are_kept_as_they_are(name: str) -> None:
    assert unicodedata.is_normalized("NFC", name)
    assert check_name(name) == name
    assert name_key(name)


@pytest.mark.parametrize("name", [
    "Ai\u200d💻", "💻\u200dko", "👩\u200d", "\u200d👩", "👩\u200d\u200d💻", "👩\ufe0f\ufe0f",
    "a\ufe0f", "1\ufe0f", "🏽\u200d💻", "🇯\u200d🇵",
    "\U0001f3f4\U000e0061\U000e007f",                              # a tag sequence not RGI
    "\U0001f3f4\U000e0067\U000e0062\U000e0065\U000e006e\U000e0067",   # England without its end
    "Aiko\U000e0067\U000e0062\U000e0065\U000e006e\U000e0067\U000e007f",   # tags without the flag
    "\u0627\u200c",                                                # ZWNJ after a letter, at the end
    "a\u200cb", "\u200c\u0632",
])
def test_joiners_and_selectors_that_do_no_visible_work_are_refused(name: str) -> None:
    assert refusal(name) == NAME_INVISIBLE


def test_every_bidi_control_and_default_ignorable_is_refused_between_letters() -> None:
    for lo, hi in N.REFUSED:
        for cp in {lo, hi, (lo + hi) // 2}:
            assert refusal(f"a{chr(cp)}b") == NAME_INVISIBLE, hex(cp)
    # Nothing else is refused between letters (planes 0, 1 and 14: the rest are letters and
    # private use).
    for cp in [*range(0x20000), *range(0xE0000, 0xF0000)]:
        if not in_table(cp, N.REFUSED) and not 0xD800 <= cp <= 0xDFFF and \
                unicodedata.category(chr(cp)) != "Cc":
            check_name(f"a{chr(cp)}b")


# -- the tables ----------------------------------------------------------------------------

def test_the_tables_are_sorted_disjoint_and_the_ucd_s() -> None:
    for table in (N.BIDI_CONTROL, N.DEFAULT_IGNORABLE, N.EXTENDED_PICTOGRAPHIC, N.VIRAMA,
                  N.ARABIC_LETTER, N.BLANK, N.FORMAT, N.REFUSED):
        assert all(lo <= hi for lo, hi in table)
        assert all(a[1] < b[0] for a, b in zip(table, table[1:], strict=False))
    assert sum(hi - lo + 1 for lo, hi in N.DEFAULT_IGNORABLE) == 4174
    assert sum(hi - lo + 1 for lo, hi in N.BIDI_CONTROL) == 12
    assert all(in_table(lo, N.DEFAULT_IGNORABLE) and in_table(hi, N.DEFAULT_IGNORABLE)
               for lo, hi in N.BIDI_CONTROL)
    # The tables drawn from Python's own unicodedata (14.0.0 in 3.11) say what it says: every
    # format character (Cf) is refused (the ones newer than it are in FORMAT by hand).
    assert all(in_table(cp, N.REFUSED) for cp in range(0x110000)
               if unicodedata.category(chr(cp)) == "Cf")
    virama = {cp for cp in range(0x110000) if unicodedata.combining(chr(cp)) == 9}
    assert {cp for lo, hi in N.VIRAMA for cp in range(lo, hi + 1)} == virama \
        or unicodedata.unidata_version != "14.0.0"
    for lo, hi in N.ARABIC_LETTER:
        assert all(unicodedata.category(chr(cp)) in ("Lo", "Lm") for cp in range(lo, hi + 1))
    zs = {cp for cp in range(0x110000) if unicodedata.category(chr(cp)) == "Zs"}
    assert {cp for lo, hi in N.BLANK for cp in range(lo, hi + 1)} == zs | {0x2800}


# -- the properties ------------------------------------------------------------------------

TRICKY = ["\u200d", "\u200c", "\ufe0f", "\ufe0e", "\u20e3", "\U0001f3f4", "\U000e0067",
          "\U000e0062", "\U000e0065", "\U000e006e", "\U000e007f", "\U0001f469", "\U0001f4bb",
          "\U0001f3fd", "\u2764", "1", "#", "\u094d", "\u0915", "\u0627", "\u0632", "\u202e",
          "\u2066", "\u2069", "\u200b", "\u2800", " ", "\u00a0", "e", "\u0301", "a", "A",
          "\u3164", "\ufeff", "\u00ad", "\U0001f1ef", "\U0001f1f5", "\u0958", "\uff41"]
names = st.text(st.sampled_from(TRICKY) | st.characters(codec="utf-8"), max_size=20)

# What check_name lets through of the refused set: only these, only where _allowed says.
ALLOWED = {N.ZWJ, N.ZWNJ, N.VS15, N.VS16} | set(range(0xE0020, 0xE0080))


@given(names)
def test_check_name_is_idempotent_and_lets_no_refused_character_through(name: str) -> None:
    try:
        out = check_name(name)
    except ProtocolError as exc:
        assert exc.code == ErrorCode.BAD_FIELD
        return
    assert check_name(out) == out
    assert unicodedata.is_normalized("NFC", out)
    assert 1 <= len(out.encode()) <= MAX_NAME_BYTES
    assert not any(in_table(ord(c), N.BIDI_CONTROL) for c in out)
    assert {ord(c) for c in out if in_table(ord(c), N.REFUSED)} <= ALLOWED
    assert not all(in_table(ord(c), N.BLANK) for c in out)
    key = name_key(out)
    assert name_key(key) == key and key == key.strip() and "  " not in key


# -- the messages --------------------------------------------------------------------------

def test_hello_carries_the_nfc_name_and_refuses_a_lying_one() -> None:
    raw = msgpack.packb([1, 1, "r", "Jose\u0301", 1, None, None])
    hello = parse_client(raw)
    assert isinstance(hello, Hello) and hello.name == "Jos\u00e9"
    assert Hello("r", "Jose\u0301", 1).name == "Jos\u00e9"
    assert parse_client(Hello("r", "Jose\u0301", 1).serialize()) == Hello("r", "Jos\u00e9", 1)
    with pytest.raises(ProtocolError) as info:
        parse_client(msgpack.packb([1, 1, "r", "\u202egpj.exe", 1, None, None]))
    assert info.value.code == ErrorCode.BAD_FIELD and str(info.value) == NAME_INVISIBLE
    with pytest.raises(ProtocolError, match=NAME_EMPTY):
        Hello("r", "\u2800", 1)


def test_frame_names_follow_the_same_rules() -> None:
    frame = Frame(1, 0, b"", ((3, "Jose\u0301"), (4, "Aiko")))
    assert frame.joins == ((3, "Jos\u00e9"), (4, "Aiko"))
    assert parse_hub(frame.serialize()).joins == ((3, "Jos\u00e9"), (4, "Aiko"))  # type: ignore[union-attr]
    with pytest.raises(ProtocolError, match=NAME_INVISIBLE):
        Frame(1, 0, b"", ((3, "Ai\u200bko"),))
    bad = msgpack.packb([17, 1, 0, b"", [3, "\u202eAiko"], [], [], 0])
    with pytest.raises(ProtocolError) as info:
        parse_hub(bad)
    assert info.value.code == ErrorCode.BAD_FIELD


# -- the page's rules (names.js) against these ---------------------------------------------

NODE_SCRIPT = """
import * as N from %s;
let input = "";
process.stdin.setEncoding("utf8");
for await (const chunk of process.stdin) input += chunk;
const corpus = JSON.parse(input);
const out = { unicode: process.versions.unicode, tables: {}, results: [], props: {} };
for (const t of ["BIDI_CONTROL", "DEFAULT_IGNORABLE", "EXTENDED_PICTOGRAPHIC", "EMOJI_MODIFIER",
                 "VIRAMA", "ARABIC_LETTER", "BLANK", "FORMAT", "REFUSED"]) out.tables[t] = N[t];
out.texts = [N.NAME_INVISIBLE, N.NAME_EMPTY, N.MAX_NAME_BYTES, N.UNICODE_VERSION];
for (const name of corpus) {
  const problem = N.nameProblem(name);
  let checked = null;
  try { checked = N.checkName(name); } catch (e) { checked = [e.constructor.name, e.message]; }
  out.results.push([problem, checked]);
}
function ranges(re) {
  const r = [];
  let start = -1;
  for (let c = 0; c <= 0x110000; c++) {
    const ok = c < 0x110000 && !(c >= 0xd800 && c <= 0xdfff) && re.test(String.fromCodePoint(c));
    if (ok && start < 0) start = c;
    if (!ok && start >= 0) { r.push([start, c - 1]); start = -1; }
  }
  return r;
}
for (const p of ["Bidi_Control", "Default_Ignorable_Code_Point", "Extended_Pictographic",
                 "Emoji_Modifier"]) out.props[p] = ranges(new RegExp(`^\\\\p{${p}}$`, "u"));
const { Sender } = await import(%s);
try { new Sender({ hub: "http://127.0.0.1:9", room: "r", name: "\\u202egpj.exe" }); }
catch (e) { out.sender = [e.constructor.name, e.message]; }
process.stdout.write(JSON.stringify(out));
"""


def assigned(cp: int) -> bool:
    """A code point Python's unicodedata knows (NFC of a newer one may differ in Node's)."""
    return not 0xD800 <= cp <= 0xDFFF and unicodedata.category(chr(cp)) != "Cn"


def corpus() -> list[str]:
    rng = random.Random(27)
    pool = [ord(c) for c in TRICKY] + [cp for lo, hi in N.REFUSED for cp in (lo, hi)]
    cases: list[str] = list(KEPT) + [
        "\u202egpj.exe", "Ai\u200bko", "Ai\u200dko", "Jose\u0301", "\u2800", "", " ", "x" * 65,
        "\u00e9" * 32 + "x", "e\u0301" * 32, "\u0958" * 11, "Ai\x00ko", "Ai\ud800ko", "\ud83d",
        "\U0001f3f4\U000e0061\U000e007f", "a\ufe0f", "1\ufe0f", "\u0627\u200c", "\u200b",
    ]
    cases += [ENGLAND + "\u200d\U0001f4bb", ENGLAND + "\ufe0f", "\u200d" + ENGLAND,
              ENGLAND[:-1], ENGLAND + ENGLAND[1:], "x" + ENGLAND + "\u202e"]
    for _ in range(3000):
        n = rng.randint(1, 8)
        cps = []
        while len(cps) < n:
            cp = rng.choice(pool) if rng.random() < 0.2 else rng.randrange(0x20, 0x30000)
            if assigned(cp) or in_table(cp, N.REFUSED):
                cps.append(cp)
        cases.append("".join(map(chr, cps)))
    return cases


def python_says(name: str) -> tuple[str, str]:
    try:
        return "", check_name(name)
    except ProtocolError as exc:
        return str(exc), ""


@pytest.fixture(scope="module")
def node_answer() -> tuple[list[str], dict[str, object]]:
    node = shutil.which("node")
    assert node is not None, "node is needed (scripts/test installs it)"
    names = corpus()
    script = NODE_SCRIPT % (json.dumps(NAMES_JS.as_uri()),
                            json.dumps(NAMES_JS.with_name("emolink.js").as_uri()))
    out = subprocess.run([node, "--input-type=module", "-e", script], input=json.dumps(names),
                         capture_output=True, text=True, timeout=120, encoding="utf-8",
                         errors="surrogatepass")
    assert out.returncode == 0, out.stderr
    return names, json.loads(out.stdout)


def test_the_page_has_the_python_tables_and_texts(
        node_answer: tuple[list[str], dict[str, object]]) -> None:
    _, js = node_answer
    tables = js["tables"]
    assert isinstance(tables, dict)
    for t in tables:
        assert [tuple(r) for r in tables[t]] == list(getattr(N, t)), t
    assert js["texts"] == [NAME_INVISIBLE, NAME_EMPTY, MAX_NAME_BYTES, N.UNICODE_VERSION]
    assert js["sender"] == ["RangeError", NAME_INVISIBLE]     # the module's Sender checks too


def test_the_tables_are_node_s_unicode_properties_where_its_version_is_theirs(
        node_answer: tuple[list[str], dict[str, object]]) -> None:
    _, js = node_answer
    if not N.UNICODE_VERSION.startswith(str(js["unicode"])):
        pytest.skip(f"Node's Unicode is {js['unicode']}, the tables' {N.UNICODE_VERSION}")
    props = js["props"]
    assert isinstance(props, dict)
    for prop, table in (("Bidi_Control", N.BIDI_CONTROL),
                        ("Default_Ignorable_Code_Point", N.DEFAULT_IGNORABLE),
                        ("Extended_Pictographic", N.EXTENDED_PICTOGRAPHIC),
                        ("Emoji_Modifier", N.EMOJI_MODIFIER)):
        assert [tuple(r) for r in props[prop]] == list(table), prop


def test_the_page_refuses_what_the_hub_refuses_in_its_words(
        node_answer: tuple[list[str], dict[str, object]]) -> None:
    names, js = node_answer
    results = js["results"]
    assert isinstance(results, list) and len(results) == len(names)
    refused = 0
    for name, (problem, checked) in zip(names, results, strict=True):
        said, nfc = python_says(name)
        assert problem == said, ascii(name)
        if said:
            refused += 1
            assert checked == ["RangeError", said], ascii(name)
        else:
            assert checked == nfc, ascii(name)
    assert 500 < refused < len(names) - 500        # the corpus has plenty of both


# -- a real hub ----------------------------------------------------------------------------

def raw_hello(name: str, roles: int = 1) -> bytes:
    return msgpack.packb([1, 1, "r", name, roles, None, None])


def test_a_real_hub_refuses_a_lying_name_and_relays_an_nfd_one_in_nfc() -> None:
    async def main() -> None:
        async with running_hub() as hub:
            ws = await connect(hub.url, compression=None)
            await ws.send(raw_hello("\u202egpj.exe"))
            err = parse_hub(await ws.recv())
            assert isinstance(err, ErrorMsg)
            assert err.code == ErrorCode.BAD_FIELD and err.text == NAME_INVISIBLE
            with pytest.raises(ConnectionClosed):
                await ws.recv()
            assert ws.close_code == CloseCode.PROTOCOL_ERROR
            assert not hub.rooms

            viewer = await connect(hub.url, compression=None)
            await viewer.send(raw_hello("viewer", roles=2))
            assert isinstance(parse_hub(await viewer.recv()), Welcome)
            sender = await connect(hub.url, compression=None)
            await sender.send(raw_hello("Jose\u0301"))
            assert isinstance(parse_hub(await sender.recv()), Welcome)
            seen: list[str] = []

            async def read() -> None:
                while True:
                    v = msgpack.unpackb(await viewer.recv(), raw=False)   # the bytes as sent
                    if v[0] == 17:
                        seen.extend(v[4][1::2])
            reader = asyncio.ensure_future(read())
            try:
                await until(lambda: bool(seen), 5.0, "the join to reach the viewer")
            finally:
                reader.cancel()
            assert seen == ["Jos\u00e9"]
            await sender.close()
            await viewer.close()
    run(main())
