"""The desktop map window in Japanese under Xvfb, its language from the locale (LANG) or
--lang: the face in words, whom it is connected as, a refusal as one plain sentence, the
teaching faces' labels in the paper's words, every character a real glyph of the window's font."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from emolink.aio import LoopThread
from emolink.hub import Hub, HubConfig
from emolink.i18n import translator

from .helpers import xvfb

SECRET = "s" * 40
WINDOW = r"""
import json, sys, time
import pyglet
from emolink.aio import LoopThread
from emolink.model import EmotionModel, load_teaching
from emolink.receiver.labels import text_of, ui_font
from emolink.sender import Sender
from emolink.sender.map_window import HEIGHT, WIDTH, MapState, MapWindow, sender_status

url, token, lang = sys.argv[1], sys.argv[2] or None, sys.argv[3] or None
loop = LoopThread()
sender = Sender(url, "r", "山田 花子", token=token)
loop.call(sender.start)
t0 = time.monotonic()
while sender.state.value not in ("joined", "refused") and time.monotonic() - t0 < 10:
    time.sleep(0.05)
window = pyglet.window.Window(WIDTH, HEIGHT, caption="map")
mw = MapWindow(window, MapState(load_teaching("paper-v2")), EmotionModel.builtin(), sender,
               sender_status(sender, lang), lang)
window.switch_to(); window.dispatch_events(); mw.update(0.0)
first = text_of(mw.status_label)
font = pyglet.font.load(ui_font(), 11)
text = first + "".join(text_of(lab) for lab in mw.teach_labels)
missing = sorted({c for c in text if not c.isspace() and font.face.get_character_index(c) == 0})
print(json.dumps({"status": first, "labels": [text_of(lab) for lab in mw.teach_labels],
                  "font": ui_font(), "missing": missing}))
window.close()
loop.submit(sender.close(), 5.0)
loop.stop()
"""


@pytest.fixture()
def hub_url() -> Iterator[str]:
    loop = LoopThread()

    async def start() -> tuple[object, str]:
        ctx = Hub(HubConfig(host="127.0.0.1", port=0, secret=SECRET)).running()
        hub = await ctx.__aenter__()
        return ctx, str(hub.url)
    ctx, url = loop.submit(start())
    yield url
    loop.submit(ctx.__aexit__(None, None, None))   # type: ignore[attr-defined]
    loop.stop()


def open_map(tmp_path: Path, display: str, url: str, token: str, lang: str,
             env: dict[str, str]) -> dict[str, object]:
    script = tmp_path / "window.py"
    script.write_text(WINDOW, encoding="utf-8")
    r = subprocess.run([sys.executable, str(script), url, token, lang], capture_output=True,
                       text=True, timeout=60, env={**os.environ, "DISPLAY": display, **env})
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])   # type: ignore[no-any-return]


def test_the_desktop_map_speaks_japanese_by_the_locale_and_by_lang(hub_url: str,
                                                                   tmp_path: Path) -> None:
    from emolink.hub.auth import mint_token

    ja = translator("ja")
    token = mint_token(SECRET, "r", "山田 花子", "sender")
    with xvfb("1200x800x24") as display:
        shown = open_map(tmp_path, display, hub_url, token, "",
                         {"LANG": "ja_JP.UTF-8", "LANGUAGE": "", "LC_ALL": ""})
        status = str(shown["status"])
        assert status.startswith("今の気持ち: 無感情  |  山田 花子 として参加中  |  "), status
        assert status.split("  |  ")[2].endswith("人が見ています"), status
        assert shown["labels"] == ["1 幸福", "2 驚き", "3 怒り", "4 悲しみ", "5 無感情"]
        assert shown["missing"] == [], shown          # every character a glyph, not a box
        refused = open_map(tmp_path, display, hub_url, "not-a-token", "ja",
                           {"LANG": "C.UTF-8"})       # --lang beats the locale
        # (The coordinates, last, make way for the sentence in a window this wide.)
        assert refused["status"] == "今の気持ち: 無感情  |  " + ja("state.refused") + ": " + \
            ja("refusal.wrong_link"), refused
        english = open_map(tmp_path, display, hub_url, token, "", {"LANG": "C.UTF-8",
                                                                   "LANGUAGE": ""})
        assert str(english["status"]).startswith(
            "you are showing: neutral  |  connected as 山田 花子  |  "), english


def test_the_desktop_grid_says_its_status_and_an_empty_room_in_japanese(hub_url: str) -> None:
    """The grid window's status line and an empty room's words, headless (GL offscreen)."""
    import pyglet

    from emolink.face.capture import offscreen_window
    from emolink.hub.auth import mint_token
    from emolink.receiver.labels import text_of, ui_font
    from emolink.receiver.viewer import GridView, NetworkThread, _status_fn

    from .helpers import until

    loop = LoopThread()
    window = offscreen_window(640, 360)
    net = NetworkThread(hub_url, "r", token=mint_token(SECRET, "r", "teacher", "viewer")).start()
    try:
        view = GridView(net.receiver.copy_state, lambda: net.receiver.model,
                        _status_fn(net, "7b", "ja"), net.lecture, "ja")
        loop.submit(until(lambda: net.connected, timeout=10, what="the grid joins"))
        for _ in range(20):
            view.frame(0.05, 640, 360)
        status, empty = text_of(view.status_label), view.empty_label.text
        assert status.startswith("7b  |  接続済み  |  0人  |  毎秒"), status
        assert status.endswith("人が見ています"), status
        assert empty == "まだ誰も参加していません"
        font = pyglet.font.load(ui_font(), 11)
        assert all(font.face.get_character_index(c) for c in status + empty if not c.isspace())
    finally:
        net.stop()
        window.close()
        loop.stop()


# -- the desktop mood overview (`emolink view --mood`): the room in words, in the class's language

SAD_AND_HAPPY = [[-0.8, -0.8], [-0.7, -0.75], [-0.75, -0.8], [-0.8, -0.7], [0.8, 0.8],
                 [0.7, 0.75]]     # four sad (the paper's lower left), two happy


def overview_texts(lang: str) -> dict[str, object]:
    """The viewer's overview (``lecture_overview``) of SAD_AND_HAPPY in ``lang``, drawn
    headless three times a second apart with an alert on sadness: its texts and the glyphs
    its font lacks."""
    import time

    import numpy as np
    import pyglet

    from emolink.face.capture import offscreen_window
    from emolink.model import EmotionModel
    from emolink.mood import AlertRule
    from emolink.receiver.labels import text_of, ui_font
    from emolink.receiver.lecture import lecture_overview

    points, stale = np.array(SAD_AND_HAPPY, np.float32), np.zeros(len(SAD_AND_HAPPY), bool)
    window = offscreen_window(460, 600)
    try:
        ov = lecture_overview(2, rules=[AlertRule("sadness", 0.5, 1.0)], lang=lang)
        t0 = time.monotonic()
        for k in range(3):
            ov.draw(points, stale, (0, 0, 460, 600), (460, 600), EmotionModel.builtin(),
                    now=t0 + k * 1.1)
        texts = {"title": text_of(ov.title), "status": text_of(ov.status),
                 "labels": [text_of(lab) for lab in ov.region_labels]}
        # The title, wrapped, ends above the map (its top at 4 px from the panel's).
        _, my, side = ov.map_rect
        texts["title_clear"] = 600 - 4 - ov.title.content_height - (my + side)
        font = pyglet.font.load(ui_font(), 11)
        every = str(texts["title"]) + str(texts["status"]) + "".join(texts["labels"])
        texts["missing"] = sorted({c for c in every if not c.isspace() and
                                   font.face.get_character_index(c) == 0})
        return texts
    finally:
        window.close()


def test_the_desktop_overview_says_the_room_in_words_as_the_web_page() -> None:
    shown = overview_texts("en")
    # The web overview's title (tests/test_web_overview.py), not "mean -0.63, -0.33".
    assert shown["title"] == ("mood  |  6 active, 0 stale  |  most of the class is sad; "
                              "split into two groups: sad and happy"), shown
    assert "mean" not in str(shown["title"]) and "spread" not in str(shown["title"])
    status = str(shown["status"])
    assert re.fullmatch(r"ALERT sadness 67% \(>= 50% for 1 s\) since \d\d:\d\d:\d\d",
                        status), status


def test_the_desktop_overview_speaks_japanese_with_no_english_word() -> None:
    shown = overview_texts("ja")
    assert shown["title"] == ("気持ち  |  活動中6人、反応なし0人  |  クラスの大半が悲しみ。"
                              "2つのグループに分かれています: 悲しみ、幸福"), shown
    status = str(shown["status"])
    assert re.fullmatch(r"アラート 悲しみ 67%（50%以上が1秒、\d{1,2}:\d\d:\d\dから）",
                        status), status
    assert shown["labels"] == ["幸福 2 (33%)", "驚き 0 (0%)", "怒り 0 (0%)", "悲しみ 4 (67%)",
                               "無感情 0 (0%)"], shown
    every = str(shown["title"]) + status + "".join(shown["labels"])  # type: ignore[arg-type]
    assert not re.search("[A-Za-z]", every), every
    assert shown["missing"] == [], shown          # every character a glyph, not a box
    assert float(str(shown["title_clear"])) >= 0, shown   # its three lines over no map


def test_a_large_rooms_members_and_page_in_japanese_names_isolated() -> None:
    from emolink.protocol import Members
    from emolink.receiver.lecture import LectureLink

    link = LectureLink()
    link.chosen = "sadness"
    assert link.members_words("ja") == "悲しみ: 問い合わせ中…"
    names = ("山田 花子", "علي Ali", "Bob")
    link.members = Members(0, 0, 412, tuple(enumerate(names, 1)))
    words = link.members_words("ja")
    fsi, pdi = "\u2068", "\u2069"
    assert words == "悲しみ: " + "、".join(f"{fsi}{n}{pdi}" for n in names) + \
        "（412人中 1〜3、N・P キーで前後へ）", words
    outside = re.sub(f"{fsi}[^{pdi}]*{pdi}", "", words)
    assert not re.search("[A-Za-z]{2,}", outside), outside    # the keys N and P aside
    assert link.members_words("en").endswith(" (1 to 3 of 412; N, P: more)")
    link.pager.set_total(1200, 3)
    page = link.words("ja")
    assert page.startswith("1,200人、反応なし3人  |  1,200人中 1〜"), page
    assert not re.search("[A-Za-z]", page), page
