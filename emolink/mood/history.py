"""The room's mean point over the last minutes: a fixed ring of samples for the sparkline."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

HISTORY_S = 300.0          # the sparkline spans the last 5 minutes
SAMPLE_S = 1.0             # one sample a second


class MeanHistory:
    """Samples of the mean point, at most one per ``sample_s`` seconds, for ``span_s`` seconds.

    ``values()`` gives ``(times (K,), means (K, d))``, oldest first, K <= span_s / sample_s.
    """

    def __init__(self, dims: int = 2, span_s: float = HISTORY_S, sample_s: float = SAMPLE_S
                 ) -> None:
        self.sample_s = sample_s
        self.capacity = max(2, int(round(span_s / sample_s)))
        self.times = np.zeros(self.capacity)
        self.means = np.zeros((self.capacity, dims))
        self.count = 0           # samples ever added
        self._last = float("-inf")

    def add(self, t: float, mean: NDArray[np.floating]) -> bool:
        """Record ``mean`` (d,) at time ``t`` s unless the last sample is under sample_s old."""
        if t - self._last < self.sample_s * 0.999:
            return False
        i = self.count % self.capacity
        self.times[i] = t
        m = np.asarray(mean, dtype=np.float64)[: self.means.shape[1]]
        self.means[i, : len(m)] = m
        self.count += 1
        self._last = t
        return True

    def values(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        k = min(self.count, self.capacity)
        order = (np.arange(k) + (self.count - k)) % self.capacity
        return self.times[order].copy(), self.means[order].copy()
