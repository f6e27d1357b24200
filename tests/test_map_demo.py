"""The emotion map (pure state and the real window, headless) and the demo."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from emolink.model import EmotionModel, load_teaching
from emolink.protocol import quantise
from emolink.sender.map_window import MAP_SIZE, MAP_X, MAP_Y, NUDGE, MapState


def test_map_state_pixels_keys_and_clamping() -> None:
    s = MapState(load_teaching("paper"))
    assert s.point == [0.0, 0.0]
    assert s.set_from_pixel(MAP_X + MAP_SIZE, MAP_Y + MAP_SIZE)
    assert s.point == [1.0, 1.0]
    assert s.to_pixel(-1, -1) == (MAP_X, MAP_Y)
    assert not s.set_from_pixel(MAP_X + 3 * MAP_SIZE, MAP_Y) and s.point == [1.0, 1.0]
    assert s.key("_2") and s.point == [-1.0, 1.0]          # surprise
    assert s.key("_4") and s.point == [-1.0, -1.0]         # sadness
    assert not s.key("_9")                                 # no ninth face in this set
    assert s.key("RIGHT") and s.point == pytest.approx([-1 + NUDGE, -1.0])
    assert s.key("DOWN") and s.point == pytest.approx([-1 + NUDGE, -1.0])   # clamped
    assert s.key("SPACE") and s.point == [0.0, 0.0]
    s.key("_1")
    assert s.key("_0") and s.point == [0.0, 0.0]
    assert s.key("NUM_3") and s.point == [1.0, -1.0]       # anger
    assert not s.key("Q")


def test_map_state_third_axis_by_wheel() -> None:
    s = MapState(load_teaching("ekman3d"))
    assert s.point == [0.0, 0.0, 0.0]
    s.wheel(3)
    assert s.point[2] == pytest.approx(0.3)
    s.wheel(100)
    assert s.point[2] == 1.0
    s.key("_4")
    assert s.point == pytest.approx([-0.8, 0.75, -0.55])   # fear, with its own z


def test_map_window_headless_sends_points_and_updates_the_preview() -> None:
    from pyglet.window import key, mouse

    from emolink.face.capture import offscreen_window
    from emolink.face.renderer import read_pixels
    from emolink.receiver import Receiver
    from emolink.sender import Sender
    from emolink.sender.map_window import (
        FACE_R,
        FACE_X,
        FACE_Y,
        HEIGHT,
        WIDTH,
        MapWindow,
        sender_status,
    )

    from .helpers import BackgroundLoop, running_hub, until

    bg = BackgroundLoop()
    hub_ctx = running_hub()
    hub = bg.submit(hub_ctx.__aenter__())
    sender = Sender(hub.url, "r", "me")
    receiver = Receiver(hub.url, "r")
    bg.call(sender.start)
    bg.call(receiver.start)
    window = offscreen_window(WIDTH, HEIGHT)
    try:
        bg.submit(sender.wait_connected())
        bg.submit(receiver.wait_connected())
        mw = MapWindow(window, MapState(load_teaching("paper")), EmotionModel.builtin(), sender,
                       sender_status(sender))

        def preview() -> np.ndarray:
            mw.update(0.0)
            img = read_pixels(WIDTH, HEIGHT)
            return img[HEIGHT - FACE_Y - FACE_R:HEIGHT - FACE_Y + FACE_R,
                       FACE_X - FACE_R:FACE_X + FACE_R, :3].astype(int)

        def seen() -> bytes | None:
            return receiver.table.point_of(sender.participant_id)

        neutral = preview()
        window.dispatch_event("on_mouse_press", MAP_X + MAP_SIZE, MAP_Y + MAP_SIZE,
                              mouse.LEFT, 0)                    # top right: happy
        window.dispatch_events()
        assert sender._latest == (1.0, 1.0)
        happy = preview()
        assert (np.abs(happy - neutral).sum(axis=2) > 60).sum() > 500
        bg.submit(until(lambda: seen() == quantise([1, 1])))
        # Drag across the map: the last drag position is what arrives.
        for i in range(20):
            window.dispatch_event("on_mouse_drag", MAP_X + MAP_SIZE - i * 10, MAP_Y + 10 * i,
                                  -10, 10, mouse.LEFT, 0)
        window.dispatch_events()
        last = mw.state.point
        bg.submit(until(lambda: seen() == quantise(last)))
        window.dispatch_event("on_key_press", key._3, 0)        # anger
        window.dispatch_events()
        bg.submit(until(lambda: seen() == quantise([1, -1])))
        anger = preview()
        assert (np.abs(anger - happy).sum(axis=2) > 60).sum() > 500
        window.dispatch_event("on_key_press", key.SPACE, 0)
        window.dispatch_events()
        bg.submit(until(lambda: seen() == quantise([0, 0])))
        assert np.abs(preview() - neutral).max() < 8
        bg.submit(until(lambda: sender.watchers == 1))
        mw.update(0.0)
        assert "1 watching" in mw.status_label.text
        drawn = mw.draws
        assert not mw.update(0.0) and mw.draws == drawn        # nothing changed: no draw
        window.dispatch_event("on_key_press", key.RIGHT, 0)
        window.dispatch_events()
        assert mw.update(0.0) and mw.draws == drawn + 1        # a nudge: one draw
    finally:
        window.close()
        bg.submit(sender.close())
        bg.submit(receiver.close())
        bg.submit(hub_ctx.__aexit__(None, None, None))
        bg.stop()


@pytest.mark.parametrize("teach", ["paper", "ekman3d"])
def test_map_labels_clear_of_each_other_and_thumbnails_at_the_points(teach: str) -> None:
    from emolink.face.capture import offscreen_window
    from emolink.face.renderer import read_pixels
    from emolink.sender.map_window import HEIGHT, LABEL_BOUNDS, THUMB_R, WIDTH, MapWindow, overlap

    window = offscreen_window(WIDTH, HEIGHT)
    try:
        ts = load_teaching(teach)
        mw = MapWindow(window, MapState(ts), EmotionModel.builtin(teach))
        assert mw.update(0.0)
        img = read_pixels(WIDTH, HEIGHT)[..., :3].astype(int)
        rects = mw.label_rects()
        thumbs = [(x - r, y - r, x + r, y + r) for x, y, r in mw.thumbs]
        x0, y0, x1, y1 = LABEL_BOUNDS
        for i, a in enumerate(rects):
            assert x0 <= a[0] and a[2] <= x1 and y0 <= a[1] and a[3] <= y1, (teach, i, a)
            for b in rects[i + 1:] + thumbs:
                assert overlap(a, b) == 0.0, (teach, ts.labels[i], a, b)
            # Ink in the label's box: the text is drawn where the rectangle says.
            box = img[HEIGHT - int(a[3]):HEIGHT - int(a[1]), int(a[0]):int(a[2])]
            assert (box.max(axis=2) > 180).sum() > 20, ts.labels[i]
        for p, (x, y, r) in zip(ts.points, mw.thumbs, strict=True):
            px, py = mw.state.to_pixel(float(p[0]), float(p[1]))
            assert abs(x - px) <= THUMB_R and abs(y - py) <= THUMB_R
            if not any(p):
                continue                       # neutral sits under the pointer
            r_, g, b = img[HEIGHT - int(y + 0.5 * r), int(x)]           # forehead: skin
            assert r_ > 150 and g > 0.65 * r_ and b < 0.6 * g, (p, (r_, g, b))
    finally:
        window.close()


def test_demo_headless_writes_snapshot_gif_and_converges(tmp_path: Path) -> None:
    from PIL import Image

    from emolink.face.geometry import grid_layout

    out = tmp_path / "demo"
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "emolink", "demo", "--headless", "--participants",
                        "7", "--seconds", "3", "--out", str(out)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert time.monotonic() - t0 < 60
    assert "convergence                            1.0" in r.stdout
    img = np.asarray(Image.open(out / "grid.png").convert("RGB")).astype(int)
    h, w = img.shape[:2]
    for x, y, rad in grid_layout(7, w, h, 18.0, 26):
        px = img[int(h - y - 0.6 * rad), int(x)]
        assert px[0] > 150 and px[1] > 0.65 * px[0] and px[2] < 0.6 * px[1]   # skin
    gif = Image.open(out / "grid.gif")
    assert gif.n_frames >= 5
    frames = []
    for i in (0, gif.n_frames - 1):
        gif.seek(i)
        frames.append(np.asarray(gif.convert("RGB")).astype(int))
    assert np.abs(frames[0] - frames[1]).sum() > 0       # the faces moved


def test_demo_and_map_argument_errors() -> None:
    r = subprocess.run([sys.executable, "-m", "emolink", "demo", "--participants", "0"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = subprocess.run([sys.executable, "-m", "emolink", "map", "--url", "ws://127.0.0.1:9",
                        "--room", "r", "--name", "n"], capture_output=True, text=True,
                       timeout=60, env=env)
    assert r.returncode == 2 and "no display" in r.stderr


def test_demo_headless_runs_without_the_record_and_report_extras(tmp_path: Path) -> None:
    """A plain install has neither mcap nor matplotlib: the demo runs and says so in one line."""
    out = tmp_path / "plain"
    code = ("import sys\n"
            "for m in ('mcap', 'zstandard', 'matplotlib'): sys.modules[m] = None\n"
            "from emolink.cli import main\n"
            f"sys.exit(main(['demo', '--headless', '--participants', '3', '--seconds', '2', "
            f"'--out', {str(out)!r}]))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = [ln for ln in r.stdout.splitlines() if "not writing" in ln]
    assert lines == ["not writing the recording and its report: pip install "
                     "'emolink[record,report]' adds it"], r.stdout
    assert (out / "grid.png").exists() and not (out / "demo.mcap").exists()
    assert "convergence                            1.0" in r.stdout
