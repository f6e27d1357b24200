"""Motions for simulated and scripted senders: a wander through the emotions, and CSV paths."""

from __future__ import annotations

import csv
import math
import random
from pathlib import Path

from ..errors import EmolinkError

# Places a wanderer heads for: the paper's four emotions and neutral, plus blends between.
WAYPOINTS: tuple[tuple[float, float], ...] = (
    (1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0), (0.0, 0.0),
    (0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0), (0.5, 0.5), (-0.5, -0.5),
)


class Wander:
    """A smooth walk: glide (smoothstep easing) to a random waypoint, rest, pick another.

    ``at(t)`` gives the point at time ``t`` seconds; deterministic for a given seed.
    """

    def __init__(self, seed: int = 0, glide: tuple[float, float] = (1.0, 3.0),
                 rest: tuple[float, float] = (0.3, 2.0)) -> None:
        self.rng = random.Random(seed)
        self.glide, self.rest = glide, rest
        self.start = self.rng.choice(WAYPOINTS)
        # Never the start again: a walk whose first target is where it stands would stand still
        # for a whole glide (seed 0 did, for 3 s).
        self.target = self.rng.choice([w for w in WAYPOINTS if w != self.start])
        self.t0 = 0.0
        self.t1 = self.rng.uniform(*glide)
        self.t2 = self.t1 + self.rng.uniform(*rest)

    def at(self, t: float) -> tuple[float, float]:
        while t >= self.t2:
            self.start, self.t0 = self.target, self.t2
            self.target = self.rng.choice([w for w in WAYPOINTS if w != self.start])
            self.t1 = self.t0 + self.rng.uniform(*self.glide)
            self.t2 = self.t1 + self.rng.uniform(*self.rest)
        u = min(1.0, max(0.0, (t - self.t0) / (self.t1 - self.t0)))
        s = u * u * (3.0 - 2.0 * u)
        return (self.start[0] + (self.target[0] - self.start[0]) * s,
                self.start[1] + (self.target[1] - self.start[1]) * s)


def load_path(path: str | Path) -> list[tuple[float, tuple[float, ...]]]:
    """A CSV of ``t,x,y[,z]`` rows (seconds, coordinates; a header row is allowed)."""
    rows: list[tuple[float, tuple[float, ...]]] = []
    try:
        with open(path, newline="", encoding="utf-8") as f:
            for n, row in enumerate(csv.reader(f), 1):
                if not row or row[0].strip().startswith("#"):
                    continue
                try:
                    values = [float(v) for v in row]
                except ValueError:
                    if n == 1:
                        continue        # a header
                    raise EmolinkError(f"{path}:{n}: expected numbers t,x,y[,z]") from None
                if len(values) not in (3, 4) or not all(map(math.isfinite, values)):
                    raise EmolinkError(f"{path}:{n}: expected t,x,y[,z]")
                rows.append((values[0], tuple(values[1:])))
    except OSError as exc:
        raise EmolinkError(f"{path}: cannot read ({exc.strerror})") from None
    if not rows:
        raise EmolinkError(f"{path}: no points")
    return rows
