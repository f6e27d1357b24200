"""When each participant entered the region it is in, for the desktop overview's alert "since"
(protocol.md, ENTERED): seeded by the hub's ENTERED (a viewer that starts late, or reconnects),
then kept from the points the viewer sees. The twin of ``mood.js``'s ``EntryClock`` (the web
grid's) and of the report's ``EntryTimes``. Pure: the times are the caller's clock's.

``held_since(ids, reg, stale, r, k)``: the time region ``r`` has held ``k`` of its active
members from, the k-th earliest entry among them (None when it has fewer).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import NDArray

MAX_SEEDS = 70_000          # ids are 1..65535: a seed per id at most, and some slack


class EntryClock:
    def __init__(self) -> None:
        self.region: dict[int, int] = {}
        self.since: dict[int, float] = {}
        self.seeds: dict[int, float] = {}

    def clear(self) -> None:
        """A new connection (a new epoch: ids mean other people): forget everything."""
        self.region.clear()
        self.since.clear()
        self.seeds.clear()

    def seed(self, entries: Iterable[tuple[int, int]], t: float) -> None:
        """The hub's ENTERED, received at ``t``: (id, seconds in its region) pairs."""
        for pid, age in entries:
            if len(self.seeds) < MAX_SEEDS or pid in self.seeds:
                self.seeds[pid] = t - age

    def update(self, ids: NDArray[np.integer], reg: NDArray[np.intp], t: float) -> None:
        """The rows' ids and regions at ``t``: who is in another region than last seen
        entered it now (a first look takes the hub's seed); who is gone is forgotten."""
        id_list, reg_list = ids.tolist(), reg.tolist()
        here = set(id_list)
        for pid in [p for p in self.region if p not in here]:
            del self.region[pid], self.since[pid]
        for pid, r in zip(id_list, reg_list, strict=True):
            seed = self.seeds.pop(pid, None)
            if self.region.get(pid) != r:
                first = pid not in self.region
                self.region[pid] = r
                self.since[pid] = min(seed, t) if first and seed is not None else t
            elif seed is not None:               # a seed after the first look
                self.since[pid] = min(self.since[pid], seed)

    def held_since(self, ids: NDArray[np.integer], reg: NDArray[np.intp],
                   stale: NDArray[np.bool_], r: int, k: int) -> float | None:
        if k < 1:
            return None
        times = sorted(self.since[pid] for pid, rr, s in
                       zip(ids.tolist(), reg.tolist(), stale.tolist(), strict=True)
                       if rr == r and not s and pid in self.since)
        return times[k - 1] if len(times) >= k else None
