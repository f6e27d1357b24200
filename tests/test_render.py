"""The face renderer: pure geometry, and real headless frames checked pixel by pixel."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from emolink.face.capture import render_face, render_faces
from emolink.face.geometry import face_geometry, grid_layout, instance_data
from emolink.model import EmotionModel
from emolink.receiver.smoothing import Smoother

MODEL = EmotionModel.builtin("paper")      # the seed's face (v1): tests/test_render_v2.py
POINTS = {"happy": (1, 1), "surprise": (-1, 1), "anger": (1, -1), "sadness": (-1, -1),
          "neutral": (0, 0)}
SIZE = 200


def params(name: str) -> NDArray[np.float32]:
    return MODEL(np.array([POINTS[name]], dtype=np.float32))[0]


# -- pure geometry ---------------------------------------------------------------------------------


def test_geometry_of_the_teaching_faces() -> None:
    g = {n: face_geometry(params(n)[None])[0] for n in POINTS}
    ew, eh, bix, biy, box, boy, my, cx, cy = range(9)
    assert g["happy"][cy] > g["happy"][my] + 0.05          # smile: corners up
    assert g["sadness"][cy] < g["sadness"][my] - 0.05      # frown: corners down
    assert g["anger"][biy] < g["anger"][boy] - 0.05        # brows tilt inward
    assert g["sadness"][biy] > g["sadness"][boy] + 0.05    # worried brows
    assert g["surprise"][eh] > 1.5 * g["neutral"][eh]
    assert abs(g["neutral"][cy] - g["neutral"][my]) < 0.02


def test_instance_records_and_grid_layout() -> None:
    lay = grid_layout(12, 800, 600, label_px=18, top_px=26)
    assert lay.shape == (12, 3)
    r = lay[0, 2]
    assert (lay[:, 0] - r >= 0).all() and (lay[:, 0] + r <= 800).all()
    assert (lay[:, 1] - r >= 18 - 1e-3).all() and (lay[:, 1] + r <= 600 - 26).all()
    d = np.hypot(lay[:, None, 0] - lay[None, :, 0], lay[:, None, 1] - lay[None, :, 1])
    assert d[~np.eye(12, dtype=bool)].min() >= 2 * r        # no two heads overlap
    rec = instance_data(face_geometry(MODEL(np.zeros((12, 2)))), lay, np.linspace(0.4, 1, 12))
    assert rec.shape == (12, 16) and rec.dtype == np.float32
    np.testing.assert_array_equal(rec[:, :3], lay)
    assert grid_layout(0, 100, 100).shape == (0, 3)
    wide = grid_layout(8, 1600, 200)
    assert len(set(wide[:, 1].tolist())) == 1               # one row in a wide window


def test_smoothing_converges_and_never_overshoots() -> None:
    s = Smoother(2, tau=0.08)
    ids = np.array([1, 2])
    s.update(ids, np.zeros((2, 2)), 0.0)
    target = np.array([[1.0, -1.0], [0.5, 0.25]], dtype=np.float32)
    prev = s.shown.copy()
    for _ in range(60):                          # one second at 60 Hz
        cur = s.update(ids, target, 1 / 60).copy()
        assert (np.abs(target - cur) <= np.abs(target - prev) + 1e-7).all()
        assert ((cur - prev) * (target - prev) >= -1e-7).all()     # moves toward the target
        assert (np.sign(target - cur) * np.sign(target) >= 0).all()  # never past it
        prev = cur
    np.testing.assert_allclose(cur, target, atol=1e-4)
    # A newcomer appears where they are; rows follow ids when people leave.
    out = s.update(np.array([2, 7]), np.array([[0.5, 0.25], [-1.0, 1.0]]), 0.0)
    np.testing.assert_allclose(out, [[0.5, 0.25], [-1.0, 1.0]], atol=1e-4)


# -- pixels ----------------------------------------------------------------------------------------


def masks(img: NDArray[np.uint8]) -> dict[str, NDArray[np.bool_]]:
    rgb = img[..., :3].astype(np.float32)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    h, w = r.shape
    yy, xx = np.mgrid[0:h, 0:w]
    inside = np.hypot(xx - w / 2, yy - h / 2) < 0.92 * 0.46 * w
    return {
        "skin": (r > 150) & (g > 0.65 * r) & (b < 0.6 * g),
        "mouth": inside & (r > 60) & (g < 0.35 * r) & (b < 0.45 * r),
        "brow": inside & (r > 40) & (g > 0.38 * r) & (g < 0.72 * r) & (b < 0.45 * r),
        "eye": (np.hypot(xx - w / 2, yy - h / 2) < 0.7 * 0.46 * w) & (r < 70) & (g < 70)
        & (b < 80),
    }


@pytest.fixture(scope="module")
def faces() -> dict[str, NDArray[np.uint8]]:
    return {n: render_face(params(n), SIZE) for n in POINTS}


def mouth_profile(img: NDArray[np.uint8]) -> tuple[float, float]:
    """Mean row of the mouth at its centre column and at its two ends (rows grow downward)."""
    m = masks(img)["mouth"]
    ys, xs = np.nonzero(m)
    assert len(xs) > 30, "no mouth found"
    centre = ys[np.abs(xs - SIZE / 2) < 4].mean()
    ends = ys[(xs < xs.min() + 5) | (xs > xs.max() - 5)].mean()
    return float(centre), float(ends)


def test_happy_mouth_corners_above_centre_sad_below(faces: dict[str, NDArray[np.uint8]]) -> None:
    c, e = mouth_profile(faces["happy"])
    assert e < c - 5
    c, e = mouth_profile(faces["sadness"])
    assert e > c + 5
    c, e = mouth_profile(faces["neutral"])
    assert abs(e - c) < 3


def test_surprise_eyes_taller_than_neutral(faces: dict[str, NDArray[np.uint8]]) -> None:
    def eye_height(img: NDArray[np.uint8]) -> int:
        # The dark run through the right eye's centre, in the eye's own column.
        r = 0.46 * SIZE
        col = masks(img)["eye"][:, int(SIZE / 2 + 0.36 * r)]
        row = int(SIZE / 2 - 0.16 * r)
        assert col[row], "no eye at its centre"
        top, bottom = row, row
        while col[top - 1]:
            top -= 1
        while col[bottom + 1]:
            bottom += 1
        return bottom - top + 1
    assert eye_height(faces["surprise"]) > 1.5 * eye_height(faces["neutral"])


def test_anger_brows_tilt_inward(faces: dict[str, NDArray[np.uint8]]) -> None:
    def right_brow_slope(img: NDArray[np.uint8]) -> float:
        m = masks(img)["brow"]
        m[SIZE // 2:] = False                      # upper half only
        ys, xs = np.nonzero(m & (np.arange(SIZE)[None, :] > SIZE / 2 + 4))
        assert len(xs) > 20, "no brow found"
        return float(np.polyfit(xs, ys, 1)[0])     # rows per column, rows grow downward
    # Right brow: the inner end (smaller x) is lower (larger row) for anger.
    assert right_brow_slope(faces["anger"]) < -0.2
    assert right_brow_slope(faces["sadness"]) > 0.2
    assert abs(right_brow_slope(faces["neutral"])) < 0.1


def test_each_teaching_face_is_distinct(faces: dict[str, NDArray[np.uint8]]) -> None:
    names = list(faces)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            diff = np.abs(faces[a].astype(int) - faces[b].astype(int)).sum(axis=2)
            assert (diff > 60).sum() > 300, (a, b)


def test_grid_of_n_faces_has_n_heads_where_the_layout_says() -> None:
    n, w, h = 13, 640, 360
    lay = grid_layout(n, w, h)
    img = render_faces(MODEL(np.zeros((n, 2))), lay, w, h)
    skin = masks(img)["skin"]
    for x, y, r in lay:
        row, col = int(h - y), int(x)              # layout is GL (y up); image rows go down
        probe = skin[row - int(0.75 * r):row - int(0.55 * r), col - 3:col + 3]
        assert probe.mean() > 0.9, "no head where the layout put one"
    cell_w = lay[1, 0] - lay[0, 0]
    between = skin[int(h - lay[0, 1]), int(lay[0, 0] + cell_w / 2)]
    assert not between
    # Count heads: connected bands of skin along each face row's forehead line.
    rows = sorted(set(int(h - y + 0.65 * r) for _, y, r in lay))
    heads = 0
    for row in {int(h - y - 0.65 * r) for _, y, r in lay}:
        line = skin[row].astype(int)
        heads += int(((line[1:] - line[:-1]) == 1).sum() + line[0])
    assert heads == n and rows


def test_dimmed_stale_face_is_darker() -> None:
    lay = grid_layout(2, 400, 200)
    img = render_faces(MODEL(np.zeros((2, 2))), lay, 400, 200, dim=np.array([1.0, 0.4]))
    lum = img[..., :3].astype(float).mean(axis=2)
    def head_mean(x: float, y: float, r: float) -> float:
        row, col = int(200 - y), int(x)
        k = int(r / 2)
        return float(lum[row - k:row + k, col - k:col + k].mean())
    bright, dim = (head_mean(*lay[i]) for i in range(2))
    assert dim < 0.6 * bright


def test_big_faces_fall_back_to_quads_and_look_the_same() -> None:
    small = render_face(params("happy"), 120)
    big = render_face(params("happy"), 480)        # head radius 220 px: too big for a point
    from PIL import Image
    shrunk = np.asarray(Image.fromarray(big).resize((120, 120), Image.Resampling.BOX))
    assert np.abs(shrunk[..., :3].astype(int) - small[..., :3].astype(int)).mean() < 12


def test_face_command_writes_png(tmp_path: Path) -> None:
    out = tmp_path / "happy.png"
    r = subprocess.run([sys.executable, "-m", "emolink", "face", "1", "1", "--out", str(out),
                        "--size", "96"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    from PIL import Image
    img = np.asarray(Image.open(out).convert("RGBA"))
    assert img.shape == (96, 96, 4) and masks(img)["skin"].mean() > 0.3
    bad = subprocess.run([sys.executable, "-m", "emolink", "face", "1", "--out", str(out)],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1


def test_viewer_shows_joiners_and_drops_leavers() -> None:
    from emolink.face.capture import offscreen_window
    from emolink.receiver.viewer import GridView, NetworkThread
    from emolink.sender import Sender

    from .helpers import BackgroundLoop, running_hub

    bg = BackgroundLoop()
    hub_ctx = running_hub()
    hub = bg.submit(hub_ctx.__aenter__())
    window = offscreen_window(480, 270)
    net = NetworkThread(hub.url, "r").start()
    try:
        view = GridView(net.receiver.copy_state, lambda: net.receiver.model, lambda: "status")

        def frames_until(cond, limit: float = 10.0) -> None:  # type: ignore[no-untyped-def]
            import time
            t0 = time.monotonic()
            while not cond():
                view.frame(1 / 30, 480, 270)
                assert time.monotonic() - t0 < limit, "viewer did not update"
                time.sleep(1 / 30)

        async def join(name: str, x: float, y: float) -> Sender:
            s = Sender(hub.url, "r", name)
            s.start()
            await s.wait_connected()
            s.set_point(x, y)
            return s

        a = bg.submit(join("Aiko", 1, 1))
        frames_until(lambda: view.faces_drawn == 1)
        b = bg.submit(join("Ben", -1, -1))
        frames_until(lambda: view.faces_drawn == 2)
        frames_until(lambda: [lab.text for lab in view.labels] == ["Aiko", "Ben"])
        from emolink.face.renderer import read_pixels
        view.frame(1.0, 480, 270)
        img = read_pixels(480, 270)
        skin = masks(img)["skin"]
        for x, y, r in view.layout:
            assert skin[int(270 - y - 0.6 * r), int(x)]
        bg.submit(a.close())
        frames_until(lambda: view.faces_drawn == 1)
        assert [lab.text for lab in view.labels] == ["Ben"]
        bg.submit(b.close())
    finally:
        net.stop()
        window.close()
        bg.submit(hub_ctx.__aexit__(None, None, None))
        bg.stop()


def test_view_headless_against_a_running_simulation_writes_the_grid(tmp_path: Path) -> None:
    hub = subprocess.Popen([sys.executable, "-m", "emolink", "hub", "--port", "0", "--quiet"],
                           stdout=subprocess.PIPE, text=True)
    try:
        assert hub.stdout is not None
        url = hub.stdout.readline().split()[4]
        sim = subprocess.Popen([sys.executable, "-m", "emolink", "simulate", "--url", url,
                                "--room", "class", "--senders", "6", "--receivers", "1",
                                "--seconds", "6", "--json"], stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
        snap = tmp_path / "grid.png"
        out = subprocess.run([sys.executable, "-m", "emolink", "view", "--url", url, "--room",
                              "class", "--headless", "--seconds", "3", "--snapshot", str(snap),
                              "--size", "640x360"], capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        assert "6 faces" in out.stdout
        from PIL import Image
        img = np.asarray(Image.open(snap).convert("RGBA"))
        assert img.shape == (360, 640, 4)
        lay = grid_layout(6, 640, 360, 18.0, 26)
        skin = masks(img)["skin"]
        for x, y, r in lay:
            assert skin[int(360 - y - 0.6 * r), int(x)]
        sim.wait(30)
    finally:
        hub.terminate()
        hub.wait(10)
