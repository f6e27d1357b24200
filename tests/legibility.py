"""Legibility measured from pixels: WCAG contrast of each feature against the skin, and the
width of its stroke, for a face drawn at a known centre and radius."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from emolink.face.geometry import (
    EYE_X,
    EYE_Y,
    V2_BROW_X,
    V2_MOUTH_Y,
    face_geometry,
)

EDGE = 0.3         # a pixel at least this far from the skin towards the ink is part of a stroke


def luminance(rgb: NDArray[np.uint8]) -> NDArray[np.float64]:
    """WCAG 2 relative luminance of sRGB pixels (..., 3)."""
    c = np.asarray(rgb, dtype=np.float64) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    out: NDArray[np.float64] = lin @ np.array([0.2126, 0.7152, 0.0722])
    return out


def contrast(a: NDArray[np.float64] | float, b: NDArray[np.float64] | float
             ) -> NDArray[np.float64]:
    """WCAG contrast ratio of luminances (lighter + 0.05) / (darker + 0.05)."""
    hi, lo = np.maximum(a, b), np.minimum(a, b)
    out: NDArray[np.float64] = (hi + 0.05) / (lo + 0.05)
    return out


@dataclass(frozen=True)
class Feature:
    name: str
    contrast: float        # the best pixel's contrast against the skin, near the feature
    pixels: int            # pixels at >= 3:1 in the feature's neighbourhood (3 x 3 px)
    width: float           # the stroke's width across it, in pixels of full ink
    core: int              # pixels across it at >= 3:1


def v2_features(params: NDArray[np.floating]) -> dict[str, tuple[float, float, bool]]:
    """Where each feature of a v2 face is, in head radii (x right, y up), and whether its
    stroke runs across a vertical scan (True) or a horizontal one."""
    g = face_geometry(np.asarray(params, np.float32).reshape(1, 12))[0]
    ew, eh, ul, slope, ll, biy, boy, mw, curve, open_, up, wrinkle = (float(v) for v in g)
    top = max(min(ul * eh, eh), -eh)
    bottom = max(min(ll * eh, eh), -eh)
    eye_y = EYE_Y + (top + bottom) / 2 if top > bottom else EYE_Y + top
    out = {
        "right eye": (EYE_X, eye_y, True), "left eye": (-EYE_X, eye_y, True),
        "right brow": (V2_BROW_X, (biy + boy) / 2, True),
        "left brow": (-V2_BROW_X, (biy + boy) / 2, True),
        "mouth": (0.0, V2_MOUTH_Y + up, True),
    }
    if wrinkle > 0.5:
        out["nose wrinkle"] = (0.05, 0.08, True)
    del ew, slope, mw, curve, open_, bottom
    return out


def v1_features(params: NDArray[np.floating]) -> dict[str, tuple[float, float, bool]]:
    """As ``v2_features``, for the seed's face (v1)."""
    g = face_geometry(np.asarray(params, np.float32).reshape(1, 6))[0]
    bx, by = (g[2] + g[4]) / 2, (g[3] + g[5]) / 2
    return {"right eye": (EYE_X, EYE_Y, True), "left eye": (-EYE_X, EYE_Y, True),
            "right brow": (float(bx), float(by), True), "left brow": (-float(bx), float(by), True),
            "mouth": (0.0, float(g[6]), True)}


def measure(img: NDArray[np.uint8], centre: tuple[float, float], radius: float,
            features: dict[str, tuple[float, float, bool]]) -> tuple[float, list[Feature]]:
    """The skin's luminance and each feature's legibility in ``img`` (rows from the top), for a
    face centred at ``centre`` (px from the top left) with head radius ``radius`` px."""
    rgb = img[..., :3]
    lum = luminance(rgb)
    luma = rgb.astype(np.float64) @ np.array([0.299, 0.587, 0.114])
    h, w = lum.shape
    yy, xx = np.mgrid[0:h, 0:w]
    dist = np.hypot(xx + 0.5 - centre[0], yy + 0.5 - centre[1])
    head = dist < 0.8 * radius
    # The skin: the lighter half of the head (features are dark and cover far less than half).
    skin_l = float(np.median(lum[head][lum[head] >= np.median(lum[head])]))
    skin_luma = float(np.median(luma[head][lum[head] >= np.median(lum[head])]))
    ink_luma = float(luma[head].min())
    out = []
    for name, (fx, fy, vertical) in features.items():
        cx, cy = centre[0] + fx * radius, centre[1] - fy * radius
        c, r = int(np.floor(cx)), int(np.floor(cy))
        near = (np.abs(xx + 0.5 - cx) <= 1.5) & (np.abs(yy + 0.5 - cy) <= 1.5)
        ratio = contrast(lum[near], skin_l)
        # Across the stroke: the column (or row) through it, from its darkest pixel near the
        # feature as far as the ink goes each way (never into the next feature, past skin).
        line = luma[:, c] if vertical else luma[r, :]
        cover = np.clip((skin_luma - line) / max(skin_luma - ink_luma, 1e-6), 0.0, 1.0)
        at = r if vertical else c
        lo_, hi_ = max(at - 2, 0), min(at + 3, len(cover))
        k = lo_ + int(np.argmax(cover[lo_:hi_]))
        a, b = k, k
        while a > 0 and cover[a - 1] > EDGE:
            a -= 1
        while b < len(cover) - 1 and cover[b + 1] > EDGE:
            b += 1
        ratios = contrast(lum[a:b + 1, c] if vertical else lum[r, a:b + 1], skin_l)
        out.append(Feature(name, float(ratio.max()), int((ratio >= 3.0).sum()),
                           float(cover[a:b + 1].sum()), int((ratios >= 3.0).sum())))
    return skin_l, out
