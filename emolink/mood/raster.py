"""The mood map and sparkline as RGBA images, in numpy (the overview uploads them as textures).

Images are ``(H, W, 4)`` uint8, row 0 at the top. On the map, x in [-1, 1] runs left to right and
y in [-1, 1] bottom to top; ``map_pixel`` gives the pixel of a point. Participants are stamped as
discs (active) or rings (stale) all at once: a stencil of offsets added to every centre.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .regions import Regions

PANEL = (24, 26, 33)
MAP_BG = (38, 41, 52)
GRID = (78, 82, 96)
DENSITY = (255, 140, 60)         # shading colour, blended in by density
ALERT = (200, 40, 50)
DOT = (245, 245, 250)
STALE = (150, 152, 160)
LINE_X = (90, 170, 255)
LINE_Y = (255, 170, 80)
DOT_RADIUS_PX = 4.0
DENSITY_ALPHA = 0.75


def map_pixel(points: NDArray[np.floating], size: int) -> NDArray[np.intp]:
    """Pixel (column, row) ``(N, 2)`` of points ``(N, >=2)`` on a ``size``-pixel map image."""
    p = np.asarray(points, dtype=np.float64)
    col = np.clip(np.round((p[:, 0] + 1) * 0.5 * (size - 1)), 0, size - 1)
    row = np.clip(np.round((1 - (p[:, 1] + 1) * 0.5) * (size - 1)), 0, size - 1)
    out: NDArray[np.intp] = np.stack([col, row], axis=1).astype(np.intp)
    return out


def _stencil(r_out: float, r_in: float) -> NDArray[np.intp]:
    """Offsets ``(K, 2)`` of the pixels with r_in <= distance <= r_out."""
    r = int(np.ceil(r_out))
    dy, dx = np.mgrid[-r:r + 1, -r:r + 1]
    d = np.hypot(dx, dy)
    keep = (d <= r_out) & (d >= r_in)
    out: NDArray[np.intp] = np.stack([dx[keep], dy[keep]], axis=1)
    return out


def stamp(image: NDArray[np.uint8], centres: NDArray[np.intp], stencil: NDArray[np.intp],
          colour: tuple[int, int, int]) -> None:
    """Paint ``stencil`` around every centre ``(N, 2)`` (col, row) in one vectorised store."""
    if len(centres) == 0:
        return
    h, w = image.shape[:2]
    pix = (centres[:, None, :] + stencil[None, :, :]).reshape(-1, 2)
    ok = (pix[:, 0] >= 0) & (pix[:, 0] < w) & (pix[:, 1] >= 0) & (pix[:, 1] < h)
    image[pix[ok, 1], pix[ok, 0], :3] = colour


def _interp_matrix(bins: int, size: int) -> NDArray[np.float64]:
    """``(size, bins)`` weights of linear interpolation from bin centres to pixel centres."""
    x = np.clip((np.arange(size) + 0.5) / size * bins - 0.5, 0, bins - 1)
    lo = np.floor(x).astype(np.intp)
    hi = np.minimum(lo + 1, bins - 1)
    m = np.zeros((size, bins))
    rows = np.arange(size)
    np.add.at(m, (rows, lo), 1 - (x - lo))
    np.add.at(m, (rows, hi), x - lo)
    return m


def region_map(regions: Regions, size: int) -> NDArray[np.intp]:
    """The region index of every pixel ``(size, size)`` of the map (computed once per size)."""
    c = (np.arange(size) + 0.5) / size * 2 - 1
    xs, ys = np.meshgrid(c, c[::-1])
    pts = np.stack([xs.ravel(), ys.ravel()], axis=1)
    if regions.dims == 3:
        pts = np.hstack([pts, np.zeros((len(pts), 1))])
    return regions.classify(pts).reshape(size, size)


def map_image(size: int, points: NDArray[np.floating], stale: NDArray[np.bool_],
              density: NDArray[np.floating], regions_px: NDArray[np.intp] | None = None,
              highlight: tuple[int, ...] = (), dot_radius: float = DOT_RADIUS_PX
              ) -> NDArray[np.uint8]:
    """The emotion map: background, highlighted (alert) regions, density shading, axes, dots.

    ``points`` ``(N, >=2)`` (or flat) and ``stale`` ``(N,)``, N >= 0; ``density`` ``(B, B)``
    with row 0 at y = -1 (as ``stats.density_grid``); ``regions_px`` from ``region_map``
    (needed for region borders and highlights).
    """
    img = np.empty((size, size, 4), dtype=np.uint8)
    img[...] = (*MAP_BG, 255)
    rgb = img[..., :3].astype(np.float32)
    if regions_px is not None and highlight:
        mask = np.isin(regions_px, highlight)
        rgb[mask] = 0.55 * rgb[mask] + 0.45 * np.array(ALERT, np.float32)
    d = np.asarray(density, dtype=np.float64)
    if d.size and d.max() > 0:
        interp = _interp_matrix(d.shape[0], size)
        up = interp[::-1] @ (d / d.max()) @ interp.T   # bilinear upsample, y flipped
        a = (DENSITY_ALPHA * np.sqrt(up))[..., None].astype(np.float32)
        rgb = rgb * (1 - a) + np.array(DENSITY, np.float32) * a
    img[..., :3] = np.clip(rgb, 0, 255).astype(np.uint8)
    if regions_px is not None:                          # region borders: where the index changes
        edge = np.zeros((size, size), dtype=bool)
        edge[:, 1:] |= regions_px[:, 1:] != regions_px[:, :-1]
        edge[1:, :] |= regions_px[1:, :] != regions_px[:-1, :]
        img[edge, :3] = GRID
    mid = size // 2
    img[mid, :, :3] = GRID
    img[:, mid, :3] = GRID
    img[[0, -1], :, :3] = GRID
    img[:, [0, -1], :3] = GRID
    st = np.asarray(stale, dtype=bool).reshape(-1)
    # ``points`` (N, d) or flat (N * d,); an empty room has no axis length to infer.
    p = np.asarray(points, dtype=np.float64).reshape(len(st), -1) if len(st) \
        else np.zeros((0, 2))
    centres = map_pixel(p, size)
    stamp(img, centres[st], _stencil(dot_radius, dot_radius - 1.5), STALE)
    stamp(img, centres[~st], _stencil(dot_radius, 0.0), DOT)
    return img


def sparkline_image(width: int, height: int, times: NDArray[np.floating],
                    means: NDArray[np.floating], span_s: float) -> NDArray[np.uint8]:
    """The mean's x (blue) and y (orange) over the last ``span_s`` s, newest at the right.

    ``times`` (K,) s and ``means`` (K, >=2) map units; each column takes the latest sample at or
    before its time, and consecutive columns are joined by vertical runs.
    """
    img = np.empty((height, width, 4), dtype=np.uint8)
    img[...] = (*MAP_BG, 255)
    img[height // 2, :, :3] = GRID
    t = np.asarray(times, dtype=np.float64)
    if len(t) < 2:
        return img
    col_t = t[-1] - span_s + (np.arange(width) + 1) * (span_s / width)
    i = np.searchsorted(t, col_t, side="right") - 1
    have = i >= 0
    cols = np.flatnonzero(have)
    rows_all = np.arange(height)
    for axis, colour in ((0, LINE_X), (1, LINE_Y)):
        v = np.asarray(means, dtype=np.float64)[i[have], axis]
        r = np.clip(np.round((1 - (v + 1) * 0.5) * (height - 1)), 0, height - 1).astype(int)
        prev = np.concatenate([r[:1], r[:-1]])
        lo, hi = np.minimum(r, prev), np.maximum(r, prev)
        on = (rows_all[:, None] >= lo[None, :]) & (rows_all[:, None] <= hi[None, :])
        rr, cc = np.nonzero(on)
        img[rr, cols[cc], :3] = colour
    return img
