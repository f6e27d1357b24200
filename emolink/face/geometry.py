"""Pure geometry: face parameters -> feature positions, and faces -> per-face draw records.

Units: face-local coordinates are in head radii with the head centre at (0, 0) and y up; layouts
are in pixels with the origin at the bottom left (OpenGL's convention). Faces are symmetric, so
only the right half's features are stored; the shader mirrors them.

Two faces (emolink/model/params.py): rows of 6 parameters are the seed's face (v1), drawn as the
paper draws it; rows of 12 are the v2 face. A face's record is 16 floats either way::

    0-3    centre x, centre y, head radius (px), brightness (v1) or -brightness (v2)
    v1     4 eye w, 5 eye h, 6 brow inner x, 7 inner y, 8 brow outer x, 9 outer y,
           10 mouth centre y, 11 corner x, 12 corner y, 13-15 zero
    v2     4 eye w, 5 eye h, 6 upper lid, 7 lid slope (tan of lid_angle), 8 lower lid,
           9 brow inner y, 10 brow outer y, 11 mouth half-width, 12 mouth curve,
           13 mouth open, 14 upper lip, 15 nose wrinkle

A brightness is positive (a dimmed face is darker, never hidden), so its sign says the face.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..model.params import V2_PARAMS

# The face's fixed anatomy, in head radii.
EYE_X, EYE_Y = 0.36, 0.16           # right eye centre
BROW_X, BROW_Y = 0.36, 0.47         # right brow centre at rest
BROW_HALF = 0.19                    # half the brow's length
BROW_RADIUS = 0.05                  # brow cylinder radius
MOUTH_Y = -0.46                     # mouth centre at rest
MOUTH_HALF = 0.30                   # length of each mouth half
MOUTH_RADIUS = 0.055                # mouth cylinder radius
QUAD_MARGIN = 1.06                  # the quad reaches a bit past the head for anti-aliasing

# The v2 face's fixed anatomy and strokes, in head radii (the eyes sit where v1's do). Every
# stroke is at least MIN_STROKE_PX wide, whatever the size: at 24 px a head radius is 11 px.
V2_BROW_X, V2_BROW_Y, V2_BROW_HALF = 0.34, 0.50, 0.17   # brow centre at rest, half its length
V2_BROW_HW = 0.055                  # half the brow's width
V2_MOUTH_Y = -0.44                  # the lip line's centre
V2_LID_HW = 0.03                    # half the width of the lid lines round each eye
V2_LIP_HW = 0.045                   # half the width of the lip line and the opening's outline
V2_WRINKLE_HW = 0.03                # half the width of each nose wrinkle
V2_RIM = 0.035                      # the head's darker rim
MIN_STROKE_PX = 2.0                 # the narrowest stroke of a v2 face, in pixels

# Columns of ``face_geometry``'s result.
GEOMETRY_COLUMNS = ("eye_w", "eye_h", "brow_inner_x", "brow_inner_y", "brow_outer_x",
                    "brow_outer_y", "mouth_y", "corner_x", "corner_y")
V2_COLUMNS = ("eye_w", "eye_h", "upper_lid", "lid_slope", "lower_lid", "brow_inner_y",
              "brow_outer_y", "mouth_w", "mouth_curve", "mouth_open", "upper_lip", "nose_wrinkle")
INSTANCE_FLOATS = 16                # 4 vec4 per face (see renderer.VERTEX_SHADER)
V1_WIDTH, V2_WIDTH = 6, 12          # parameters per row of each face

F32 = NDArray[np.float32]
_SHOWN_LO = np.array([p.drawn[0] for p in V2_PARAMS], dtype=np.float32)
_SHOWN_HI = np.array([p.drawn[1] for p in V2_PARAMS], dtype=np.float32)


def face_geometry(params: NDArray[np.floating]) -> F32:
    """Physical parameters -> right-half features in head radii: rows of 6 (face v1) give
    ``(N, 9)`` (``GEOMETRY_COLUMNS``), rows of 12 (face v2) ``(N, 12)`` (``V2_COLUMNS``)."""
    p = np.asarray(params, dtype=np.float32)
    if p.ndim != 2 or p.shape[1] not in (V1_WIDTH, V2_WIDTH):
        raise ValueError(f"face parameters are rows of {V1_WIDTH} (v1) or {V2_WIDTH} (v2), "
                         f"got shape {p.shape}")
    if p.shape[1] == V2_WIDTH:
        return _v2_geometry(p)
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


def _v2_geometry(p: F32) -> F32:
    out = np.clip(p, _SHOWN_LO, _SHOWN_HI)     # a value past what it shows is drawn as the end
    out[:, 3] = np.tan(np.radians(out[:, 3]))           # lid_angle -> slope
    out[:, 5] += V2_BROW_Y                              # brow ends: offsets -> heights
    out[:, 6] += V2_BROW_Y
    return out


def instance_data(geometry: F32, layout: F32, dim: NDArray[np.floating] | float = 1.0,
                  out: F32 | None = None) -> F32:
    """Per-face draw records ``(N, 16)`` float32 from geometry ``(N, 9)`` (v1) or ``(N, 12)``
    (v2) and a layout (the module's docstring has the record).

    ``layout`` is ``(N, 3)``: centre x, centre y, head radius, in pixels. ``dim`` (scalar or
    ``(N,)``, positive) scales brightness: 1 is normal, lower is dimmed. ``out`` may be a reused
    buffer.
    """
    n = len(geometry)
    rec = out[:n] if out is not None else np.empty((n, INSTANCE_FLOATS), dtype=np.float32)
    rec[:, 0:3] = layout
    if geometry.shape[1] == len(V2_COLUMNS):
        rec[:, 3] = -np.maximum(dim, 1e-3)          # a brightness of 0 would lose its sign
        rec[:, 4:16] = geometry
    else:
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
