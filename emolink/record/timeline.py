"""A recording as the room over time: table samples, per-participant tracks, the final state.

Participants are *keys*: one per (epoch, id) that joined, numbered in order of joining, with the
name they joined under (``names[key]``). A restarted hub gives everyone new keys.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..protocol import MAX_ID, Entered, Frame, Welcome
from ..receiver.table import ParticipantTable
from .mcapio import Recording

SAMPLE_S = 1.0


@dataclass
class Sample:
    """The room at ``t`` s (since the Unix epoch): ``keys`` (n,), ``points`` (n, d) map units,
    ``stale`` (n,)."""

    t: float
    keys: NDArray[np.int64]
    points: NDArray[np.float32]
    stale: NDArray[np.bool_]


@dataclass
class Timeline:
    """``names`` per key; ``samples`` every ``step`` s; ``events``: every point update as
    parallel arrays ``t`` (s), ``key``, ``q`` (M, dims) uint8; ``joined``/``left`` (s) per key
    (NaN: still there at the end); ``final``: {key: q} at the end of the recording."""

    dims: int
    step: float
    names: list[str] = field(default_factory=list)
    epochs: list[int] = field(default_factory=list)
    samples: list[Sample] = field(default_factory=list)
    t: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    key: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    q: NDArray[np.uint8] = field(default_factory=lambda: np.zeros((0, 2), np.uint8))
    joined: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    left: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    final: dict[int, bytes] = field(default_factory=dict)
    entered: dict[int, float] = field(default_factory=dict)   # key -> when (s) it entered its
    #   region, as the hub said when the recorder joined (ENTERED): before the recording began

    def final_by_name(self) -> dict[str, bytes]:
        """{name: quantised point} of everyone present at the end."""
        return {self.names[k]: q for k, q in self.final.items()}


def build_timeline(rec: Recording, step: float = SAMPLE_S) -> Timeline:
    """Apply the recording's frames in order to a table, sampling it every ``step`` seconds."""
    dims = rec.dims
    tl = Timeline(dims, step)
    table = ParticipantTable(dims)
    key_of = np.full(MAX_ID + 1, -1, dtype=np.int64)      # this epoch's id -> key
    joined: list[float] = []
    left: list[float] = []
    ts: list[NDArray[np.float64]] = []
    keys: list[NDArray[np.int64]] = []
    qs: list[NDArray[np.uint8]] = []
    next_sample: float | None = None

    def sample(t: float) -> None:
        n = table.n
        tl.samples.append(Sample(t, key_of[table.ids[:n]].copy(), table.points[:n].copy(),
                                 table.stale[:n].copy()))

    def leave(pids: NDArray[np.int64], t: float) -> None:
        for k in key_of[pids]:
            if k >= 0 and np.isnan(left[k]):
                left[k] = t

    for t, msg in rec.messages:
        while next_sample is not None and t > next_sample:   # a sample includes its instant
            sample(next_sample)
            next_sample += step
        if isinstance(msg, Welcome):
            leave(table.ids[:table.n].astype(np.int64), t)  # a new epoch: everyone is new
            tl.epochs.append(msg.epoch)
            table.clear(msg.dims)
            key_of[:] = -1
            continue
        if isinstance(msg, Entered):
            for pid, age in msg.entries:
                if key_of[pid] >= 0:
                    tl.entered.setdefault(int(key_of[pid]), t - age)
            continue
        if not isinstance(msg, Frame):
            continue
        if next_sample is None:
            next_sample = t
        if msg.full:
            present = table.ids[:table.n].astype(np.int64)
            leave(present[~np.isin(present, [pid for pid, _ in msg.joins])], t)
        for pid, name in msg.joins:
            if key_of[pid] < 0:
                key_of[pid] = len(tl.names)
                tl.names.append(name)
                joined.append(t)
                left.append(float("nan"))
        table.apply(msg, t)
        rec_arr = msg.records(dims)
        if len(rec_arr):
            k = key_of[rec_arr["id"].astype(np.int64)]
            known = k >= 0
            ts.append(np.full(int(known.sum()), t))
            keys.append(k[known])
            qs.append(rec_arr["q"][known])
        leave(np.array(msg.leaves, dtype=np.int64), t)
    while next_sample is not None and next_sample <= rec.messages[-1][0] + 1e-9:
        sample(next_sample)
        next_sample += step
    tl.joined, tl.left = np.array(joined), np.array(left)
    if ts:
        tl.t, tl.key, tl.q = np.concatenate(ts), np.concatenate(keys), np.concatenate(qs)
    else:
        tl.q = np.zeros((0, dims), np.uint8)
    n = table.n
    tl.final = {int(key_of[pid]): table.q[i].tobytes()
                for i, pid in enumerate(table.ids[:n]) if key_of[pid] >= 0}
    return tl




def parse_offset(text: str) -> float:
    """Seconds from ``S``, ``M:SS`` or ``H:MM:SS`` (elapsed time into a recording)."""
    parts = text.strip().split(":")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"a time into the recording looks like 90, 1:30 or 1:02:03, not "
                         f"{text!r}") from None
    if not 1 <= len(values) <= 3 or any(v < 0 or not np.isfinite(v) for v in values):
        raise ValueError(f"a time into the recording looks like 90, 1:30 or 1:02:03, not "
                         f"{text!r}")
    seconds = 0.0
    for v in values:
        seconds = seconds * 60 + v
    return seconds


def window(tl: Timeline, from_s: float = 0.0, to_s: float | None = None) -> Timeline:
    """The part of ``tl`` from ``from_s`` to ``to_s`` seconds after its first join: those
    present at ``from_s`` join then, at the point they last had; later events as they were;
    those still there at ``to_s`` stay to the end (``left`` NaN)."""
    if not len(tl.joined):
        return tl
    t0 = float(np.nanmin(tl.joined))
    start = t0 + from_s
    end = t0 + to_s if to_s is not None else np.inf
    if end <= start:
        raise ValueError("--to must come after --from")
    keep_point = (tl.t >= start) & (tl.t <= end)
    # The last point of each key before the window, replayed at its start.
    before = np.flatnonzero(tl.t < start)
    last_before: dict[int, int] = {int(tl.key[i]): int(i) for i in before}
    present = (tl.joined <= end) & ~(tl.left < start)
    carried = np.array([i for k, i in last_before.items() if present[k]], dtype=np.intp)
    idx = np.concatenate([carried, np.flatnonzero(keep_point)]).astype(np.intp)
    t = tl.t[idx].copy()
    t[: len(carried)] = start
    joined = np.where(present, np.maximum(tl.joined, start), np.inf)
    # Those still there at the end stay (NaN), as at a recording's end: replay lingers them.
    left = np.where(present & ~(tl.left > end), tl.left, np.nan)
    samples = [s for s in tl.samples if start <= s.t <= end]
    out = Timeline(tl.dims, tl.step, list(tl.names), list(tl.epochs), samples, t, tl.key[idx],
                   tl.q[idx], joined, left, {})
    final_idx: dict[int, int] = {int(out.key[i]): i for i in range(len(out.t))}
    gone = ~np.isnan(left) & (left < end)
    out.final = {k: bytes(out.q[i]) for k, i in final_idx.items() if not gone[k]}
    return out
