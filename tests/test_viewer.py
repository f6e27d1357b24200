"""The grid viewer's behaviour on real frames (headless GL, a real hub on 127.0.0.1 port 0):
draws only on change, seats by name across a hub restart, names fit, CJK glyphs, status fits."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from emolink.aio import LoopThread
from emolink.face.capture import offscreen_window
from emolink.hub import Hub, HubConfig
from emolink.receiver.viewer import GridView, NetworkThread
from emolink.sender import Sender

from .helpers import until, xvfb

W, H = 640, 360


@pytest.fixture()
def loop() -> Iterator[LoopThread]:
    bg = LoopThread()
    yield bg
    bg.stop()


class HubOnLoop:
    """A hub on the background loop that can be stopped and started again on the same port."""

    def __init__(self, bg: LoopThread) -> None:
        self.bg, self.port, self._ctx = bg, 0, None

    def start(self) -> str:
        async def go() -> str:
            self._ctx = Hub(HubConfig(host="127.0.0.1", port=self.port)).running()
            hub = await self._ctx.__aenter__()
            self.port = int(hub.url.rsplit(":", 1)[1])
            return str(hub.url)
        return self.bg.submit(go())

    def stop(self) -> None:
        if self._ctx is not None:
            self.bg.submit(self._ctx.__aexit__(None, None, None))
            self._ctx = None


def join(bg: LoopThread, url: str, name: str, x: float, y: float) -> Sender:
    async def go() -> Sender:
        s = Sender(url, "r", name)
        s.start()
        await s.wait_connected(10)
        s.set_point(x, y)
        return s
    return bg.submit(go())


def run_until(view: GridView, cond: Callable[[], bool], net: NetworkThread,
              limit: float = 15.0, size: tuple[int, int] = (W, H)) -> None:
    """Drive the view like the window's clock does (update, draw if it says so) until cond."""
    t0 = time.monotonic()
    while not cond():
        if view.update(1 / 60, *size, connected=net.connected):
            view.draw()
        assert time.monotonic() - t0 < limit, "the viewer did not get there"
        time.sleep(1 / 60)


def ticks(view: GridView, net: NetworkThread, seconds: float,
          size: tuple[int, int] = (W, H)) -> int:
    """Tick at 60 Hz for ``seconds``; return how many frames were drawn."""
    before = view.draws
    for _ in range(int(seconds * 60)):
        if view.update(1 / 60, *size, connected=net.connected):
            view.draw()
        time.sleep(1 / 60)
    return view.draws - before


def test_a_still_room_is_not_redrawn_and_a_move_is(loop: LoopThread) -> None:
    hub = HubOnLoop(loop)
    url = hub.start()
    window = offscreen_window(W, H)
    net = NetworkThread(url, "r").start()
    senders = [join(loop, url, n, 0.5, -0.5) for n in ("Aiko", "Ben", "Chloe", "Dmitri", "Emeka")]
    try:
        view = GridView(net.receiver.copy_state, lambda: net.receiver.model, lambda: "status")
        run_until(view, lambda: view.faces_drawn == 5, net)
        ticks(view, net, 1.0)                          # smoothing settles
        assert ticks(view, net, 2.0) == 0              # 120 ticks of a still room: no draw
        senders[0].set_point(-1, 1)
        moving = ticks(view, net, 1.0)
        assert moving >= 5                             # the glide is drawn, frame by frame
        assert moving <= 60
        assert ticks(view, net, 1.0) == 0              # and then it rests again
        view.invalidate()                              # an expose or resize: one draw
        assert ticks(view, net, 0.5) == 1
    finally:
        for s in senders:
            loop.submit(s.close())
        net.stop()
        window.close()
        hub.stop()


def test_seats_sorted_by_name_and_stable_across_a_hub_restart(loop: LoopThread) -> None:
    hub = HubOnLoop(loop)
    url = hub.start()
    window = offscreen_window(W, H)
    net = NetworkThread(url, "r").start()
    names = ["Zoe", "Aiko", "Mateo", "Ben"]           # join order is not name order
    senders = [join(loop, url, n, 0, 0) for n in names]
    try:
        view = GridView(net.receiver.copy_state, lambda: net.receiver.model, lambda: "status")
        run_until(view, lambda: view.faces_drawn == 4, net)
        assert [lab.text for lab in view.labels] == sorted(names)
        seats = {n: view.seat_of(n) for n in names}
        for s in senders:
            loop.submit(s.close())
        hub.stop()
        hub.start()                                    # a new epoch, on the same port
        senders = [join(loop, url, n, 0, 0) for n in reversed(names)]   # new ids, new order
        run_until(view, lambda: net.receiver.epoch_changes == 1 and view.faces_drawn == 4, net,
                  limit=30)
        assert [lab.text for lab in view.labels] == sorted(names)
        assert {n: view.seat_of(n) for n in names} == seats
    finally:
        for s in senders:
            loop.submit(s.close())
        net.stop()
        window.close()
        hub.stop()


def test_long_names_fit_their_cell_and_cjk_names_have_glyphs(loop: LoopThread) -> None:
    from emolink.face.renderer import read_pixels
    from emolink.receiver.labels import ui_font

    assert ui_font() == "Noto Sans CJK JP", "fonts-noto-cjk is installed on this machine"
    hub = HubOnLoop(loop)
    url = hub.start()
    window = offscreen_window(W, H)
    net = NetworkThread(url, "r").start()
    long_name = "Maximiliana Wilhelmina Konstantinopoulou-Featherstonehaugh"
    senders = [join(loop, url, n, 0, 0) for n in (long_name, "愛", "子", "Ben")]
    try:
        view = GridView(net.receiver.copy_state, lambda: net.receiver.model, lambda: "status")
        run_until(view, lambda: view.faces_drawn == 4, net)
        view.frame(1.0, W, H)
        cols = int(np.count_nonzero(view.layout[:, 1] == view.layout[0, 1]))
        cell = W / cols
        texts = [lab.text for lab in view.labels]
        i = next(k for k, t in enumerate(texts) if t.startswith("Max"))
        assert texts[i].endswith("\u2026") and len(texts[i]) < len(long_name)
        for lab in view.labels:
            assert lab.content_width <= cell - 6, lab.text
        img = read_pixels(W, H)[..., :3].astype(int)

        def ink(text: str) -> np.ndarray:
            lab = view.labels[texts.index(text)]
            x0 = int(lab.x - lab.content_width / 2)
            y1 = int(lab.y)
            box = img[H - y1:H - y1 + int(lab.content_height),
                      x0:x0 + int(lab.content_width)]
            return (box.max(axis=2) > 150)

        a, b = ink("愛"), ink("子")
        assert a.sum() > 20 and b.sum() > 20                  # something is drawn for each
        # Two different kanji as real glyphs differ; as missing-glyph boxes they would match.
        h, w = min(a.shape[0], b.shape[0]), min(a.shape[1], b.shape[1])
        assert (a[:h, :w] != b[:h, :w]).sum() > 10
    finally:
        for s in senders:
            loop.submit(s.close())
        net.stop()
        window.close()
        hub.stop()


def test_status_line_fits_a_narrow_window(loop: LoopThread) -> None:
    hub = HubOnLoop(loop)
    url = hub.start()
    window = offscreen_window(W, H)
    net = NetworkThread(url, "r").start()
    status = ("class-7b  |  connected  |  12 participants  |  3 updates/s  |  2 watching")
    try:
        view = GridView(net.receiver.copy_state, lambda: net.receiver.model, lambda: status)
        loop.submit(until(lambda: net.connected, timeout=10))
        for width in (900, 300, 160, 60):
            view.frame(1 / 60, width, H, connected=True)
            text = view.status_label.text
            assert view.status_label.content_width <= width - 16, (width, text)
            assert text[:2] == "cl", text
        view.frame(1 / 60, 900, H)
        assert view.status_label.text == status            # wide enough: all of it
        view.frame(1 / 60, 300, H)
        assert view.status_label.text.count("|") < status.count("|")   # whole parts dropped
        assert "…" not in view.status_label.text
        view.frame(1 / 60, 60, H)
        assert view.status_label.text.endswith("…")          # only then is a part cut
    finally:
        net.stop()
        window.close()
        hub.stop()


def test_both_windows_say_why_they_are_not_connected(loop: LoopThread) -> None:
    from emolink.model import EmotionModel, load_teaching
    from emolink.reconnect import ClientState
    from emolink.sender.map_window import HEIGHT, WIDTH, MapState, MapWindow, sender_status

    async def start_hub() -> tuple[object, str]:
        ctx = Hub(HubConfig(host="127.0.0.1", port=0, secret="s" * 40)).running()
        hub = await ctx.__aenter__()
        return ctx, str(hub.url)
    ctx, url = loop.submit(start_hub())
    window = offscreen_window(W, H)
    net = NetworkThread(url, "r", token="not-a-token").start()
    sender = Sender(url, "r", "me", token="not-a-token")
    loop.call(sender.start)
    map_window = offscreen_window(WIDTH, HEIGHT)
    try:
        view = GridView(net.receiver.copy_state, lambda: net.receiver.model,
                        _status(net))
        run_until(view, lambda: "refused" in view.status_label.text, net)
        assert "AUTH" in view.status_label.text, view.status_label.text
        assert net.receiver.state is ClientState.REFUSED
        mw = MapWindow(map_window, MapState(load_teaching("paper")), EmotionModel.builtin(),
                       sender, sender_status(sender))
        loop.submit(until(lambda: sender.state is ClientState.REFUSED, timeout=10))
        mw.update(0.0)
        # The map is a student's: one plain sentence with its advice, no AUTH or token.
        assert "not joined: This link is not for this class" in mw.status_label.text, \
            mw.status_label.text
    finally:
        loop.submit(sender.close())
        net.stop()
        map_window.close()
        window.close()
        loop.submit(ctx.__aexit__(None, None, None))  # type: ignore[attr-defined]


def _status(net: NetworkThread) -> Callable[[], str]:
    from emolink.receiver.viewer import _status_fn

    return _status_fn(net, "r")


WINDOW_SCRIPT = """
import sys, time
import pyglet
import emolink.receiver.moodpanel as ov
from emolink.mood import AlertRule
from emolink.receiver.viewer import open_grid_window

made = []
real = ov.make_overview
def make(rules=None, dims=2):
    o = real([AlertRule("sadness", 0.5, 4.0)], dims)
    made.append(o)
    return o
ov.make_overview = make
window, net = open_grid_window(sys.argv[1], "r", mood=True)
t0 = time.monotonic()
while time.monotonic() - t0 < float(sys.argv[2]):
    pyglet.clock.tick()
    window.dispatch_events()
    time.sleep(0.01)
events = made[0].tracker.monitor.events
print("alerts", len(events), "status", made[0].status.text)
net.stop()
"""


def test_the_desktop_mood_alert_fires_in_a_still_room(loop: LoopThread, tmp_path: Path) -> None:
    """The grid window draws only on change; its overview's tracker must still run, or an
    alert whose hold ends while nobody moves never fires (the web page feeds it on a timer)."""
    import os
    import subprocess
    import sys

    hub = HubOnLoop(loop)
    url = hub.start()
    senders = [join(loop, url, n, -0.8, -0.7) for n in ("Aiko", "Ben")]
    with xvfb("1400x800x24") as display:
        (tmp_path / "window.py").write_text(WINDOW_SCRIPT)
        r = subprocess.run([sys.executable, str(tmp_path / "window.py"), url, "7"],
                           capture_output=True, text=True, timeout=60,
                           env={**os.environ, "DISPLAY": display})
        assert r.returncode == 0, r.stderr
        assert "alerts 1" in r.stdout and "ALERT sadness 100%" in r.stdout, r.stdout
        for s in senders:
            loop.submit(s.close())
        hub.stop()


# -- issue 32, item 13: the overview beside the grid, names in every script, signals ----------

def test_the_overview_reflows_the_grid_beside_it_instead_of_over_it(loop: LoopThread,
                                                                      tmp_path: Path) -> None:
    from emolink.face.capture import save_png
    from emolink.face.renderer import read_pixels
    from emolink.receiver.moodpanel import draw_panel, make_overview, panel_rect

    w, h = 1280, 720
    hub = HubOnLoop(loop)
    url = hub.start()
    window = offscreen_window(w, h)
    net = NetworkThread(url, "r").start()
    senders = [join(loop, url, n, 0.8, 0.6) for n in ("Aiko", "Ben", "Chloé", "Dev", "Eli")]
    try:
        view = GridView(net.receiver.copy_state, lambda: net.receiver.model, lambda: "r")
        run_until(view, lambda: view.faces_drawn == 5, net, size=(w, h))
        right = panel_rect(w, h)[2]
        view.update(1.0, w, h, connected=True, right=right)
        view.draw()
        grid_only = read_pixels(w, h)[..., :3].astype(int)
        # Every face and name sits left of the panel: nothing of the grid is under it.
        assert (view.layout[:, 0] + view.layout[:, 2] <= w - right).all(), view.layout
        assert all(lab.x + lab.content_width / 2 <= w - right for lab in view.labels)
        assert grid_only[:, w - right:].max() < 60          # the panel's side is empty
        faces = (grid_only[:, : w - right].max(axis=2) > 150).mean(axis=0)
        assert faces.sum() > 0
        draw_panel(make_overview(), net.receiver, w, h)
        frame = read_pixels(w, h)
        save_png(frame, str(tmp_path / "grid-with-overview.png"))
        # The five faces are as they were, the panel drawn beside them.
        np.testing.assert_array_equal(frame[:, : w - right, :3], grid_only[:, : w - right])
        # Without the panel the grid takes the whole width again.
        view.update(1.0, w, h, connected=True)
        assert view.layout[:, 0].max() + view.layout[:, 2].max() > w - right
    finally:
        for s in senders:
            loop.submit(s.close())
        net.stop()
        window.close()
        hub.stop()


def test_names_in_arabic_hebrew_and_thai_are_drawn_not_boxes(loop: LoopThread,
                                                            tmp_path: Path) -> None:
    import pyglet

    from emolink.face.capture import save_png
    from emolink.face.renderer import read_pixels
    from emolink.receiver.labels import text_of
    from emolink.receiver.scripts import font_for

    assert font_for("arabic", None) == "Noto Sans Arabic", "scripts/test installs fonts-noto-core"
    w, h = 900, 360
    hub = HubOnLoop(loop)
    url = hub.start()
    window = offscreen_window(w, h)
    net = NetworkThread(url, "r").start()
    names = ("سارا أحمد", "שרה", "สมชาย", "山田 花子", "Aiko")
    senders = [join(loop, url, n, 0, 0) for n in names]
    try:
        view = GridView(net.receiver.copy_state, lambda: net.receiver.model, lambda: "r")
        run_until(view, lambda: view.faces_drawn == len(names), net, size=(w, h))
        view.frame(1.0, w, h)
        save_png(read_pixels(w, h), str(tmp_path / "scripts.png"))
        img = read_pixels(w, h)[..., :3].astype(int)
        by_name = {text_of(lab): lab for lab in view.labels}
        assert set(by_name) == set(names)
        for name, font in (("سارا أحمد", "Noto Sans Arabic"), ("שרה", "Noto Sans Hebrew"),
                           ("สมชาย", "Noto Sans Thai"), ("山田 花子", "Noto Sans CJK JP")):
            doc = by_name[name].document
            assert doc.get_style("font_name", 0) == font, (name, doc.get_style("font_name", 0))

        def ink(lab: object) -> np.ndarray:
            x0 = int(lab.x - lab.content_width / 2)           # type: ignore[attr-defined]
            y1 = int(lab.y)                                   # type: ignore[attr-defined]
            box = img[h - y1:h - y1 + int(lab.content_height),  # type: ignore[attr-defined]
                      x0:x0 + int(lab.content_width)]           # type: ignore[attr-defined]
            return box.max(axis=2) > 150
        # In the one UI font every Arabic letter is the missing glyph (index 0, a box); in the
        # run's font each one has its own.
        shown = by_name["سارا أحمد"].document.text.replace(" ", "")
        cjk = pyglet.font.load("Noto Sans CJK JP", 14)
        arabic_font = pyglet.font.load("Noto Sans Arabic", 14)
        assert all(cjk.face.get_character_index(c) == 0 for c in shown)
        assert all(arabic_font.face.get_character_index(c) != 0 for c in shown)
        assert ink(by_name["سارا أحمد"]).sum() > 40 and ink(by_name["שרה"]).sum() > 20
        # Joined and right to left: the display order is the shaped word, reversed.
        assert shown == "\ufeaa\ufee4\ufea3\ufe83\ufe8d\ufead\ufe8e\ufeb3"
    finally:
        for s in senders:
            loop.submit(s.close())
        net.stop()
        window.close()
        hub.stop()


def test_the_desktop_map_says_who_it_is_connected_as_and_the_face_in_words(
        loop: LoopThread) -> None:
    from pyglet.window import key

    from emolink.model import EmotionModel, load_teaching
    from emolink.receiver.labels import text_of
    from emolink.sender.map_window import HEIGHT, WIDTH, MapState, MapWindow, sender_status

    hub = HubOnLoop(loop)
    url = hub.start()
    window = offscreen_window(WIDTH, HEIGHT)
    sender = join(loop, url, "سارا", 0, 0)
    try:
        mw = MapWindow(window, MapState(load_teaching("paper")), EmotionModel.builtin(), sender,
                       sender_status(sender))
        mw.update(0.0)
        text = text_of(mw.status_label)
        assert text.startswith("you are showing: neutral  |  connected as سارا  |  "), text
        assert "#" not in text
        first = mw.state.teaching.labels[0]
        window.dispatch_event("on_key_press", key._1, 0)
        window.dispatch_events()
        mw.update(0.0)
        assert text_of(mw.status_label).startswith(f"you are showing: {first}  |"), \
            text_of(mw.status_label)
    finally:
        window.close()
        loop.submit(sender.close())
        hub.stop()


def test_visual_order_and_joined_forms() -> None:
    from emolink.receiver.scripts import runs, shape_arabic, visual

    assert shape_arabic("سلام") == "\ufeb3\ufefc\ufee1"          # initial, lam-alef, isolated
    assert visual("سارا أحمد") == "\ufeaa\ufee4\ufea3\ufe83 \ufe8d\ufead\ufe8e\ufeb3"
    assert visual("Aiko") == "Aiko" and visual("山田 花子") == "山田 花子"
    assert visual("שרה") == "הרש"                                  # Hebrew: reversed, no forms
    assert visual("Aiko (שרה)") == "Aiko (הרש)"                   # brackets kept in LTR
    assert visual("שרה 12") == "12 הרש"                            # digits stay left to right
    assert [s for _, s in runs("Aiko שרה")] == [None, "hebrew"]
