"""The study's statistics, pure numpy: per size (and over all sizes) the confusion matrix of
the teaching faces, accuracy per emotion with its Wilson 95 % interval, the words picked for the
faces between them, and the mean placement error in map units.

The Wilson score interval for k of n (Wilson 1927; Brown, Cai and DasGupta 2001 recommend it
over the normal one for small n and proportions near 0 or 1)::

    centre = (p + z^2 / 2n) / (1 + z^2 / n)
    half   = z / (1 + z^2 / n) * sqrt(p (1 - p) / n + z^2 / 4n^2)

with p = k / n and z = 1.959964 (the normal's 97.5 % quantile); n = 0 gives no interval (NaN).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .plan import Answer, StudyError

Z95 = 1.959963984540054


def wilson(k: NDArray[np.int64] | int, n: NDArray[np.int64] | int,
           z: float = Z95) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The Wilson score interval (lo, hi) of k successes in n trials, elementwise."""
    k_ = np.asarray(k, dtype=np.float64)
    n_ = np.asarray(n, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = k_ / n_
        denom = 1 + z * z / n_
        centre = (p + z * z / (2 * n_)) / denom
        half = z / denom * np.sqrt(p * (1 - p) / n_ + z * z / (4 * n_ * n_))
    return np.clip(centre - half, 0.0, 1.0), np.clip(centre + half, 0.0, 1.0)


@dataclass(frozen=True)
class SizeStats:
    """The statistics of the answers at one size (``size`` None: every size together)."""

    size: int | None
    labels: tuple[str, ...]           # the confusion matrix's rows: the intended emotions
    words: tuple[str, ...]            # its columns: the labels, then "none of these"
    confusion: NDArray[np.int64]      # (F, F + 1) counts
    correct: NDArray[np.int64]        # (F,) the diagonal
    shown: NDArray[np.int64]          # (F,) row sums
    accuracy: NDArray[np.float64]     # (F,) correct / shown (NaN where nothing was shown)
    lo: NDArray[np.float64]           # (F,) Wilson 95 % interval
    hi: NDArray[np.float64]
    between: tuple[str, ...]          # the midpoints' names, in order of first appearance
    between_words: NDArray[np.int64]  # (B, F + 1) words picked for each midpoint
    error_faces: float                # mean placement error, map units (NaN: no answers)
    error_between: float
    error_all: float
    answers: int

    @property
    def overall(self) -> tuple[int, int]:
        """Right answers and teaching-face answers in all."""
        return int(self.correct.sum()), int(self.shown.sum())


def _mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else float("nan")


def size_stats(answers: Sequence[Answer], labels: Sequence[str], words: Sequence[str],
               size: int | None = None) -> SizeStats:
    """The statistics of ``answers`` (those at ``size``; None: all) over the set's ``labels``."""
    chosen = [a for a in answers if size is None or a.trial.size == size]
    col = {w: j for j, w in enumerate(words)}
    row = {lb: i for i, lb in enumerate(labels)}
    confusion = np.zeros((len(labels), len(words)), dtype=np.int64)
    between = list(dict.fromkeys(a.trial.stimulus.shown for a in chosen
                                 if a.trial.stimulus.kind == "between"))
    bw = np.zeros((len(between), len(words)), dtype=np.int64)
    for a in chosen:
        if a.word not in col:
            raise StudyError(f"word {a.word!r} is not one of the study's words")
        s = a.trial.stimulus
        if s.kind == "face":
            if s.shown not in row:
                raise StudyError(f"face {s.shown!r} is not one of the set's labels")
            confusion[row[s.shown], col[a.word]] += 1
        else:
            bw[between.index(s.shown), col[a.word]] += 1
    correct = np.diagonal(confusion).copy()
    shown = confusion.sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        accuracy = correct / shown
    lo, hi = wilson(correct, shown)
    face_err = [a.error for a in chosen if a.trial.stimulus.kind == "face"]
    between_err = [a.error for a in chosen if a.trial.stimulus.kind == "between"]
    return SizeStats(size, tuple(labels), tuple(words), confusion, correct, shown, accuracy, lo,
                     hi, tuple(between), bw, _mean(face_err), _mean(between_err),
                     _mean(face_err + between_err), len(chosen))


def study_stats(answers: Sequence[Answer], labels: Sequence[str],
                words: Sequence[str]) -> list[SizeStats]:
    """One ``SizeStats`` per size, smallest first, then all sizes together."""
    sizes = sorted({a.trial.size for a in answers})
    return [size_stats(answers, labels, words, s) for s in sizes] + \
        [size_stats(answers, labels, words, None)]
