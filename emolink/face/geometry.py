"""Pure geometry: face parameters -> feature positions, and faces -> per-face draw records.

Units: face-local coordinates are in head radii with the head centre at (0, 0) and y up; layouts
are in pixels with the origin at the bottom left (OpenGL's convention). Faces are symmetric, so
only the right half's features are stored; the shader mirrors them.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

# The face's fixed anatomy, in head radii.
EYE_X, EYE_Y = 0.36, 0.16           # right eye centre
BROW_X, BROW_Y = 0.36, 0.47         # right brow centre at rest
BROW_HALF = 0.19                    # half the brow's length
BROW_RADIUS = 0.05                  # brow cylinder radius
MOUTH_Y = -0.46                     # mouth centre at rest
MOUTH_HALF = 0.30                   # length of each mouth half
MOUTH_RADIUS = 0.055                # mouth cylinder radius
QUAD_MARGIN = 1.06                  # the quad reaches a bit past the head for anti-aliasing

# Columns of ``face_geometry``'s result.
GEOMETRY_COLUMNS = ("eye_w", "eye_h", "brow_inner_x", "brow_inner_y", "brow_outer_x",
                    "brow_outer_y", "mouth_y", "corner_x", "corner_y")
INSTANCE_FLOATS = 16                # 4 vec4 per face (see renderer.VERTEX_SHADER)

F32 = NDArray[np.float32]


def face_geometry(params: NDArray[np.floating]) -> F32:
    """Physical parameters ``(N, 6)`` -> right-half features ``(N, 9)`` in head radii."""
    p = np.asarray(params, dtype=np.float32)
    ew, eh, brow_off, brow_deg, mouth_off, mouth_deg = p.T
    out = np.empty((len(p), 9), dtype=np.float32)
    out[:, 0] = ew
    out[:, 1] = eh
    th = np.radians(brow_deg)               # positive raises the inner (x smaller) end
    by = BROW_Y + brow_off
    out[:, 2] = BROW_X - BROW_HALF * np.cos(th)
    out[:, 3] = by + BROW_HALF * np.sin(th)
    out[:, 4] = BROW_X + BROW_HALF * np.cos(th)
    out[:, 5] = by - BROW_HALF * np.sin(th)
    phi = np.radians(mouth_deg)             # positive lifts the corners
    my = MOUTH_Y + mouth_off
    out[:, 6] = my
    out[:, 7] = MOUTH_HALF * np.cos(phi)
    out[:, 8] = my + MOUTH_HALF * np.sin(phi)
    return out


def instance_data(geometry: F32, layout: F32, dim: NDArray[np.floating] | float = 1.0,
                  out: F32 | None = None) -> F32:
    """Per-face draw records ``(N, 16)`` float32 from geometry ``(N, 9)`` and a layout.

    ``layout`` is ``(N, 3)``: centre x, centre y, head radius, in pixels. ``dim`` (scalar or
    ``(N,)``) scales brightness: 1 is normal, lower is dimmed. ``out`` may be a reused buffer.
    """
    n = len(geometry)
    rec = out[:n] if out is not None else np.empty((n, INSTANCE_FLOATS), dtype=np.float32)
    rec[:, 0:3] = layout
    rec[:, 3] = dim
    rec[:, 4:13] = geometry
    rec[:, 13:16] = 0.0
    return rec


def grid_layout(n: int, width: float, height: float, label_px: float = 0.0,
                top_px: float = 0.0) -> F32:
    """Centres and radii ``(n, 3)`` of ``n`` faces in the best-filling grid of a window.

    Row-major from the top left; ``label_px`` is room under each face for its name and
    ``top_px`` a band kept free at the top (a status line).
    """
    if n <= 0:
        return np.zeros((0, 3), dtype=np.float32)
    avail_h = max(height - top_px, 1.0)
    best, best_cols = -1.0, 1
    for cols in range(1, n + 1):
        rows = math.ceil(n / cols)
        cell_w, cell_h = width / cols, avail_h / rows
        r = min(cell_w, cell_h - label_px) / 2.0
        if r > best:
            best, best_cols = r, cols
    cols = best_cols
    rows = math.ceil(n / cols)
    cell_w, cell_h = width / cols, avail_h / rows
    radius = max(0.45 * min(cell_w, cell_h - label_px), 1.0)
    i = np.arange(n)
    out = np.empty((n, 3), dtype=np.float32)
    out[:, 0] = (i % cols + 0.5) * cell_w
    out[:, 1] = avail_h - (i // cols) * cell_h - (cell_h - label_px) / 2.0
    out[:, 2] = radius
    return out
