"""The desktop windows say what the hub tells a class (issue 32, items 1, 9 and 10; protocol.md,
NOTICE hub -> client and KICK), as the pages do: the map and the grid viewer show "This class is
recorded by NAME", the link expiring with its advice, a host's notice, to a host who is removed,
and a removed student the one plain sentence of refusal.removed (the Python refusal_key and the
pages' ui.js refusalKey give the same key). Headless GL windows against a real private hub with
tokens from mint_token; the recorder, the host and its KICK are raw connections."""

from __future__ import annotations

import json
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from emolink.aio import LoopThread
from emolink.face.capture import offscreen_window
from emolink.hub import Hub, HubConfig
from emolink.hub.auth import mint_token
from emolink.i18n import refusal_key, translator
from emolink.protocol import ROLE_SEND, ROLE_VIEW, Hello, HelloOptions, HubNotice, Kick, Notice
from emolink.receiver.notices import ClassBoard, notice_lines
from emolink.sender import Sender

from .helpers import member

SECRET = "n" * 40
STATIC = Path(__file__).resolve().parent.parent / "emolink" / "web" / "static"
REMOVED_EN = ("Your teacher removed you from the class. If that was a mistake, ask your teacher "
              "to let you back in, then open your link again.")
FSI, PDI = "\u2068", "\u2069"


@pytest.fixture()
def hub() -> Iterator[tuple[LoopThread, str]]:
    """A private hub (tokens needed; KICK and NOTICE from a host) on a background loop."""
    bg = LoopThread()

    async def start() -> tuple[Any, str]:
        ctx = Hub(HubConfig(host="127.0.0.1", port=0, secret=SECRET)).running()
        h = await ctx.__aenter__()
        return ctx, str(h.url)
    ctx, url = bg.submit(start())
    yield bg, url
    bg.submit(ctx.__aexit__(None, None, None))
    bg.stop()


def token(name: str, role: str, ttl: float = 3600) -> str:
    return mint_token(SECRET, "c", name, role, ttl=ttl)


def raw(bg: LoopThread, url: str, name: str, role: str, roles: int,
        options: HelloOptions | None = None) -> tuple[Any, list[Any]]:
    """A raw connection (a recorder, a host's grid) and the hub's messages to it."""
    return bg.submit(member(url, Hello("c", name, roles, token=token(name, role),
                                       options=options)))


def drive(update: Callable[[], object], cond: Callable[[], bool], limit: float = 15.0) -> None:
    t0 = time.monotonic()
    while not cond():
        update()
        assert time.monotonic() - t0 < limit, "the window did not get there"
        time.sleep(1 / 30)


def amber(image: np.ndarray) -> int:
    r, g, b = (image[..., k].astype(int) for k in range(3))
    return int(((r > 200) & (g > 140) & (g < 230) & (b < 160)).sum())


def test_the_pages_and_the_windows_say_removed_in_one_sentence_in_every_language() -> None:
    cases = [["closed", "removed by the host"], ["refused", "hub refused: removed by the host "
             "(AUTH)"], ["closed", "the class has ended"], ["closed", ""]]
    script = ("import { refusalKey } from './ui.js';"
              "import { WORDS } from './classnotices.js';"
              f"const cases = {json.dumps(cases)};"
              "console.log(JSON.stringify([cases.map(([s, r]) => refusalKey(s, r)), "
              "WORDS.removed]));")
    r = subprocess.run(["node", "--input-type=module", "-e", script], capture_output=True,
                       text=True, timeout=30, cwd=STATIC)
    assert r.returncode == 0, r.stderr
    keys, page_words = json.loads(r.stdout)
    python = [refusal_key(s, reason) for s, reason in cases]
    assert keys == python == ["refusal.removed", "refusal.removed", "refusal.ended",
                              "closed.left"]
    assert translator("en")("refusal.removed") == page_words == REMOVED_EN
    for lang in ("ja", "ar"):
        words = translator(lang)("refusal.removed")
        assert words != REMOVED_EN and words != "refusal.removed", lang
    i18n = (STATIC / "i18n-ja.js").read_text(encoding="utf-8")
    assert translator("ja")("refusal.removed") in i18n      # the pages' catalog, regenerated


def test_the_board_keeps_what_the_hub_said_and_a_window_says_it() -> None:
    t = translator("en")
    b = ClassBoard()
    assert notice_lines(b, "joined", None, t) == []
    for msg in (HubNotice("expiring", "your link expires in 1 minute"),
                HubNotice("recorded", "rec"), HubNotice("notice", "Break at 10"),
                HubNotice("removed", "Aiko"), HubNotice("removed", "Ben"),
                HubNotice("readmitted", "Aiko")):
        assert b.take(msg)
    assert notice_lines(b, "joined", None, t) == [
        "Your link expires in 1 minute: ask your teacher for a new link before then.",
        f"This class is recorded by {FSI}rec{PDI}.",
        f"From your teacher: {FSI}Break at 10{PDI}",
        f"Removed: {FSI}Ben{PDI}"]
    assert b.take(HubNotice("unrecorded", "")) and b.recorded_by is None
    b.welcomed()                              # a new connection: the hub says it again
    assert b.expiring is None and b.removed == ()
    assert notice_lines(b, "closed", "removed by the host", t) == [REMOVED_EN]
    assert notice_lines(b, "closed", "the class has ended", t) == [t("refusal.ended")]
    assert notice_lines(b, "refused", "hub refused: removed by the host (AUTH)",
                        translator("ar")) == [translator("ar")("refusal.removed")]
    assert translator("ja").n("notice.expiring", 5) != t.n("notice.expiring", 5)


def test_the_map_says_recorded_and_expiring_then_removed_in_plain_words(
        hub: tuple[LoopThread, str]) -> None:
    from emolink.face.renderer import read_pixels
    from emolink.model import EmotionModel, load_teaching
    from emolink.sender.map_window import (
        HEIGHT,
        NOTICE_BOX,
        WIDTH,
        MapState,
        MapWindow,
        sender_notices,
        sender_status,
    )

    bg, url = hub
    window = offscreen_window(WIDTH, HEIGHT)
    # A link with under three minutes left: the hub warns at once after WELCOME.
    aiko = Sender(url, "c", "Aiko", token=token("Aiko", "sender", ttl=150))
    x0, top, width = (round(v) for v in NOTICE_BOX)
    box = np.s_[HEIGHT - top:HEIGHT - 30, x0:x0 + width]        # (rows from the top)
    try:
        mw = MapWindow(window, MapState(load_teaching("paper")), EmotionModel.builtin(), aiko,
                       sender_status(aiko), None, sender_notices(aiko))
        mw.update(0.0)
        assert mw.notice_text == "" and amber(read_pixels(WIDTH, HEIGHT)[box]) == 0
        bg.call(aiko.start)
        drive(lambda: mw.update(0.0), lambda: "expires" in mw.notice_text)
        assert mw.notice_text == ("Your link expires in 3 minutes: ask your teacher for a new "
                                  "link before then.")
        bg.submit(aiko.wait_connected(10))
        rec, _ = raw(bg, url, "rec", "viewer", ROLE_VIEW, HelloOptions(records=True))
        drive(lambda: mw.update(0.0), lambda: "recorded" in mw.notice_text)
        assert mw.notice_text.splitlines()[1] == f"This class is recorded by {FSI}rec{PDI}."
        mw.update(0.0)
        assert amber(read_pixels(WIDTH, HEIGHT)[box]) > 200, "the lines are not drawn"
        # The host removes her: the window says what happened and what to do, nothing else.
        host, got = raw(bg, url, "T", "host", ROLE_SEND | ROLE_VIEW)
        assert aiko.welcome is not None
        bg.submit(host.send(Kick(aiko.welcome.participant_id).serialize()))
        drive(lambda: mw.update(0.0), lambda: mw.notice_text == REMOVED_EN)
        assert aiko.state.value == "closed"
        assert sender_status(aiko)() == f"closed: {REMOVED_EN}"    # (the line shows what fits)
        mw.update(0.0)
        assert amber(read_pixels(WIDTH, HEIGHT)[box]) > 200
        bg.submit(rec.close())
        bg.submit(host.close())
    finally:
        window.close()
        bg.submit(aiko.close())


def test_the_grid_viewer_shows_the_class_lines_above_the_faces(
        hub: tuple[LoopThread, str]) -> None:
    from emolink.receiver.viewer import STATUS_PX, GridView, NetworkThread, _notices_fn

    bg, url = hub
    size = (640, 360)
    window = offscreen_window(*size)
    aiko = Sender(url, "c", "Aiko", token=token("Aiko", "sender"))
    bg.call(aiko.start)
    bg.submit(aiko.wait_connected(10))
    aiko.set_point(0.5, 0.5)
    net = NetworkThread(url, "c", name="T", token=token("T", "host")).start()
    view = GridView(net.receiver.copy_state, lambda: net.receiver.model, lambda: "c",
                    net.lecture, None, _notices_fn(net))

    def update() -> None:
        if view.update(1 / 30, *size, connected=net.connected):
            view.draw()
    try:
        drive(update, lambda: view.seat_of("Aiko") is not None)
        assert view.notice_box.text == "" and view.top == STATUS_PX
        y0 = view.seat_of("Aiko")[1]                               # type: ignore[index]
        rec, _ = raw(bg, url, "rec", "viewer", ROLE_VIEW, HelloOptions(records=True))
        host, _ = raw(bg, url, "T2", "host", ROLE_SEND | ROLE_VIEW)
        bg.submit(host.send(Notice("notice", "Break at 10").serialize()))
        drive(update, lambda: "Break" in view.notice_box.text)
        drive(update, lambda: "recorded" in view.notice_box.text)
        assert view.notice_box.text.splitlines() == [
            f"This class is recorded by {FSI}rec{PDI}.",
            f"From your teacher: {FSI}Break at 10{PDI}"]
        # The lines push the grid down: the face sits lower (y up), clear of them.
        drive(update, lambda: view.seat_of("Aiko")[1] < y0)        # type: ignore[index]
        assert view.top == STATUS_PX + 2 * 18
        # The host's grid is told whom a KICK removed.
        assert aiko.welcome is not None
        bg.submit(host.send(Kick(aiko.welcome.participant_id).serialize()))
        drive(update, lambda: "Removed" in view.notice_box.text)
        assert view.notice_box.text.splitlines()[-1] == f"Removed: {FSI}Aiko{PDI}"
        bg.submit(rec.close())
        drive(update, lambda: "recorded" not in view.notice_box.text)
        bg.submit(host.close())
    finally:
        net.stop()
        window.close()
        bg.submit(aiko.close())


def test_a_name_isolated_in_a_sentence_keeps_its_place_and_its_marks_are_not_drawn() -> None:
    from emolink.receiver.scripts import visual

    name = "\u0633\u0627\u0631\u0627"                          # an Arabic name
    # The number after the name belongs to the sentence, not to the name's run.
    assert visual(f"by {FSI}{name}{PDI} 12") == f"by {visual(name)} 12" != visual(f"by {name} 12")
    assert visual(f"by {FSI}Aiko{PDI}.") == "by Aiko."            # no box for FSI or PDI
    assert FSI not in visual(f"{FSI}Aiko{PDI} \u064a\u0633\u062c\u0644")


def test_the_lines_wrap_japanese_between_characters_and_arabic_in_reading_order() -> None:
    window = offscreen_window(320, 200)
    try:
        import pyglet

        from emolink.receiver.labels import LineBox, text_of

        box = LineBox(None, 11, (255, 255, 255, 255), pyglet.graphics.Batch(), 0, 190, 200, 17)
        ja = translator("ja").n("notice.expiring", 5)
        assert box.show([ja]) and box.rows > 1
        rows = [text_of(lab) for lab in box.labels]
        assert "".join(rows) == ja and not any(r.endswith("\u2026") for r in rows), rows
        assert not rows[1].startswith(("。", "、"))
        ar = translator("ar")("refusal.removed")
        rtl = LineBox(None, 11, (255, 255, 255, 255), pyglet.graphics.Batch(), 0, 190, 200, 17,
                      rtl=True)
        rtl.show([ar])
        rows = [text_of(lab) for lab in rtl.labels]
        assert " ".join(rows) == ar and len(rows) > 1            # the sentence's first words first
        assert all(lab.anchor_x == "right" for lab in rtl.labels)
    finally:
        window.close()
