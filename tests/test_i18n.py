"""The message catalogs: one source (emolink/locale/*/LC_MESSAGES/emolink.po), every key in
every language with the same placeholders, none unused, CLDR's plural rules, the compiled .mo
and the browser's catalogs up to date; the translator, the language choice, and the teaching
sets' words per language."""

from __future__ import annotations

import gettext
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from babel import Locale

from emolink.errors import TeachingSetError
from emolink.i18n import LANGS, choose, isolate, locale_dir, translator
from emolink.i18n.build import STATIC, categories, check, languages, stale
from emolink.model.teaching import TeachingSet, load_teaching, parse_teaching


def test_every_key_is_in_every_language_used_and_with_the_same_placeholders() -> None:
    assert check() == []
    assert languages() == sorted(LANGS)


def test_the_compiled_catalogs_are_up_to_date() -> None:
    assert stale() == [], "run: python -m emolink.i18n"


@pytest.mark.parametrize("lang", LANGS)
def test_gettexts_plural_forms_are_cldrs_and_the_browsers(lang: str) -> None:
    """The .mo's Plural-Forms (Python's gettext) picks the form of CLDR's category, in the
    order the browser's catalog lists them, and Intl.PluralRules agrees for 0..250."""
    rule = Locale.parse(lang).plural_form
    gt = gettext.translation("emolink", locale_dir(), languages=[lang])
    plural = gt.plural     # type: ignore[attr-defined]
    cats = categories(lang)
    assert [cats[plural(n)] for n in range(251)] == [rule(n) for n in range(251)]
    r = subprocess.run(["node", "-e", f"const p = new Intl.PluralRules({json.dumps(lang)});"
                        "console.log(JSON.stringify([...Array(251).keys()].map(n => "
                        "p.select(n))))"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == [rule(n) for n in range(251)]


def test_the_translator_speaks_each_language_with_its_plurals_and_numbers() -> None:
    ja, ar, en = translator("ja"), translator("ar"), translator("en")
    assert ja("map.showing", emotion="悲しみ") == "今の気持ち: 悲しみ"
    assert ja.n("map.participants", 3) == "ルームに3人"
    assert en.n("map.participants", 1) == "1 participant in the room"
    assert en.n("map.participants", 1200) == "1,200 participants in the room"
    assert [ar.n("map.watching", n) for n in (0, 1, 2, 3, 11, 100)] == [
        "لا أحد يشاهد", "شخص واحد يشاهد", "شخصان يشاهدان", "3 أشخاص يشاهدون",
        "11 شخصًا يشاهدون", "100 شخص يشاهدون"]
    assert (ar.dir, ja.dir) == ("rtl", "ltr")
    assert ja.percent(0.4) == "40%" and ja.list(["幸福", "驚き", "怒り"]) == "幸福、驚き、怒り"
    assert en.list(["Aiko", "Ben", "Chloé"]) == "Aiko, Ben, and Chloé"
    assert en.number(0.25, 2) == "0.25" and ja.number(-1.0, 2) == "-1.00"
    # A name filled in is isolated by the caller and kept as it is, braces and all.
    assert ja("map.status_as", name=isolate("{n} \u202eevil")) == \
        "\u2068{n} \u202eevil\u2069 として参加中"


def test_the_language_comes_from_the_option_else_the_locale_else_english() -> None:
    assert choose("ja") == "ja" and choose("ar-EG") == "ar"
    assert choose(env={"LANG": "ja_JP.UTF-8"}) == "ja"
    assert choose(env={"LANGUAGE": "fr:ar", "LANG": "ja_JP.UTF-8"}) == "ar"
    assert choose(env={"LC_ALL": "C", "LANG": "ja_JP.UTF-8"}) == "ja"
    assert choose(env={}) == "en"
    with pytest.raises(ValueError, match="no catalog for language 'xx'"):
        choose("xx")


def test_teaching_sets_carry_their_words_and_fall_back_to_their_own_said_once() -> None:
    paper = load_teaching("paper-v2")
    ja = translator("ja")
    assert [ja.label(paper.words, lb) for lb in paper.labels] == [
        "幸福", "驚き", "怒り", "悲しみ", "無感情"]
    assert ja.fallback_note(paper.words, paper.name) == ""
    raw: dict[str, Any] = {"name": "mine", "dims": 2}
    own = parse_teaching_of_two(raw)
    assert ja.label(own.words, "calm") == "calm"
    assert ja.fallback_note(own.words, "mine") == \
        "教材セット「mine」には日本語の名前がないため、元の名前で表示します。"
    bad = dict(raw, labels={"ja": {"calm": "落ち着き"}})
    with pytest.raises(TeachingSetError, match="labels.ja: no word for 'joy'"):
        parse_teaching_of_two(bad)
    assert "labels" in open(STATIC / "i18n-ja.js", encoding="utf-8").read()


def parse_teaching_of_two(raw: dict[str, Any]) -> TeachingSet:
    """``raw`` with two v1 faces, calm and joy, as a teaching set."""
    from emolink.model.params import V1_PARAMS

    base = {p.name: (p.lo + p.hi) / 2 for p in V1_PARAMS}
    data = dict(raw, face=[{"label": "calm", "at": [0.0, 0.0], **base},
                           {"label": "joy", "at": [1.0, 1.0], **base}])
    return parse_teaching(data, "mine.toml")


def emolink_cmd(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "emolink", *args], capture_output=True,
                          text=True, timeout=60, env={**os.environ, "EMOLINK_SECRET": "s" * 40})


def test_a_class_link_and_a_roster_in_japanese(tmp_path: Path) -> None:
    r = emolink_cmd("token", "--room", "7b", "--class", "30", "--link", "--lang", "ja",
                    "--hub-url", "http://127.0.0.1:9")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("http://127.0.0.1:9/?room=7b&token=ey")
    assert r.stdout.strip().endswith("&lang=ja")
    bad = emolink_cmd("token", "--room", "7b", "--class", "30", "--link", "--lang", "xx")
    assert bad.returncode != 0 and "--lang: no catalog for language 'xx'" in bad.stderr
    names = tmp_path / "names.txt"
    names.write_text("山田 花子\nسارا\n", encoding="utf-8")
    r = emolink_cmd("token", "--room", "7b", "--roster", str(names), "--lang", "ja",
                    "--hub-url", "http://127.0.0.1:9")
    assert r.returncode == 0, r.stderr
    page = (tmp_path / "names.html").read_text(encoding="utf-8")
    assert "<html lang=ja dir=ltr>" in page
    assert "ルーム <bdi>7b</bdi>: 自分のコードを読み取るか、リンクを開いてください" in page
    assert "Room" not in page and page.count("&amp;lang=ja") == 4    # 2 cards: href, text


REASONS = [
    ("refused", "that name is taken: choose another"),
    ("refused", "this class link is full (30 have joined)"),
    ("refused", "this link was opened somewhere else (another tab or device), so this page "
                "stopped"),
    ("refused", "replaced by a newer connection with this token (AUTH)"),
    ("refused", "not allowed: this hub is private and the link's token is missing, expired, or "
                "for another room or role (token expired)"),
    ("refused", "not allowed: this hub is private and the link's token is missing, expired, or "
                "for another room or role (this hub needs a token)"),
    ("refused", "invalid token (AUTH)"), ("refused", "token is for another room (AUTH)"),
    ("refused", "not allowed: ... (the class has ended)"),
    ("refused", "this page speaks a protocol version the hub does not support"),
    ("refused", "the hub refused a field (a room or name over 64 bytes?)"),
    ("refused", "something new"), ("closed", "the class has ended"), ("closed", ""),
    ("backoff", "the hub or the room is full; trying again later"),
    ("backoff", "cannot reach the hub"), ("joined", ""), ("stalled", "link stalled"),
]


def test_the_pages_and_the_windows_turn_a_refusal_into_the_same_sentence() -> None:
    from emolink.i18n import refusal_key

    script = ("import { refusalKey } from './ui.js';"
              f"const cases = {json.dumps(REASONS)};"
              "console.log(JSON.stringify(cases.map(([s, r]) => refusalKey(s, r))));")
    r = subprocess.run(["node", "--input-type=module", "-e", script], capture_output=True,
                       text=True, timeout=30, cwd=STATIC)
    assert r.returncode == 0, r.stderr
    python = [refusal_key(s, reason) for s, reason in REASONS]
    assert json.loads(r.stdout) == python
    assert len(set(python)) == 14 and python[0] == "refusal.name_taken"   # 13 and None


def test_the_pages_pick_the_switch_then_the_link_then_the_browser_then_english() -> None:
    script = ("import { pickLang, known } from './i18n.js';"
              "console.log(JSON.stringify(["
              "pickLang({ stored: 'ar', link: 'ja', preferred: ['en-US'] }),"
              "pickLang({ stored: null, link: 'ja-JP', preferred: ['ar'] }),"
              "pickLang({ stored: 'xx', link: 'zz', preferred: ['fr-FR', 'ar-EG', 'ja'] }),"
              "pickLang({ preferred: ['fr', 'de'] }), known('JA_jp'), known('../x')]));")
    r = subprocess.run(["node", "--input-type=module", "-e", script], capture_output=True,
                       text=True, timeout=30, cwd=STATIC)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == ["ar", "ja", "ar", "en", "ja", None]
