"""Training: a teaching set plus blended samples, full-batch backpropagation, and the fit report.

Reproducibility: the data are a fixed grid (no sampling), the initial weights come from
``numpy.random.default_rng(seed)``, and every step is a full-batch float64 Adam step with a fixed
schedule, made only of correctly rounded operations in a fixed order (see mlp.py: no BLAS, no libm),
so the same seed gives the same float64 weights bit for bit on every CPU, and the same shipped
float32 bytes (rounded once, when saved) and so the same model id. ``scripts/test`` runs the model
tests under each OpenBLAS kernel the machine can execute and at numpy's baseline SIMD level.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .mlp import (
    Weights,
    adam_init,
    adam_step,
    dot,
    fold_sum,
    forward,
    forward_t,
    gradient_t,
    init_weights,
    loss,
)
from .teaching import TeachingSet

DEFAULT_SEED = 7
DEFAULT_EPOCHS = 6000
LEARNING_RATE = 0.03
FINAL_LEARNING_RATE = 0.0005
TEACH_WEIGHT = 12.0        # teaching points count this many times a blended sample
BLEND_STEPS = 8            # grid steps along each edge of a blend simplex
CHECK_STEPS = 50           # samples per edge when checking blend bounds
BLEND_MARGIN = 0.05        # required: blends stay within endpoints +- this (normalised)
TEACH_TOLERANCE = 0.02     # required: error at every teaching point <= this (normalised)

F64 = NDArray[np.float64]


def _barycentric_grid(k: int, steps: int) -> F64:
    """All barycentric weight vectors of ``k`` vertices on a grid of ``steps`` per edge."""
    rows = [c for c in itertools.product(range(steps + 1), repeat=k - 1) if sum(c) <= steps]
    grid = np.array([[*c, steps - sum(c)] for c in rows], dtype=np.float64) / steps
    return grid


def training_data(ts: TeachingSet) -> tuple[F64, F64, F64]:
    """Inputs ``(M, d)``, targets ``(M, N)`` and sample weights ``(M,)`` for a teaching set.

    Besides the teaching faces, each blend group adds a grid of linear blends inside its simplex,
    which is what keeps the network from overshooting between faces.
    """
    xs = [ts.points]
    ys = [ts.faces]
    ws = [np.full(len(ts.points), TEACH_WEIGHT)]
    for group in ts.blends:
        bary = _barycentric_grid(len(group), BLEND_STEPS)
        inner = bary.max(axis=1) < 1.0          # vertices are already teaching points
        bary = bary[inner]
        idx = list(group)
        xs.append(dot(bary, ts.points[idx]))
        ys.append(dot(bary, ts.faces[idx]))
        ws.append(np.ones(len(bary)))
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(ws)


ProgressFn = Callable[[int, int, float], None]

# sin(u) = u - u**3/3! + u**5/5! - ...: the terms up to u**21 (the rest is below 2e-18 for
# |u| <= pi/2), highest first for Horner's rule in u**2.
_SIN_TERMS = tuple((-1) ** k / math.factorial(2 * k + 1) for k in range(10, -1, -1))


def cos_pi(f: float) -> float:
    """``cos(pi * f)`` for ``f`` in [0, 1], the same bits on every CPU (libm's cos is not).

    It is ``sin(u)`` for ``u = pi * (1/2 - f)`` in [-pi/2, pi/2], by its Taylor series.
    """
    u = math.pi * (0.5 - f)
    u2 = u * u
    s = 0.0
    for c in _SIN_TERMS:
        s = s * u2 + c
    return s * u


def learning_rate(epoch: int, epochs: int) -> float:
    """Cosine decay from LEARNING_RATE (epoch 1) towards FINAL_LEARNING_RATE (after the last)."""
    return FINAL_LEARNING_RATE + 0.5 * (LEARNING_RATE - FINAL_LEARNING_RATE) * (
        1.0 + cos_pi((epoch - 1) / epochs))


def train(ts: TeachingSet, seed: int = DEFAULT_SEED, epochs: int = DEFAULT_EPOCHS,
          progress: ProgressFn | None = None, every: int = 500) -> Weights:
    """Train a d-7-N network on ``ts`` (N from its table); calls ``progress(epoch, epochs,
    loss)`` every ``every``."""
    x, t, s = training_data(ts)
    xt, tt, share = np.ascontiguousarray(x.T), np.ascontiguousarray(t.T), s / fold_sum(s)
    n_out = len(ts.table)
    params = init_weights(ts.dims, np.random.default_rng(seed), n_out).flat()
    w = Weights.from_flat(params, ts.dims, n_out)   # views: Adam's updates of params show in w
    state = adam_init(params)
    for epoch in range(1, epochs + 1):
        ht, yt = forward_t(w, xt)
        adam_step(params, gradient_t(w, xt, ht, yt, tt, share), state, learning_rate(epoch, epochs))
        if progress is not None and (epoch % every == 0 or epoch == epochs):
            progress(epoch, epochs, loss(yt.T, t, s))
    return w


@dataclass(frozen=True)
class FitReport:
    """How well weights fit a teaching set, in normalised units."""

    teach_error: F64          # (F, N) |prediction - target| at each teaching point
    worst_overshoot: float    # max over edges, samples, params of excursion beyond endpoints
    worst_edge: tuple[str, str, str]   # (label a, label b, parameter) where it happens

    @property
    def max_teach_error(self) -> float:
        return float(self.teach_error.max())

    @property
    def ok(self) -> bool:
        return self.max_teach_error <= TEACH_TOLERANCE and self.worst_overshoot <= BLEND_MARGIN


def fit_report(w: Weights, ts: TeachingSet) -> FitReport:
    """Teaching-point errors and the worst overshoot along every blend edge, measured on the
    values renderers draw (``ParamTable.as_drawn``)."""
    drawn = ts.table.as_drawn      # a value past a parameter's shown range is drawn as its end
    faces = drawn(ts.faces)
    _, y = forward(w, ts.points)
    err = np.abs(drawn(y) - faces)
    worst, where = 0.0, ("", "", "")
    u = np.linspace(0.0, 1.0, CHECK_STEPS + 1)[:, None]
    for a, b in ts.edges():
        _, yb = forward(w, (1 - u) * ts.points[a] + u * ts.points[b])
        yb = drawn(yb)
        lo = np.minimum(faces[a], faces[b])
        hi = np.maximum(faces[a], faces[b])
        excess = np.maximum(lo - yb, yb - hi).max(axis=0)     # (N,)
        j = int(excess.argmax())
        if excess[j] > worst:
            worst, where = float(excess[j]), (ts.labels[a], ts.labels[b], ts.table.names[j])
    return FitReport(teach_error=err, worst_overshoot=max(worst, 0.0), worst_edge=where)
