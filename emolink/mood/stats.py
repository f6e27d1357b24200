"""One summary of a room: counts and shares per region, the mean point, a density grid.

Everything is computed over the *active* participants (not stale): a stale participant's point is
old news. Stale ones are counted (``n_stale``) and drawn hollow, but they weigh nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .regions import Regions

DENSITY_BINS = 24          # density grid cells per axis over [-1, 1]
DENSITY_SIGMA = 1.2        # Gaussian blur of the density, in cells


@dataclass(frozen=True)
class MoodSummary:
    """A room at time ``t`` (seconds, the caller's clock).

    ``counts`` (R,) int and ``shares`` (R,) float in [0, 1] per region over the ``n_active``
    participants; ``mean`` (d,) the mean active point in map units (zeros for an empty room);
    ``density`` (B, B) float, rows are y from -1 (row 0) to 1, columns x, summing to 1 (or 0);
    ``alerts`` the labels of regions whose alert rule is firing now.
    """

    t: float
    labels: tuple[str, ...]
    n: int
    n_active: int
    counts: NDArray[np.int64]
    shares: NDArray[np.float64]
    mean: NDArray[np.float64]
    density: NDArray[np.float64]
    alerts: tuple[str, ...] = field(default=())

    @property
    def n_stale(self) -> int:
        return self.n - self.n_active

    def share_of(self, label: str) -> float:
        return float(self.shares[self.labels.index(label)])

    def count_of(self, label: str) -> int:
        return int(self.counts[self.labels.index(label)])


def _blur_kernel(sigma: float) -> NDArray[np.float64]:
    r = max(1, int(np.ceil(3 * sigma)))
    k: NDArray[np.float64] = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= k.sum()
    return k


def density_grid(points: NDArray[np.floating], bins: int = DENSITY_BINS,
                 sigma: float = DENSITY_SIGMA) -> NDArray[np.float64]:
    """Blurred 2-D histogram ``(bins, bins)`` of points ``(N, >=2)`` over [-1, 1]^2, sum 1.

    Row index is y (row 0 at y = -1), column index is x. An empty set gives all zeros.
    """
    p = np.asarray(points, dtype=np.float64)
    if len(p) == 0:
        return np.zeros((bins, bins))
    ix = np.clip(((p[:, 0] + 1) * 0.5 * bins).astype(np.intp), 0, bins - 1)
    iy = np.clip(((p[:, 1] + 1) * 0.5 * bins).astype(np.intp), 0, bins - 1)
    h = np.bincount(iy * bins + ix, minlength=bins * bins).reshape(bins, bins).astype(np.float64)
    if sigma > 0:
        # Separable Gaussian blur: a weighted sum of len(k) shifted copies per axis; the border
        # is zero-padded, so density near the map's edge fades rather than wraps.
        k = _blur_kernel(sigma)
        hp = np.pad(h, len(k) // 2)
        rows = np.zeros((hp.shape[0], bins))
        for i, w in enumerate(k):
            rows += w * hp[:, i:i + bins]
        h = np.zeros((bins, bins))
        for i, w in enumerate(k):
            h += w * rows[i:i + bins, :]
    total = float(h.sum())
    return h / total if total > 0 else h


def summarise(points: NDArray[np.floating], stale: NDArray[np.bool_], regions: Regions,
              t: float = 0.0, bins: int = DENSITY_BINS) -> MoodSummary:
    """The summary of a table: points ``(N, d)`` in map units, stale flags ``(N,)``."""
    p = np.asarray(points, dtype=np.float64)
    p = p.reshape(len(stale), p.shape[-1] if p.ndim == 2 else regions.dims)
    active = p[~np.asarray(stale, dtype=bool)]
    counts = np.bincount(regions.classify(active), minlength=len(regions)).astype(np.int64) \
        if len(active) else np.zeros(len(regions), dtype=np.int64)
    k = len(active)
    shares = counts / k if k else np.zeros(len(regions))
    mean = active.mean(axis=0) if k else np.zeros(p.shape[1])
    return MoodSummary(t, regions.labels, len(p), k, counts, shares, mean,
                       density_grid(active, bins))
