"""Smoothing: shown points glide toward the latest received points, all at once on arrays.

Each frame moves every shown point a fraction ``1 - exp(-dt / tau)`` of the way to its target.
The fraction is in (0, 1), so a point never overshoots, and it converges geometrically whatever
the frame rate; with updates arriving at 10 Hz, or late, faces move without jumps.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..protocol import MAX_ID

DEFAULT_TAU_S = 0.08   # time constant: 63% of the way in 80 ms, 99% in ~0.37 s


class Smoother:
    """Shown points ``(n, d)`` float32, kept in the same row order as the participant ids."""

    def __init__(self, dims: int = 2, tau: float = DEFAULT_TAU_S) -> None:
        self.tau = tau
        self.ids = np.zeros(0, dtype=np.int32)
        self.shown = np.zeros((0, dims), dtype=np.float32)
        self._row_of = np.full(MAX_ID + 1, -1, dtype=np.int32)
        self._targets = self.shown

    def update(self, ids: NDArray[np.integer], targets: NDArray[np.floating],
               dt: float) -> NDArray[np.float32]:
        """Advance by ``dt`` seconds toward ``targets`` ``(n, d)`` for ``ids`` ``(n,)``.

        Rows whose id is new start at their target (a newcomer appears where they are); rows of
        ids that left are dropped.
        """
        rows_ids = np.asarray(ids, dtype=np.int32)
        targets = np.asarray(targets, dtype=np.float32)
        if not np.array_equal(rows_ids, self.ids):
            old_rows = self._row_of[rows_ids]
            shown = targets.copy()
            known = old_rows >= 0
            if len(self.shown) and self.shown.shape[1] == targets.shape[1]:
                shown[known] = self.shown[old_rows[known]]
            self._row_of[self.ids] = -1
            self._row_of[rows_ids] = np.arange(len(rows_ids), dtype=np.int32)
            self.ids, self.shown = rows_ids.copy(), shown
        alpha = np.float32(1.0 - np.exp(-max(dt, 0.0) / self.tau))
        self._targets = targets
        self.shown += (targets - self.shown) * alpha
        return self.shown

    def settle(self, eps: float) -> bool:
        """If every shown point is within ``eps`` of its target, snap them there and return
        True (nothing moves any more); else False. Geometric approach never quite arrives."""
        if len(self.shown) and float(np.abs(self._targets - self.shown).max()) > eps:
            return False
        if len(self.shown):
            self.shown[:] = self._targets
        return True
