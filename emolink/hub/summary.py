"""The room's summary, computed once at the hub: pure numpy, no I/O, the clock passed in.

A room of 10,000 cannot send every point to every viewer, and a teacher's overview does not
need them: it needs how many are here and quiet, how many sit in each region of the map, where
the room's mean point is and how spread out, and a coarse density. ``summarise`` computes that
from the room's participant table as arrays (``(N, dims)`` quantised points, ``(N,)`` stale
flags), with no Python loop over participants. ``SummaryClock`` decides when it goes out: at
most once every ``SUMMARY_INTERVAL_S`` and only when it changed; the bytes are encoded once and
shared by every viewer that gets them. ``members_page`` answers a MEMBERS request.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ..mood.regions import Regions
from ..protocol import (
    MAX_REGIONS,
    Q_MAX,
    SUMMARY_GRID,
    Members,
    Summary,
    dequantise,
)

SUMMARY_INTERVAL_S = 1.0      # a room's SUMMARY goes out at most this often (when it changed)
NEUTRAL_Q = 127               # a participant who has sent no point sits at the neutral point


def regions_for(dims: int) -> Regions:
    """The regions a hub counts in a room of ``dims`` axes (the overview's: the paper's map in
    2-D, Ekman's six in 3-D)."""
    regions = Regions.builtin("paper" if dims == 2 else "ekman3d")
    assert len(regions) <= MAX_REGIONS
    return regions


def table(records: Sequence[bytes | None], dims: int) -> NDArray[np.uint8]:
    """Participant records (id + q, None for no point yet) -> quantised points ``(N, dims)``."""
    neutral = bytes(2) + bytes((NEUTRAL_Q,)) * dims
    joined = b"".join(r if r is not None else neutral for r in records)
    flat = np.frombuffer(joined, dtype=np.uint8).reshape(len(records), 2 + dims)
    q: NDArray[np.uint8] = flat[:, 2:]
    return q


def summarise(tick: int, q: NDArray[np.uint8], stale: NDArray[np.bool_], regions: Regions,
              participants: int | None = None) -> Summary:
    """The SUMMARY of a table: quantised points ``q`` ``(N, dims)``, stale flags ``(N,)``;
    ``participants`` room-wide if more than the table holds (a cluster's unseen ones)."""
    n = len(q)
    active = q[~stale]
    k = len(active)
    counts = np.zeros(len(regions), dtype=np.int64)
    dims = q.shape[1]
    mean_q = bytes((NEUTRAL_Q,)) * dims
    spread_q = bytes(dims)
    grid = np.zeros(SUMMARY_GRID * SUMMARY_GRID, dtype=np.int64)
    if k:
        v = dequantise(active).astype(np.float64)
        counts = np.bincount(regions.classify(v), minlength=len(regions))
        mean = v.mean(axis=0)
        mean_q = np.rint((np.clip(mean, -1.0, 1.0) + 1.0) * 127.0).astype(np.uint8).tobytes()
        spread_q = np.rint(np.clip(v.std(axis=0), 0.0, 1.0) * Q_MAX).astype(np.uint8).tobytes()
        # Cells over [-1, 1]: q 0..254 -> 0..SUMMARY_GRID-1 (integer arithmetic, exact).
        cell = active[:, :2].astype(np.intp) * SUMMARY_GRID // (Q_MAX + 1)
        grid = np.bincount(cell[:, 1] * SUMMARY_GRID + cell[:, 0],
                           minlength=SUMMARY_GRID * SUMMARY_GRID)
    top = int(grid.max())
    scaled = np.where(grid > 0, np.maximum(1, (grid * 255 + top // 2) // max(top, 1)), 0)
    total = max(n, participants or 0)
    return Summary(tick, total, int(n - k), tuple(regions.labels),
                   tuple(int(c) for c in counts), mean_q, spread_q,
                   scaled.astype(np.uint8).tobytes())


def _content(s: Summary) -> tuple[object, ...]:
    return (s.participants, s.quiet, s.counts, s.mean, s.spread, s.grid)


class SummaryClock:
    """When a room's SUMMARY goes out: ``due(now)`` says whether one may be computed now (at
    most every ``interval``), ``offer(summary, now)`` the bytes to send, or None when nothing
    changed since the last one sent (its bytes are kept for a viewer that subscribes later)."""

    def __init__(self, interval: float = SUMMARY_INTERVAL_S) -> None:
        self.interval = interval
        self.last_at = float("-inf")
        self.last: Summary | None = None
        self.data: bytes | None = None
        self.computed = 0           # summaries computed (the benchmark's summary cost)

    def due(self, now: float) -> bool:
        return now - self.last_at >= self.interval

    def offer(self, summary: Summary, now: float) -> bytes | None:
        self.last_at = now
        self.computed += 1
        if self.last is not None and _content(self.last) == _content(summary):
            return None
        self.last, self.data = summary, summary.serialize()
        return self.data


def members_page(region: int, region_of: NDArray[np.intp], ids: Sequence[int],
                 names: Sequence[str], offset: int, count: int) -> Members:
    """The MEMBERS answer: of participants ``ids``/``names`` (seat order; the active ones only)
    whose region is ``region_of``, the ``count`` from ``offset``."""
    hits = np.flatnonzero(region_of == region)
    page = hits[offset:offset + count]
    return Members(region, offset, len(hits), tuple((ids[i], names[i]) for i in page))
