"""The six face parameters: their meaning, physical unit and range.

Lengths are in head radii (the head sphere has radius 1); angles are in degrees. The network works
on values normalised to [0, 1] over each parameter's range: ``n = (v - lo) / (hi - lo)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class FaceParam:
    """One face parameter: ``name`` as used in teaching files, its unit and range."""

    name: str
    unit: str
    lo: float
    hi: float
    meaning: str


FACE_PARAMS: tuple[FaceParam, ...] = (
    FaceParam("eye_width", "head radii", 0.06, 0.20,
              "horizontal semi-axis of each eye ellipsoid"),
    FaceParam("eye_height", "head radii", 0.02, 0.24,
              "vertical semi-axis of each eye ellipsoid (small = squint, large = wide open)"),
    FaceParam("brow_offset", "head radii", -0.12, 0.16,
              "vertical shift of both brows from their rest line; up is positive"),
    FaceParam("brow_angle", "degrees", -35.0, 35.0,
              "tilt of each brow; positive raises the inner ends (worry), negative lowers "
              "them (anger)"),
    FaceParam("mouth_offset", "head radii", -0.12, 0.12,
              "vertical shift of the mouth centre from its rest line; up is positive"),
    FaceParam("mouth_angle", "degrees", -40.0, 40.0,
              "angle of each mouth half from horizontal; positive lifts the corners (smile), "
              "negative drops them (a frown like 'he')"),
)
PARAM_NAMES: tuple[str, ...] = tuple(p.name for p in FACE_PARAMS)
N_PARAMS = len(FACE_PARAMS)

_LO = np.array([p.lo for p in FACE_PARAMS], dtype=np.float64)
_SPAN = np.array([p.hi - p.lo for p in FACE_PARAMS], dtype=np.float64)
_LO32, _SPAN32 = _LO.astype(np.float32), _SPAN.astype(np.float32)


def normalise(physical: NDArray[np.floating]) -> NDArray[np.float64]:
    """Physical values ``(..., 6)`` to [0, 1] per parameter (not clipped)."""
    return (np.asarray(physical, dtype=np.float64) - _LO) / _SPAN


def denormalise(normalised: NDArray[np.floating]) -> NDArray[np.float32]:
    """Normalised values ``(..., 6)`` in [0, 1] to physical units, float32."""
    out = np.asarray(normalised, dtype=np.float32) * _SPAN32
    out += _LO32
    return out
