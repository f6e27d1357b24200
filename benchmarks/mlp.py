"""Receiver cost: the batched model, microseconds per call for N participants."""

from __future__ import annotations

import statistics
import timeit

import numpy as np

from emolink.model import EmotionModel

COUNTS = (1, 100, 1000, 10000)
TARGET_US = {10000: 300.0}


def measure(counts: tuple[int, ...] = COUNTS, number: int = 200,
            repeat: int = 9) -> dict[int, float]:
    """Median over ``repeat`` rounds of the mean time of one call (us), per batch size."""
    model = EmotionModel.builtin()
    out = {}
    for n in counts:
        x = np.random.default_rng(0).uniform(-1, 1, (n, 2)).astype(np.float32)
        model.normalised(x)
        rounds = timeit.repeat(lambda x=x: model.normalised(x), number=number, repeat=repeat)
        out[n] = statistics.median(rounds) / number * 1e6
    return out


def table(quick: bool = False) -> str:
    res = measure(number=20 if quick else 200, repeat=3 if quick else 9)
    lines = ["## Receiver cost: the model (`scripts/bench`)", "",
             "`EmotionModel.normalised` on N points (2-7-6, float32), median of rounds.", "",
             "| participants | us per batch | us per participant | target | met |",
             "|---:|---:|---:|---:|:---|"]
    for n, us in res.items():
        target = TARGET_US.get(n)
        met = "-" if target is None else ("yes" if us <= target else "**no**")
        lines.append(f"| {n} | {us:.1f} | {us / n:.3f} | "
                     f"{'-' if target is None else f'<= {target:g}'} | {met} |")
    return "\n".join(lines)
