"""The v2 face: its geometry, its cues read back from the pixels, the same picture from every
renderer (desktop GL, numpy, WebGL on the page and in a worker, canvas 2D, drawFace and
<emolink-face>), and its legibility at 24 and 48 px measured from the pixels.

Tolerances, in levels of 0..255 per channel, against the desktop shader's picture of the same
records: the numpy rasteriser and WebGL (the same arithmetic) a mean difference <= 1.5 and 99.5%
of pixels within 32 (they differ only along anti-aliased edges; <= 2.5 where the page runs the
model itself, in float64); canvas 2D (paths, the browser's own anti-aliasing) a mean <= 6, 97%
of pixels within 48, and its ink (every dark feature) the same pixels as the shader's:
intersection over union >= 0.85.
"""

from __future__ import annotations

import asyncio
import base64
import re
from io import BytesIO
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray
from PIL import Image

from emolink.face.capture import render_faces
from emolink.face.geometry import (
    EYE_X,
    EYE_Y,
    V2_BROW_X,
    V2_COLUMNS,
    V2_MOUTH_Y,
    face_geometry,
    instance_data,
)
from emolink.face.raster import raster_faces
from emolink.face.shader_v2 import V2_GLSL
from emolink.model import V1_PARAMS, V2_PARAMS, EmotionModel, load_teaching

from .legibility import measure, v1_features, v2_features

ROOT = Path(__file__).resolve().parent.parent
IMG = NDArray[np.uint8]
SETS = ("paper-v2", "ekman3d")


def teaching_rows(name: str) -> tuple[tuple[str, ...], NDArray[np.float32]]:
    ts = load_teaching(name)
    return ts.labels, EmotionModel.builtin(name)(ts.points)


def strip(rows: NDArray[np.floating], size: int, gap: int = 4) -> tuple[NDArray[np.float32],
                                                                        int, int]:
    """A layout of faces side by side at ``size`` px, and the image's width and height."""
    n = len(rows)
    w, h = n * (size + gap), size + gap
    lay = np.array([[i * (size + gap) + gap / 2 + size / 2, h / 2, size * 0.46]
                    for i in range(n)], np.float32)
    return lay, w, h


def gl(rows: NDArray[np.floating], size: int) -> tuple[IMG, NDArray[np.float32]]:
    lay, w, h = strip(rows, size)
    return render_faces(rows, lay, w, h)[..., :3], lay


def agree(a: IMG, b: IMG, mean: float, within: int, share: float) -> tuple[float, float]:
    d = np.abs(a.astype(np.int32) - b.astype(np.int32)).max(axis=-1)
    m, s = float(d.mean()), float((d <= within).mean())
    assert m <= mean and s >= share, (m, s)
    return m, s


def ink(img: IMG) -> NDArray[np.bool_]:
    """The v2 face's dark features: pixels much darker than its skin, inside a head (the
    background is dark too: a pixel counts if skin lies on both sides of it, left and right,
    within a head radius)."""
    luma = img.astype(np.float32) @ np.array([0.299, 0.587, 0.114], np.float32)
    dark, skin = luma < 120, luma > 150
    left = np.maximum.accumulate(skin, axis=1)
    right = np.maximum.accumulate(skin[:, ::-1], axis=1)[:, ::-1]
    return dark & left & right


# -- geometry --------------------------------------------------------------------------------------


def test_the_js_shader_is_the_python_shader_character_for_character() -> None:
    text = (ROOT / "emolink/web/static/renderer.js").read_text()
    js = text.split("export const V2_GLSL = `", 1)[1].split("`;", 1)[0]
    assert js == V2_GLSL
    assert "${V2_GLSL}" in text.split("const FRAGMENT = `", 1)[1]      # and the page's uses it


def test_v2_rows_make_v2_records_clamped_to_what_they_show() -> None:
    rest = np.array([[p.rest for p in V2_PARAMS]], np.float32)
    g = face_geometry(rest)
    assert g.shape == (1, len(V2_COLUMNS)) == (1, 12)
    odd = rest.copy()
    names = [p.name for p in V2_PARAMS]
    for name, value in (("upper_lid", 1.4), ("mouth_open", -0.15), ("nose_wrinkle", -0.5),
                        ("lower_lid", -2.0), ("lid_angle", 45.0)):
        odd[0, names.index(name)] = value
    go = face_geometry(odd)[0]
    assert go[V2_COLUMNS.index("upper_lid")] == 1.0          # past the oval's top: the top
    assert go[V2_COLUMNS.index("mouth_open")] == 0.0         # below closed: closed
    assert go[V2_COLUMNS.index("nose_wrinkle")] == 0.0
    assert go[V2_COLUMNS.index("lower_lid")] == -1.0
    assert go[V2_COLUMNS.index("lid_slope")] == pytest.approx(np.tan(np.radians(30.0)))
    rec = instance_data(g, np.array([[10, 20, 30]], np.float32), 0.4)
    assert rec.shape == (1, 16) and rec[0, 3] == pytest.approx(-0.4)       # v2: negative
    assert instance_data(g, np.array([[10, 20, 30]], np.float32), 0.0)[0, 3] < 0
    v1 = instance_data(face_geometry(np.zeros((1, 6), np.float32)),
                       np.array([[10, 20, 30]], np.float32), 0.4)
    assert v1[0, 3] == pytest.approx(0.4)
    with pytest.raises(ValueError, match="rows of 6"):
        face_geometry(np.zeros((1, 7), np.float32))


# -- pixels ----------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def faces() -> dict[str, IMG]:
    """Every v2 teaching face at 128 px, from the desktop shader, by label (ekman3d's under
    its own labels, the paper-v2 ones under theirs)."""
    out = {}
    for name in SETS:
        labels, rows = teaching_rows(name)
        img, lay = gl(rows, 128)
        for i, label in enumerate(labels):
            x0 = int(lay[i, 0] - 64)
            out[f"{name}:{label}"] = img[2:130, x0:x0 + 128]
    return out


def box(mask: NDArray[np.bool_]) -> tuple[int, int, int, int]:
    ys, xs = np.nonzero(mask)
    assert len(xs) > 0, "nothing there"
    return int(xs.min()), int(xs.max()), int(ys.min()), int(ys.max())


R = 128 * 0.46          # head radius of the fixture's faces, px


def at(fx: float, fy: float) -> tuple[int, int]:
    """Pixel (column, row) of face point (fx, fy) head radii in a fixture face."""
    return int(64 + fx * R), int(64 - fy * R)


def region(img: IMG, x0: float, x1: float, y0: float, y1: float) -> NDArray[np.bool_]:
    """The ink inside a rectangle of face coordinates (head radii, y up)."""
    m = np.zeros(img.shape[:2], bool)
    c0, r1 = at(x0, y0)
    c1, r0 = at(x1, y1)
    m[r0:r1 + 1, c0:c1 + 1] = True
    return ink(img) & m


def opening(img: IMG) -> NDArray[np.bool_]:
    """The mouth's dark red opening (not the brown outline)."""
    rgb = img.astype(np.int32)
    return (rgb[..., 0] > 3 * rgb[..., 1]) & (rgb[..., 0] > 60) \
        & region(img, -0.6, 0.6, -0.95, -0.15)


def mouth_shape(img: IMG) -> tuple[float, float, float]:
    """Mouth ink: the rows of its top edge at the centre and at the corners, and its width."""
    m = region(img, -0.6, 0.6, -0.95, -0.2)
    x0, x1, _, _ = box(m)
    cols = np.nonzero(m.any(axis=0))[0]
    top = [int(np.nonzero(m[:, c])[0].min()) for c in cols]
    centre = float(np.mean([t for c, t in zip(cols, top, strict=True) if abs(c - 64) <= 2]))
    ends = float(np.mean([t for c, t in zip(cols, top, strict=True)
                          if c <= x0 + 2 or c >= x1 - 2]))
    return centre, ends, float(x1 - x0 + 1)


def brow_rows(img: IMG) -> tuple[float, float]:
    """Mean row of the right brow's ink at its inner and its outer end (rows grow down)."""
    m = region(img, V2_BROW_X - 0.25, V2_BROW_X + 0.25, EYE_Y + 0.2, 0.95)
    cols = np.nonzero(m.any(axis=0))[0]
    inner = [np.nonzero(m[:, c])[0].mean() for c in cols[:4]]
    outer = [np.nonzero(m[:, c])[0].mean() for c in cols[-4:]]
    return float(np.mean(inner)), float(np.mean(outer))


def eye_box(img: IMG) -> tuple[int, int, int, int]:
    """The right eye's ink: what joins the ink nearest its centre (never a brow, apart)."""
    m = ink(img)
    c, r = at(EYE_X, EYE_Y)
    ys, xs = np.nonzero(m[r - 12:r + 13, c - 12:c + 13])
    k = int(np.argmin((ys - 12) ** 2 + (xs - 12) ** 2))
    seen = np.zeros_like(m)
    todo = [(r - 12 + int(ys[k]), c - 12 + int(xs[k]))]
    while todo:
        y, x = todo.pop()
        if 0 <= y < m.shape[0] and 0 <= x < m.shape[1] and m[y, x] and not seen[y, x]:
            seen[y, x] = True
            todo += [(y + 1, x), (y - 1, x), (y, x + 1), (y, x - 1)]
    return box(seen)


def test_the_cue_of_each_teaching_face_reads_from_its_pixels(faces: dict[str, IMG]) -> None:
    f = {k.split(":")[1] if k.startswith("paper-v2") else k: v for k, v in faces.items()}
    # Mouth opening (AU 25-27): a dark opening for happy, surprise, fear; none when calm.
    def thickness(img: IMG) -> int:          # the mouth's ink down its centre column
        return int(region(img, -0.02, 0.02, -0.95, -0.2).sum())
    for label in ("happy", "surprise", "ekman3d:fear"):
        assert opening(f[label]).sum() > 25, label
        assert thickness(f[label]) >= 2 * thickness(f["neutral"]), label
    for label in ("neutral", "sadness", "anger"):
        assert opening(f[label]).sum() < 10, label
    # Surprise's opening is round, fear's stretched wide (AU 20), happy's a wide laugh.
    for label, lo, hi in (("surprise", 0.7, 1.4), ("ekman3d:fear", 2.5, 9.0),
                          ("happy", 1.8, 9.0)):
        x0, x1, y0, y1 = box(opening(f[label]))
        assert lo <= (x1 - x0 + 1) / (y1 - y0 + 1) <= hi, label
    # Curvature (AU 12 / 15): the corners above the centre for happy, below for sadness,
    # anger and disgust; a flat line for neutral.
    centre, ends, _ = mouth_shape(f["happy"])
    assert ends < centre - 6
    for label in ("sadness", "anger", "ekman3d:disgust"):
        centre, ends, _ = mouth_shape(f[label])
        assert ends > centre + 3, label
    centre, ends, _ = mouth_shape(f["neutral"])
    assert abs(ends - centre) <= 1.5
    # Brows (AU 1, 2, 4): anger's inner ends down, sadness's and fear's up; surprise's both
    # ends high above neutral's.
    inner, outer = brow_rows(f["anger"])
    assert inner > outer + 6
    for label in ("sadness", "ekman3d:fear"):
        inner, outer = brow_rows(f[label])
        assert inner < outer - 2, label
    assert max(brow_rows(f["surprise"])) < min(brow_rows(f["neutral"])) - 5
    # Lids (AU 5, 6, 7, 43): surprise's and fear's eyes taller than neutral's, sadness's
    # upper lid lower, happy's lower lid pushed up into a crescent, anger's narrowed.
    height = {k: eye_box(f[k])[3] - eye_box(f[k])[2] for k in
              ("neutral", "surprise", "ekman3d:fear", "sadness", "happy", "anger")}
    assert height["surprise"] > 1.3 * height["neutral"]
    assert height["ekman3d:fear"] > 1.2 * height["neutral"]
    assert eye_box(f["sadness"])[2] > eye_box(f["neutral"])[2] + 2          # top lower
    assert eye_box(f["happy"])[3] < eye_box(f["neutral"])[3] - 2            # bottom higher
    assert height["anger"] < height["neutral"]
    # Disgust's nose wrinkle (AU 9): ink at the nose root, which no other face has.
    for key, img in faces.items():
        wrinkled = region(img, -0.12, 0.12, -0.06, 0.12).sum()
        assert (wrinkled > 15) == key.endswith("disgust"), key
    # And the upper lip raised (AU 10): the top of disgust's mouth above its lip line's centre.
    x0, x1, y0, y1 = box(region(f["ekman3d:disgust"], -0.6, 0.6, -0.95, -0.2))
    assert y0 < at(0, V2_MOUTH_Y)[1] - 5


def test_fear_and_surprise_differ_and_disgust_is_not_anger(faces: dict[str, IMG]) -> None:
    def diff(a: str, b: str) -> float:
        return float((ink(faces[a]) ^ ink(faces[b])).sum() / (ink(faces[a]) | ink(faces[b])).sum())
    # The share of their ink that differs: as far apart as two different emotions are.
    assert diff("ekman3d:fear", "ekman3d:surprise") > 0.35
    assert diff("ekman3d:disgust", "ekman3d:anger") > 0.35
    for i, a in enumerate(sorted(faces)):
        for b in sorted(faces)[i + 1:]:
            if a.split(":")[1].replace("happiness", "happy") != b.split(":")[1]:
                assert diff(a, b) > 0.25, (a, b)


def test_the_numpy_rasteriser_draws_what_the_desktop_shader_draws() -> None:
    for name in ("paper-v2", "ekman3d", "paper"):
        _, rows = teaching_rows(name)
        for size in (24, 48, 96):
            img, lay = gl(rows, size)
            lay2, w, h = strip(rows, size)
            cpu = raster_faces(instance_data(face_geometry(rows), lay2, 1.0), w, h)
            agree(cpu, img, 1.5, 32, 0.995)


def test_a_dimmed_v2_face_is_darker_and_greyer() -> None:
    rows = EmotionModel.builtin()(np.zeros((2, 2)))
    lay, w, h = strip(rows, 64)
    img = render_faces(rows, lay, w, h, dim=np.array([1.0, 0.4]))[..., :3].astype(np.float32)
    skin = [img[int(h / 2) + 12, int(lay[i, 0]) - 12] for i in range(2)]
    assert skin[1].sum() < 0.5 * skin[0].sum()
    assert np.ptp(skin[1]) < 0.5 * np.ptp(skin[0])


# -- legibility ------------------------------------------------------------------------------------


def features_at(name: str, size: int) -> list[tuple[str, str, Any]]:
    labels, rows = teaching_rows(name)
    img, lay = gl(rows, size)
    h = img.shape[0]
    out = []
    for i, label in enumerate(labels):
        where = (v2_features if rows.shape[1] == 12 else v1_features)(rows[i])
        _, feats = measure(img, (float(lay[i, 0]), h - float(lay[i, 1])), float(lay[i, 2]),
                           where)
        out += [(label, f.name, f) for f in feats]
    return out


@pytest.mark.parametrize("size", [24, 48])
@pytest.mark.parametrize("name", SETS)
def test_every_feature_is_dark_bold_and_apart_at_small_sizes(name: str, size: int) -> None:
    # WCAG 2's non-text contrast, 3:1 against the skin, measured from the shader's pixels; a
    # stroke at least 1.6 px of full ink wide (the design's minimum is 2 px), with at least
    # one (24 px) or two (48 px) pixels across it at 3:1.
    for label, feature, f in features_at(name, size):
        where = f"{name} {label} {feature} at {size} px"
        assert f.contrast >= 3.0, where
        assert f.width >= 1.6, (where, f.width)
        assert f.core >= (1 if size == 24 else 2), (where, f.core)
        if "brow" in feature:       # brow and eye apart: skin between them, a stroke each
            assert f.width < 3.5, (where, f.width)


def test_the_seeds_face_fails_the_same_measure_at_24_px() -> None:
    # The measure tells legible from not: the paper's faces (v1), as the seed draws them, have
    # features under 3:1 at 24 px (the shaded brows and the far eye), and thin strokes.
    found = features_at("paper", 24)
    assert any(f.contrast < 3.0 for _, _, f in found)
    assert any(f.width < 1.0 for _, _, f in found)


# -- every renderer, in Chromium -------------------------------------------------------------------

DRAW_JS = """async ([params, layout, w, h, kind]) => {
  const { faceRecords } = await import('/app/geometry.js');
  const { WebGLRenderer, Canvas2DRenderer } = await import('/app/renderer.js');
  const canvas = document.createElement('canvas');
  canvas.width = w; canvas.height = h;
  const n = layout.length / 3;
  const r = kind === 'webgl' ? new WebGLRenderer(canvas) : new Canvas2DRenderer(canvas);
  r.draw(faceRecords(Float32Array.from(params), Float32Array.from(layout),
                     new Float32Array(n).fill(1), n), n, w, h);
  return canvas.toDataURL('image/png');
}"""

WORKER_JS = """async ([params, layout, w, h]) => {
  const { faceRecords } = await import('/app/geometry.js');
  const { makeOffscreenRenderer } = await import('/app/offscreen.js');
  const canvas = document.createElement('canvas');
  canvas.id = 'worker-canvas';
  // Above the page's own controls (its language switch sits at the top).
  canvas.style = `position: fixed; left: 0; top: 0; z-index: 2147483647; ` +
    `width: ${w}px; height: ${h}px`;
  document.body.append(canvas);
  const r = makeOffscreenRenderer(canvas);
  const n = layout.length / 3;
  r.draw(faceRecords(Float32Array.from(params), Float32Array.from(layout),
                     new Float32Array(n).fill(1), n), n, w, h);
  for (let i = 0; i < 100 && r.drawCalls === 0; i++) await new Promise((f) => setTimeout(f, 30));
  return { offscreen: !!r.offscreen, drawn: r.drawCalls };
}"""

FACE_JS = """async ([point, size, force2d]) => {
  const { drawFace } = await import('/app/emolink.js');
  const canvas = document.createElement('canvas');
  canvas.width = size; canvas.height = size;
  const kind = drawFace(canvas, point, { force2d });
  return [kind, canvas.toDataURL('image/png')];
}"""

ELEMENT_JS = """async ([point, size]) => {
  await import('/app/components.js');
  document.body.style.margin = '0';
  const el = document.createElement('emolink-face');
  el.style = `display: block; width: ${size}px; height: ${size}px`;
  el.setAttribute('point', point.join(','));
  document.body.append(el);
  const canvas = el.shadowRoot.querySelector('canvas');
  for (let i = 0; i < 100 && canvas.width !== size; i++) {
    await new Promise((f) => requestAnimationFrame(f));
  }
  await new Promise((f) => requestAnimationFrame(f));
  await new Promise((f) => requestAnimationFrame(f));
  const url = canvas.toDataURL('image/png');
  el.remove();
  return url;
}"""


def png(url: str) -> IMG:
    return np.asarray(Image.open(BytesIO(base64.b64decode(url.split(",", 1)[1]))).convert("RGB"))


def test_every_renderer_draws_the_same_v2_face() -> None:
    from benchmarks.browser import chromium

    from .helpers import running_hub

    rows = np.vstack([teaching_rows(n)[1] for n in SETS])
    results: dict[str, Any] = {}

    async def main() -> None:
        async with running_hub() as hub, chromium() as ctx:
            page = await ctx.new_page()
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            await page.set_viewport_size({"width": 1400, "height": 300})
            await page.goto(f"http://127.0.0.1:{hub.port}/view")
            for size in (96, 48):
                lay, w, h = strip(rows, size)
                args = [rows.ravel().tolist(), lay.ravel().tolist(), w, h]
                for kind in ("webgl", "2d"):
                    results[kind, size] = png(await page.evaluate(DRAW_JS, [*args, kind]))
                done = await page.evaluate(WORKER_JS, args)
                assert done["offscreen"] and done["drawn"] > 0, done
                shot = await page.locator("#worker-canvas").screenshot()
                results["worker", size] = np.asarray(Image.open(BytesIO(shot)).convert("RGB"))
                await page.evaluate("document.getElementById('worker-canvas').remove()")
            for point in ((1.0, 1.0), (-1.0, 1.0), (0.5, -0.75)):
                for force2d in (False, True):
                    kind, url = await page.evaluate(FACE_JS, [list(point), 96, force2d])
                    assert kind == ("2d" if force2d else "webgl")
                    results["drawFace", kind, point] = png(url)
                results["element", point] = png(await page.evaluate(ELEMENT_JS,
                                                                    [list(point), 96]))
            assert errors == []

    asyncio.run(asyncio.wait_for(main(), 90))
    for size in (96, 48):
        want, _ = gl(rows, size)
        agree(results["webgl", size], want, 1.5, 32, 0.995)
        agree(results["worker", size], want, 1.5, 32, 0.995)
        agree(results["2d", size], want, 6.0, 48, 0.97)
        a, b = ink(results["2d", size]), ink(want)
        assert (a & b).sum() / (a | b).sum() >= 0.85
    model = EmotionModel.builtin()
    for point in ((1.0, 1.0), (-1.0, 1.0), (0.5, -0.75)):
        params = model(np.array([point], np.float32))
        lay = np.array([[48, 48, 0.45 * 96]], np.float32)
        want = render_faces(params, lay, 96, 96)[..., :3]
        # The model runs in JS here, in float64: its last bits move a few edges.
        agree(results["drawFace", "webgl", point], want, 2.5, 32, 0.995)
        agree(results["element", point], want, 2.5, 32, 0.995)
        agree(results["drawFace", "2d", point], want, 6.0, 48, 0.97)


def test_the_js_module_knows_the_v2_parameters_as_python_does() -> None:
    text = (ROOT / "emolink/web/static/model.js").read_text()
    block = text.split("export const V2_PARAMS = [", 1)[1].split("];", 1)[0]
    js = [(m[0], float(m[1]), float(m[2]), float(m[3]))
          for m in re.findall(r'\["(\w+)", (-?[\d.]+), (-?[\d.]+), (-?[\d.]+)\]', block)]
    assert js == [(p.name, p.lo, p.hi, p.rest) for p in V2_PARAMS]
    geometry = (ROOT / "emolink/web/static/geometry.js").read_text()
    shown = geometry.split("export const V2_SHOWN = [", 1)[1].split("];", 1)[0]
    pairs = [(float(a), float(b)) for a, b in re.findall(r"\[(-?[\d.]+), (-?[\d.]+)\]", shown)]
    assert pairs == [p.drawn for p in V2_PARAMS]


def test_the_reports_legend_shows_each_regions_face_drawn_as_the_shader_draws_it(
        tmp_path: Path) -> None:
    from matplotlib.image import BboxImage

    from emolink.record.report import ReportData
    from emolink.record.reportplot import render
    from emolink.record.thumbs import WHITE, region_faces

    labels, rows = teaching_rows("paper-v2")
    thumbs = region_faces(labels, 2, 48)
    assert thumbs is not None and len(thumbs) == 5
    # The numpy rasteriser's picture of the model's faces: what the desktop shader draws.
    lay, w, h = strip(rows, 48)
    want, _ = gl(rows, 48)
    got = raster_faces(instance_data(face_geometry(rows), lay, 1.0), w, h)
    agree(got, want, 1.5, 32, 0.995)
    for i, thumb in enumerate(thumbs):
        one = raster_faces(instance_data(face_geometry(rows[i:i + 1]),
                                         np.array([[24, 24, 48 * 0.46]], np.float32), 1.0),
                           48, 48, WHITE)
        np.testing.assert_array_equal(thumb, one)
    assert region_faces(("calm", "alert"), 2) is None          # a teacher's own set: none
    t = np.arange(5.0)
    data = ReportData(start=0.0, t=t, mean=np.zeros((5, 2)), shares=np.full((5, 5), 0.2),
                      active=np.full(5, 3), alerts=[], time_in_region=np.zeros((0, 5)),
                      names=[], labels=labels)
    fig = render(data, tmp_path / "r.png")
    legend = fig.axes[1].get_legend()
    images = [a for a in legend.findobj(BboxImage)]
    assert len(images) == 5
    small = region_faces(labels, 2)
    assert small is not None
    for image, thumb in zip(images, small, strict=True):
        np.testing.assert_array_equal(image.get_array(), thumb)


def test_the_page_reads_and_refuses_weights_files_as_python_does() -> None:
    from benchmarks.browser import chromium
    from emolink.errors import WeightsError
    from emolink.model import parse_weights

    from .helpers import running_hub
    from .test_model_v2 import entry, one_output

    files = {
        "tiny": one_output(entry(b"mouth_curve", -0.2, 0.2)),
        "unknown": one_output(entry(b"tail_wag", 0, 1)),
        "mixed": one_output(entry(b"brow_angle", -35, 35) + entry(b"mouth_curve", -0.2, 0.2), 2),
        "twice": one_output(entry(b"mouth_curve", -0.2, 0.2) * 2, 2),
        "outside": one_output(entry(b"mouth_curve", -0.5, 0.2)),
        "reversed": one_output(entry(b"mouth_curve", 0.2, -0.2)),
        "short": one_output(entry(b"mouth_curve", -0.2, 0.2))[:-4],
        "v1 table as v2": b"EMOW\x02\x02\x07\x06" + b"".join(
            entry(p.name.encode(), p.lo, p.hi) for p in V1_PARAMS)
        + EmotionModel.builtin("paper").data[8:],
        "paper": EmotionModel.builtin("paper").data,
        "default": EmotionModel.builtin().data,
        "version 3": b"EMOW\x03" + EmotionModel.builtin().data[5:],
    }
    js = """async (files) => {
      const { EmotionModel } = await import('/app/model.js');
      const out = {};
      for (const [name, hex] of Object.entries(files)) {
        const bytes = Uint8Array.from(hex.match(/../g), (h) => parseInt(h, 16));
        try {
          const m = new EmotionModel(bytes);
          out[name] = { id: m.id, face: m.face,
                        rows: Array.from(m.physical(Float32Array.from([1, 0]), 1)) };
        } catch (e) { out[name] = { error: e.constructor.name, message: e.message }; }
      }
      return out;
    }"""
    got: dict[str, Any] = {}

    async def main() -> None:
        async with running_hub() as hub, chromium() as ctx:
            page = await ctx.new_page()
            await page.goto(f"http://127.0.0.1:{hub.port}/view")
            got.update(await page.evaluate(js, {k: v.hex() for k, v in files.items()}))

    asyncio.run(asyncio.wait_for(main(), 60))
    for name, data in files.items():
        try:
            parse_weights(data)
        except WeightsError:
            assert got[name].get("error") == "WeightsError", (name, got[name])
            continue
        m = EmotionModel(data)
        assert got[name]["id"] == m.id and got[name]["face"] == m.face, name
        np.testing.assert_allclose(got[name]["rows"], m([[1.0, 0.0]])[0], atol=1e-5)
    assert "not one this client draws" in got["unknown"]["message"]
    assert "version 3" in got["version 3"]["message"]
