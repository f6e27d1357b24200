"""The study's plan, its answers and their CSV rows: pure, no I/O.

A *stimulus* is a point on the map whose face is shown: a teaching face (kind ``face``, the
intended word its label) or the midpoint of two faces that share a blend group (kind
``between``, shown as ``a+b``: no word is right). A participant's plan is every stimulus at every
chosen size, in an order drawn from the participant's seed. The page sends, per trial, the word
picked (a label or ``NONE``), the point where the face was placed and the time taken; the truth
(the point, the size, what was shown) comes from the plan the server holds, never from the page.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import EmolinkError
from ..model.teaching import TeachingSet

NONE = "none of these"
KINDS = ("face", "between")
MIN_SIZE, MAX_SIZE = 16, 320          # face diameters in CSS pixels
MAX_SIZES = 6
MAX_MS = 3_600_000                    # an answer's time, at most an hour
COLUMNS = ("participant", "set", "trial", "size", "kind", "shown", "true_x", "true_y", "true_z",
           "word", "placed_x", "placed_y", "placed_z", "ms")


class StudyError(EmolinkError):
    """A plan that cannot be made, or an answer or CSV row that breaks the format."""


@dataclass(frozen=True)
class Stimulus:
    kind: str                         # "face" or "between"
    shown: str                        # the label, or "a+b" for a midpoint
    point: tuple[float, ...]          # (dims,) map units


@dataclass(frozen=True)
class Trial:
    index: int                        # the order shown, from 0
    stimulus: Stimulus
    size: int                         # the face's diameter, CSS pixels


def words(ts: TeachingSet) -> tuple[str, ...]:
    """What a participant may pick: the set's labels, then ``NONE``."""
    if NONE in ts.labels:
        raise StudyError(f"teaching set {ts.name}: a label may not be {NONE!r}")
    return (*ts.labels, NONE)


def stimuli(ts: TeachingSet) -> list[Stimulus]:
    """The teaching faces, then the midpoint of every edge of the set's blend groups."""
    out = [Stimulus("face", label, tuple(float(v) for v in ts.points[i]))
           for i, label in enumerate(ts.labels)]
    for a, b in ts.edges():
        mid = (ts.points[a] + ts.points[b]) / 2
        out.append(Stimulus("between", f"{ts.labels[a]}+{ts.labels[b]}",
                            tuple(float(v) for v in mid)))
    return out


def check_sizes(sizes: Sequence[int]) -> tuple[int, ...]:
    if not 1 <= len(sizes) <= MAX_SIZES or len(set(sizes)) != len(sizes):
        raise StudyError(f"give 1 to {MAX_SIZES} different sizes")
    for s in sizes:
        if not MIN_SIZE <= s <= MAX_SIZE:
            raise StudyError(f"a size is {MIN_SIZE} to {MAX_SIZE} px, not {s}")
    return tuple(sizes)


def make_plan(ts: TeachingSet, sizes: Sequence[int], seed: int) -> tuple[Trial, ...]:
    """Every stimulus at every size, shuffled by ``seed`` (numpy's default generator)."""
    pairs = [(s, size) for size in check_sizes(sizes) for s in stimuli(ts)]
    order = np.random.default_rng(seed).permutation(len(pairs))
    return tuple(Trial(i, pairs[k][0], pairs[k][1]) for i, k in enumerate(order.tolist()))


@dataclass(frozen=True)
class Answer:
    """One CSV row: a trial of ``participant``'s plan and what they answered."""

    participant: str
    set: str
    trial: Trial
    word: str
    placed: tuple[float, ...]
    ms: int

    def row(self) -> list[str]:
        def pad(p: tuple[float, ...]) -> list[str]:
            return [f"{v:.4f}" for v in p] + [""] * (3 - len(p))
        t = self.trial
        return [self.participant, self.set, str(t.index), str(t.size), t.stimulus.kind,
                t.stimulus.shown, *pad(t.stimulus.point), self.word, *pad(self.placed),
                str(self.ms)]

    @property
    def error(self) -> float:
        """The placement error: the distance from the shown point, in map units."""
        return math.dist(self.placed, self.trial.stimulus.point)


def _number(value: Any, what: str, lo: float, hi: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not lo <= value <= hi:
        raise StudyError(f"{what} must be a number in [{lo:g}, {hi:g}]")
    return float(value)


def answer_from_page(body: Mapping[str, Any], participant: str, set_name: str,
                     trial: Trial, allowed: Sequence[str]) -> Answer:
    """The page's answer to ``trial`` (``{"word", "placed": [x, y(, z)], "ms"}``), checked."""
    word = body.get("word")
    if not isinstance(word, str) or word not in allowed:
        raise StudyError("word must be one of the study's words")
    placed = body.get("placed")
    dims = len(trial.stimulus.point)
    if not isinstance(placed, list) or len(placed) != dims:
        raise StudyError(f"placed must be {dims} numbers")
    point = tuple(round(_number(v, "placed", -1.0, 1.0), 4) for v in placed)
    ms = int(_number(body.get("ms"), "ms", 0, MAX_MS))
    return Answer(participant, set_name, trial, word, point, ms)


def answer_from_row(row: Mapping[str, str]) -> Answer:
    """A CSV row (``csv.DictReader``'s dict) back to an ``Answer``; StudyError if malformed."""
    try:
        kind = row["kind"]
        if kind not in KINDS:
            raise StudyError(f"kind must be one of {', '.join(KINDS)}, not {kind!r}")

        def point(prefix: str) -> tuple[float, ...]:
            vals = [row[f"{prefix}_{a}"] for a in "xyz"]
            if vals[2] == "":
                vals = vals[:2]
            out = tuple(float(v) for v in vals)
            if not all(-1.0 <= v <= 1.0 for v in out):
                raise StudyError(f"{prefix} must be in [-1, 1]")
            return out
        true, placed = point("true"), point("placed")
        if len(true) != len(placed):
            raise StudyError("true and placed points differ in dimensions")
        trial = Trial(int(row["trial"]), Stimulus(kind, row["shown"], true), int(row["size"]))
        return Answer(row["participant"], row["set"], trial, row["word"], placed,
                      int(row["ms"]))
    except KeyError as exc:
        raise StudyError(f"column {exc.args[0]!r} is missing") from None
    except (TypeError, ValueError):
        raise StudyError("a number column holds something else") from None
