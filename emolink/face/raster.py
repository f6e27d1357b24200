"""Faces drawn without a GPU: the fragment shader (renderer.py, shader_v2.py) run in numpy.

The same records (``geometry.instance_data``) and the same arithmetic, pixel by pixel, for what
cannot open a GL context: the report's thumbnails (matplotlib, a server with no EGL), and the
tests, which hold the shaders to it. Slow next to the GPU (a few ms for a 96 px face), so it is
for a few faces at a time, never for a room's grid.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .geometry import (
    BROW_RADIUS,
    EYE_X,
    EYE_Y,
    MIN_STROKE_PX,
    MOUTH_RADIUS,
    V2_BROW_HALF,
    V2_BROW_HW,
    V2_BROW_X,
    V2_LID_HW,
    V2_LIP_HW,
    V2_MOUTH_Y,
    V2_RIM,
    V2_WRINKLE_HW,
)
from .shader_v2 import INK2, INSIDE2, RIM2, SKIN2

A = NDArray[np.float64]
BACKGROUND = (0.11, 0.12, 0.15)
_L = np.array([-0.4417, 0.5399, 0.7362])
_SPEC = np.array([-0.2, 0.27, 0.94])
_SKIN, _EYE = np.array([1.0, 0.80, 0.33]), np.array([0.10, 0.09, 0.13])
_BROW, _MOUTH = np.array([0.36, 0.20, 0.08]), np.array([0.62, 0.10, 0.12])


def _mix(a: A, b: A | NDArray[np.floating] | tuple[float, ...], t: A) -> A:
    return a + (np.asarray(b, dtype=np.float64) - a) * t[..., None]


def _cover(d: A, px: float) -> A:
    return np.clip(0.5 - d / px, 0.0, 1.0)


def _segment(qx: A, qy: A, a: tuple[float, float], b: tuple[float, float]) -> A:
    bax, bay = b[0] - a[0], b[1] - a[1]
    pax, pay = qx - a[0], qy - a[1]
    h = np.clip((pax * bax + pay * bay) / max(bax * bax + bay * bay, 1e-8), 0.0, 1.0)
    out: A = np.hypot(pax - bax * h, pay - bay * h)
    return out


def _segments(qx: A, qy: A, ax: float, ay: float, bx: float, by: float) -> A:
    return _segment(qx, qy, (ax, ay), (bx, by))


def _eye(ex: A, ey: A, ew: float, eh: float, ul: float, slope: float,
         ll: float) -> tuple[A, A, NDArray[np.bool_]]:
    best_u = np.full(ex.shape, 1e9)
    best_l = np.full(ex.shape, 1e9)
    prev: tuple[float, float, float] | None = None
    for k in range(11):
        t = k / 5.0 - 1.0
        x = ew * t * (1.5 - 0.5 * t * t)
        big_e = eh * float(np.sqrt(max(1.0 - x * x / (ew * ew), 0.0)))
        yu = float(np.clip(ul * big_e - slope * x, -big_e, big_e))
        yl = float(np.clip(ll * big_e, -big_e, big_e))
        if prev is not None:
            best_u = np.minimum(best_u, _segments(ex, ey, prev[0], prev[1], x, yu))
            best_l = np.minimum(best_l, _segments(ex, ey, prev[0], prev[2], x, yl))
        prev = (x, yu, yl)
    half = eh * np.sqrt(np.maximum(1.0 - ex * ex / (ew * ew), 0.0))
    inside = (np.abs(ex) < ew) & (ey < np.clip(ul * half - slope * ex, -half, half)) \
        & (ey > np.clip(ll * half, -half, half))
    return best_u, best_l, inside


def _mouth(mx: A, my: A, w: float, c: float, open_: float,
           up: float) -> tuple[A, A, NDArray[np.bool_]]:
    best_u = np.full(mx.shape, 1e9)
    best_l = np.full(mx.shape, 1e9)
    prev: tuple[float, float, float] | None = None
    for k in range(7):
        t = k / 6.0
        u = t * (1.5 - 0.5 * t * t)
        s = float(np.sqrt(max(1.0 - u * u, 0.0)))
        x, yu, yl = u * w, c * u * u + up * s, c * u * u - open_ * s
        if prev is not None:
            best_u = np.minimum(best_u, _segments(mx, my, prev[0], prev[1], x, yu))
            best_l = np.minimum(best_l, _segments(mx, my, prev[0], prev[2], x, yl))
        prev = (x, yu, yl)
    uv = mx / w
    sv = np.sqrt(np.maximum(1.0 - uv * uv, 0.0))
    inside = (uv < 1.0) & (my < c * uv * uv + up * sv) & (my > c * uv * uv - open_ * sv)
    return best_u, best_l, inside


def _face_v2(px_: A, py_: A, r: A, diff: A, px: float, rec: NDArray[np.float32]) -> A:
    g = [float(v) for v in rec[4:16]]
    ew, eh, ul, slope, ll, biy, boy, mw, curve, open_, up, wrinkle = g
    qx, qy = np.abs(px_), py_
    hmin = MIN_STROKE_PX / 2.0 * px
    face = np.asarray(SKIN2)[None, :] * (0.90 + 0.12 * diff)[..., None]
    face = _mix(face, RIM2, _cover(1.0 - max(V2_RIM, px) - r, px))
    ew, eh = max(ew, 0.01), max(eh, 0.01)
    hl = max(V2_LID_HW, hmin)
    ex, ey = qx - EYE_X, qy - EYE_Y
    near = (np.abs(ex) < ew + hl + px) & (np.abs(ey) < eh + hl + px)
    if near.any():
        du, dl, inside = _eye(ex, ey, ew, eh, ul, slope, ll)
        d = np.minimum(du, dl)
        d = np.minimum(np.where(inside, -d, d), d - hl)
        face = _mix(face, INK2, np.where(near, _cover(d, px), 0.0))
    lift = max(hmin - V2_BROW_HW, 0.0) + max(hmin - V2_LID_HW, 0.0)
    d = _segment(qx, qy, (V2_BROW_X - V2_BROW_HALF, biy + lift),
                 (V2_BROW_X + V2_BROW_HALF, boy + lift)) - max(V2_BROW_HW, hmin)
    face = _mix(face, INK2, _cover(d, px))
    if wrinkle > 0.01:
        length = 0.04 + 0.06 * wrinkle
        d = np.minimum(_segment(qx, qy, (0.0, 0.07), (length, 0.09)),
                       _segment(qx, qy, (0.0, -0.01), (length, 0.01)))
        face = _mix(face, INK2, _cover(d - max(V2_WRINKLE_HW, hmin) * min(1.0, 4.0 * wrinkle),
                                       px))
    mw = max(mw, 0.02)
    hm = max(V2_LIP_HW, hmin)
    mx, my = qx, py_ - V2_MOUTH_Y
    near = (mx < mw + hm + px) & (my < max(curve, 0.0) + up + hm + px) \
        & (my > min(curve, 0.0) - open_ - hm - px)
    if near.any():
        du, dl, inside = _mouth(mx, my, mw, curve, open_, up)
        dm = np.minimum(du, dl)
        face = _mix(face, INSIDE2, np.where(near, _cover(np.where(inside, -dm, dm), px), 0.0))
        face = _mix(face, INK2, np.where(near, _cover(dm - hm, px), 0.0))
    return face


def _cylinder(col: A, qx: A, qy: A, a: tuple[float, float], b: tuple[float, float], rad: float,
              base: A, aa: float) -> A:
    bax, bay = b[0] - a[0], b[1] - a[1]
    pax, pay = qx - a[0], qy - a[1]
    h = np.clip((pax * bax + pay * bay) / (bax * bax + bay * bay), 0.0, 1.0)
    dx, dy = pax - bax * h, pay - bay * h
    cover = np.clip((rad + aa - np.hypot(dx, dy)) / (2.0 * aa), 0.0, 1.0)
    nx, ny = dx / rad, dy / rad
    nz = np.sqrt(np.maximum(1.0 - nx * nx - ny * ny, 0.0))
    diff = np.maximum(nx * _L[0] + ny * _L[1] + nz * _L[2], 0.0)
    spec = np.maximum(nx * _SPEC[0] + ny * _SPEC[1] + nz * _SPEC[2], 0.0) ** 16
    shade = base[None, :] * (0.35 + 0.9 * diff)[..., None] + (0.45 * spec)[..., None]
    out: A = col + (shade - col) * cover[..., None]
    return out


def _face_v1(px_: A, py_: A, r: A, r2: A, diff: A, aa: float,
             rec: NDArray[np.float32]) -> A:
    z = np.sqrt(np.maximum(1.0 - r2, 0.0))
    spec = np.maximum(px_ * _SPEC[0] + py_ * _SPEC[1] + z * _SPEC[2], 0.0) ** 32
    rim = 0.55 + 0.45 * np.clip((1.0 - r) * 5.0, 0.0, 1.0)
    face = (_SKIN[None, :] * (0.30 + 0.80 * diff)[..., None] + (0.5 * spec)[..., None]) \
        * rim[..., None]
    qx, qy = np.abs(px_), py_
    g = [float(v) for v in rec[4:13]]
    axes = (max(g[0], 0.01), max(g[1], 0.01))
    ex, ey = (qx - EYE_X) / axes[0], (qy - EYE_Y) / axes[1]
    de2 = ex * ex + ey * ey
    eaa = aa / min(axes)
    cover = np.clip((1.0 + eaa - np.sqrt(de2)) / (2.0 * eaa), 0.0, 1.0)
    hl = (ex + 0.35) ** 2 + (ey - 0.4) ** 2
    eye = _EYE[None, :] * (1.0 - 0.5 * de2)[..., None] \
        + 0.85 * np.maximum(0.0, 1.0 - 9.0 * hl)[..., None]
    face = face + (eye - face) * cover[..., None]
    face = _cylinder(face, qx, qy, (g[2], g[3]), (g[4], g[5]), BROW_RADIUS, _BROW, aa)
    return _cylinder(face, qx, qy, (0.0, g[6]), (g[7], g[8]), MOUTH_RADIUS, _MOUTH, aa)


def raster_faces(records: NDArray[np.float32], width: int, height: int,
                 background: tuple[float, float, float] = BACKGROUND) -> NDArray[np.uint8]:
    """Draw ``(N, 16)`` records (``geometry.instance_data``, layout in pixels from the bottom
    left) into a ``height`` x ``width`` RGB image, top row first, as the shader does."""
    img = np.empty((height, width, 3), dtype=np.float64)
    img[:] = background
    for rec in np.asarray(records, dtype=np.float32):
        cx, cy, rad = float(rec[0]), float(rec[1]), max(float(rec[2]), 1.0)
        aa = 0.8 / rad
        x0, x1 = max(int(cx - rad - 2), 0), min(int(cx + rad + 3), width)
        y0, y1 = max(int(cy - rad - 2), 0), min(int(cy + rad + 3), height)
        if x0 >= x1 or y0 >= y1:
            continue
        xs = (np.arange(x0, x1) + 0.5 - cx) / rad
        ys = (np.arange(y0, y1) + 0.5 - cy) / rad
        px_, py_ = np.meshgrid(xs, ys)
        r2 = px_ * px_ + py_ * py_
        r = np.sqrt(r2)
        z = np.sqrt(np.maximum(1.0 - r2, 0.0))
        diff = np.maximum(px_ * _L[0] + py_ * _L[1] + z * _L[2], 0.0)
        if rec[3] < 0:
            face, bright = _face_v2(px_, py_, r, diff, 1.25 * aa, rec), -float(rec[3])
        else:
            face, bright = _face_v1(px_, py_, r, r2, diff, aa, rec), float(rec[3])
        luma = face @ np.array([0.299, 0.587, 0.114])
        face = (luma[..., None] + (face - luma[..., None]) * bright) * bright
        edge = np.clip((1.0 + aa - r) / (2.0 * aa), 0.0, 1.0)
        rows = slice(height - y1, height - y0)
        block = img[rows, x0:x1][::-1]          # rows from the bottom, as ys
        block[:] = block + (face - block) * edge[..., None]
        img[rows, x0:x1] = block[::-1]
    return np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)
