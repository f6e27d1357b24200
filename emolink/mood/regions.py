"""Regions of the emotion map, named by the teaching set's labels.

Two ways to cut the map, both a vectorised lookup from points ``(N, d)`` to region indices
``(N,)``:

- *nearest*: each point belongs to its nearest teaching face (Euclidean, in map units);
- *quadrants*: for a 2-axis set whose faces sit at the four corners (the paper's map), each
  quadrant is named by its corner's face, and a disc of ``neutral_radius`` around the centre by
  the face at the centre. Nearest-face cells would give neutral the whole diamond
  ``|x| + |y| < 1``, half the map, which is not how anyone reads it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..model import TeachingSet, load_teaching

NEUTRAL_RADIUS = 0.3      # map units: the centre disc of the quadrant cut


@dataclass(frozen=True)
class Regions:
    """``labels`` (R,), ``centres`` (R, d) in map units; ``mode`` "nearest" or "quadrants"."""

    labels: tuple[str, ...]
    centres: NDArray[np.float64]
    mode: str = "nearest"
    neutral_radius: float = NEUTRAL_RADIUS
    centre_index: int = -1     # quadrants: the region of the centre disc, -1 for none

    @property
    def dims(self) -> int:
        return int(self.centres.shape[1])

    def __len__(self) -> int:
        return len(self.labels)

    def index(self, label: str) -> int:
        """The index of region ``label``; ValueError naming the known ones if absent."""
        if label not in self.labels:
            raise ValueError(f"no region {label!r}; regions are {', '.join(self.labels)}")
        return self.labels.index(label)

    @classmethod
    def from_teaching(cls, teaching: TeachingSet, mode: str = "auto",
                      neutral_radius: float = NEUTRAL_RADIUS) -> Regions:
        """Regions of a teaching set; ``mode`` "auto" picks quadrants where they fit."""
        pts = np.asarray(teaching.points, dtype=np.float64)
        corners = (np.abs(np.abs(pts) - 1.0) < 1e-9).all(axis=1)
        centre = np.flatnonzero((np.abs(pts) < 1e-9).all(axis=1))
        fits = (teaching.dims == 2 and int(corners.sum()) == 4 and
                len({tuple(np.sign(p)) for p in pts[corners]}) == 4)
        if mode == "quadrants" and not fits:
            raise ValueError(f"teaching set {teaching.name!r} has no face in each corner")
        if mode not in ("auto", "nearest", "quadrants"):
            raise ValueError(f"region mode must be auto, nearest or quadrants, not {mode!r}")
        if mode == "nearest" or not fits:
            return cls(teaching.labels, pts, "nearest")
        keep = np.flatnonzero(corners)
        if len(centre):
            keep = np.append(keep, centre[0])
        labels = tuple(teaching.labels[i] for i in keep)
        return cls(labels, pts[keep], "quadrants", neutral_radius,
                   len(keep) - 1 if len(centre) else -1)

    @classmethod
    def builtin(cls, name: str = "paper") -> Regions:
        return cls.from_teaching(load_teaching(name))

    def classify(self, points: NDArray[np.floating]) -> NDArray[np.intp]:
        """Region index ``(N,)`` of each point ``(N, d)``; extra or missing axes are ignored."""
        p = np.asarray(points, dtype=np.float64)
        if p.size == 0:                        # nobody: no axis length to reshape by
            return np.zeros(0, dtype=np.intp)
        p = p.reshape(-1, p.shape[-1])
        d = min(self.dims, p.shape[1])
        if self.mode == "nearest":
            diff = p[:, None, :d] - self.centres[None, :, :d]
            nearest: NDArray[np.intp] = np.argmin((diff * diff).sum(axis=2), axis=1)
            return nearest
        # Quadrants: match the signs of (x, y) to the corner faces' signs; ties (x == 0) go up
        # and right, so every point has exactly one quadrant.
        sx = np.where(p[:, 0] >= 0, 1.0, -1.0)
        sy = np.where(p[:, 1] >= 0, 1.0, -1.0)
        corner = self.centres[:4] if self.centre_index >= 0 else self.centres
        match = (corner[None, :, 0] == sx[:, None]) & (corner[None, :, 1] == sy[:, None])
        out = np.argmax(match, axis=1)
        if self.centre_index >= 0:
            near = np.hypot(p[:, 0], p[:, 1]) < self.neutral_radius
            out = np.where(near, self.centre_index, out)
        result: NDArray[np.intp] = out.astype(np.intp)
        return result
