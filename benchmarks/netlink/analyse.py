"""From the children's logs to the figures: pure functions of arrays, no I/O.

Times are ``time.monotonic()`` seconds; points are codes ``x << 8 | y`` of the quantised point.
"""

from __future__ import annotations

import bisect
import re
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

CLOSE_LINE = re.compile(r'^emolink_hub_closes(?:_total)?\{([^}]*)\}\s+([0-9.eE+]+)$', re.M)


def spread(values: list[float] | np.ndarray) -> tuple[float, float, float] | None:
    """(p50, p95, max) or None when there is nothing to measure."""
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        return None
    return float(np.percentile(v, 50)), float(np.percentile(v, 95)), float(v.max())


def move_latencies(move_t: np.ndarray, move_q: np.ndarray, seen_t: np.ndarray,
                   seen_q: np.ndarray) -> list[float]:
    """One sender's moves against the points a viewer was shown of it: for each move shown,
    the time from the move to the first showing of it (a move superseded before it was shown
    is never shown). A showing matches the latest move of that point made before it."""
    by_point: dict[int, list[int]] = defaultdict(list)
    for i, q in enumerate(move_q.tolist()):
        by_point[q].append(i)
    shown: dict[int, float] = {}
    for t, q in zip(seen_t.tolist(), seen_q.tolist(), strict=True):
        moves = by_point.get(q)
        if not moves:
            continue
        k = bisect.bisect_right([float(move_t[i]) for i in moves], t) - 1
        if k >= 0 and moves[k] not in shown:
            shown[moves[k]] = t - float(move_t[moves[k]])
    return [shown[i] for i in sorted(shown)]


class History:
    """Every participant's sends, for asking what was true at a time."""

    def __init__(self, pid: np.ndarray, q: np.ndarray, t: np.ndarray) -> None:
        order = np.argsort(t, kind="stable")
        self.t: dict[int, np.ndarray] = {}
        self.q: dict[int, np.ndarray] = {}
        for p in np.unique(pid).tolist():
            sel = order[pid[order] == p]
            self.t[p], self.q[p] = t[sel], q[sel]

    def last(self) -> dict[int, int]:
        return {p: int(q[-1]) for p, q in self.q.items() if len(q)}

    def staleness(self, pid: int, shown: int | None, now: float) -> float | None:
        """How long the view ``shown`` (None: absent) of ``pid`` at ``now`` has been behind:
        0 when it shows the latest send; else the age of the first send it has not shown."""
        t, q = self.t[pid], self.q[pid]
        j = int(np.searchsorted(t, now, side="right")) - 1
        if j < 0:
            return None                       # nothing sent yet: nothing to be behind on
        if shown is not None and q[j] == shown:
            return 0.0
        match = np.flatnonzero(q[:j + 1] == shown) if shown is not None else np.zeros(0, int)
        first_unshown = int(match[-1]) + 1 if match.size else 0
        return now - float(t[first_unshown])


def table_staleness(hist: History, pids: list[int], table_t: np.ndarray, table_n: np.ndarray,
                    table_id: np.ndarray, table_q: np.ndarray, start: float, end: float
                    ) -> list[float]:
    """Staleness of each participant in ``pids`` at every table sample in [start, end]."""
    out: list[float] = []
    offsets = np.concatenate([[0], np.cumsum(table_n)])
    for k, now in enumerate(table_t.tolist()):
        if not start <= now <= end:
            continue
        view = dict(zip(table_id[offsets[k]:offsets[k + 1]].tolist(),
                        table_q[offsets[k]:offsets[k + 1]].tolist(), strict=True))
        for p in pids:
            s = hist.staleness(p, view.get(p), now)
            if s is not None:
                out.append(s)
    return out


def converged(last: dict[int, int], table_t: np.ndarray, table_n: np.ndarray,
              table_id: np.ndarray, table_q: np.ndarray, after: float
              ) -> tuple[int, int, float | None]:
    """(participants whose last point the final view shows, participants, seconds after
    ``after`` at which the view first showed every last point; None if it never did)."""
    offsets = np.concatenate([[0], np.cumsum(table_n)])
    first: float | None = None
    matched = 0
    for k, now in enumerate(table_t.tolist()):
        view = dict(zip(table_id[offsets[k]:offsets[k + 1]].tolist(),
                        table_q[offsets[k]:offsets[k + 1]].tolist(), strict=True))
        matched = sum(view.get(p) == q for p, q in last.items())
        if now >= after and matched == len(last) and first is None:
            first = now - after
    return matched, len(last), first


def hub_cuts(metrics0: str, metrics1: str) -> int:
    """Connections the hub closed itself between two scrapes (closes whose reason is not
    'peer', the client's own close or loss)."""
    def cut(text: str) -> float:
        total = 0.0
        for labels, value in CLOSE_LINE.findall(text):
            if 'reason="peer"' not in labels:
                total += float(value)
        return total
    return int(round(cut(metrics1) - cut(metrics0)))


@dataclass
class StallView:
    """One client across one stall: when it noticed, when it was back, its ids."""

    noticed_s: float | None       # after the stall's start
    back_s: float | None          # after the link's return: joined again on a new connection
    ids: list[int]                # participant ids (WELCOME) seen from before to after


def stall_view(states: np.ndarray, column: int, start: float, end: float, until: float
               ) -> StallView:
    """``states`` rows: t, then (stalled, reconnects, pid) per client; ``column`` the client's
    first column. Looks from ``start`` to ``until``."""
    t = states[:, 0]
    stalled, reconnects, pid = (states[:, column + i] for i in range(3))
    window = (t >= start) & (t <= until)
    before = states[(t < start)]
    r0 = before[-1, column + 1] if len(before) else 0.0
    noticed = np.flatnonzero(window & (stalled > 0))
    noticed_s = float(t[noticed[0]] - start) if noticed.size else None
    back = np.flatnonzero(window & (t >= end) & (stalled == 0) & (reconnects > r0))
    back_s = float(t[back[0]] - end) if back.size else None
    ids: list[int] = []
    for p in pid[(t <= until)].tolist():
        if p and (not ids or ids[-1] != int(p)):
            ids.append(int(p))
    return StallView(noticed_s, back_s, ids)


def fresh_after(move_t: np.ndarray, move_q: np.ndarray, seen_t: np.ndarray,
                seen_q: np.ndarray, back: float) -> float | None:
    """Seconds after ``back`` (the link's return) until the viewer is shown the sender's point
    as it was at ``back`` or a later one."""
    j = int(np.searchsorted(move_t, back, side="right")) - 1
    if j < 0:
        return None
    later = {int(q): i for i, q in enumerate(move_q.tolist()) if i >= j}
    for t, q in zip(seen_t.tolist(), seen_q.tolist(), strict=True):
        if t >= back and q in later and float(move_t[later[q]]) <= t:
            return float(t) - back
    return None
