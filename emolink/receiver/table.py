"""``ParticipantTable``: everyone in a room, held in numpy arrays for the batched model.

Rows ``0..n-1`` are live; a leave moves the last row into the hole, so the arrays stay dense and
the model and renderer can take ``points[:n]`` whole. ``row_of`` maps participant id -> row for
vectorised frame application.
"""

from __future__ import annotations

import numpy as np

from ..protocol import MAX_ID, Frame, dequantise

INITIAL_CAPACITY = 64


class ParticipantTable:
    """Ids, names, points ``(n, dims)`` float32, last update times (s) and stale flags."""

    def __init__(self, dims: int = 2) -> None:
        self.dims = dims
        self.n = 0
        self.ids = np.zeros(INITIAL_CAPACITY, dtype=np.int32)
        self.q = np.full((INITIAL_CAPACITY, dims), 127, dtype=np.uint8)
        self.points = np.zeros((INITIAL_CAPACITY, dims), dtype=np.float32)
        self.last_update = np.zeros(INITIAL_CAPACITY, dtype=np.float64)
        self.stale = np.zeros(INITIAL_CAPACITY, dtype=bool)
        self.names: list[str] = []
        self.row_of = np.full(MAX_ID + 1, -1, dtype=np.int32)
        self.version = 0          # bumps on every join or leave (layouts re-flow on it)
        self.updates = 0          # point updates applied

    def clear(self, dims: int | None = None) -> None:
        self.__init__(self.dims if dims is None else dims)  # type: ignore[misc]

    def __len__(self) -> int:
        return self.n

    def _grow(self) -> None:
        cap = len(self.ids) * 2
        self.ids = np.resize(self.ids, cap)
        self.q = np.resize(self.q, (cap, self.dims))
        self.points = np.resize(self.points, (cap, self.dims))
        self.last_update = np.resize(self.last_update, cap)
        self.stale = np.resize(self.stale, cap)

    def _add(self, pid: int, name: str, now: float) -> None:
        row = self.row_of[pid]
        if row >= 0:
            self.names[row] = name
            return
        if self.n == len(self.ids):
            self._grow()
        row = self.n
        self.ids[row] = pid
        self.q[row] = 127
        self.points[row] = 0.0
        self.last_update[row] = now
        self.stale[row] = False
        self.names.append(name)
        self.row_of[pid] = row
        self.n += 1

    def _remove(self, pid: int) -> None:
        row = int(self.row_of[pid])
        if row < 0:
            return
        last = self.n - 1
        if row != last:
            for arr in (self.ids, self.q, self.points, self.last_update, self.stale):
                arr[row] = arr[last]
            self.names[row] = self.names[last]
            self.row_of[self.ids[row]] = row
        self.names.pop()
        self.row_of[pid] = -1
        self.n -= 1

    def apply(self, frame: Frame, now: float) -> None:
        """Apply one FRAME: joins, then points, then stale marks, then leaves."""
        if frame.full:
            self.clear()
        for pid, name in frame.joins:
            self._add(pid, name, now)
        if frame.joins or frame.leaves or frame.full:
            self.version += 1
        rec = frame.records(self.dims)
        rows = self.row_of[rec["id"].astype(np.int32)]
        known = rows >= 0                  # points for ids we never saw joining are ignored
        rows = rows[known]
        self.q[rows] = rec["q"][known]
        self.points[rows] = dequantise(rec["q"][known])
        self.last_update[rows] = now
        self.stale[rows] = False
        self.updates += len(rows)
        if frame.stale:
            srows = self.row_of[np.array(frame.stale, dtype=np.int32)]
            self.stale[srows[srows >= 0]] = True
        for pid in frame.leaves:
            self._remove(pid)

    def point_of(self, pid: int) -> bytes | None:
        """The quantised point of participant ``pid``, or None if absent."""
        row = self.row_of[pid]
        return None if row < 0 else self.q[row].tobytes()

    def snapshot(self) -> dict[int, bytes]:
        """``{id: quantised point}`` for every participant (for checks and tests)."""
        return {int(self.ids[i]): self.q[i].tobytes() for i in range(self.n)}
