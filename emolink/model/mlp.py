"""The seed paper's network: d inputs -> 7 sigmoid hidden units -> 6 sigmoid outputs.

Forward, backward and the update step are separate functions over a plain ``Weights`` record, in
the spirit of micrograd: small enough to read at once. Training runs in float64; inference in
float32, batched over all participants with no Python loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import ModelError

HIDDEN = 7
OUTPUTS = 6

F64 = NDArray[np.float64]


@dataclass
class Weights:
    """Layer weights: ``w1`` (d, 7), ``b1`` (7,), ``w2`` (7, 6), ``b2`` (6,)."""

    w1: F64
    b1: F64
    w2: F64
    b2: F64

    @property
    def dims(self) -> int:
        return int(self.w1.shape[0])

    def arrays(self) -> tuple[F64, F64, F64, F64]:
        return self.w1, self.b1, self.w2, self.b2


def init_weights(dims: int, rng: np.random.Generator) -> Weights:
    """Small random weights (Xavier-uniform scale), biases zero."""
    s1 = np.sqrt(6.0 / (dims + HIDDEN))
    s2 = np.sqrt(6.0 / (HIDDEN + OUTPUTS))
    return Weights(
        w1=rng.uniform(-s1, s1, (dims, HIDDEN)), b1=np.zeros(HIDDEN),
        w2=rng.uniform(-s2, s2, (HIDDEN, OUTPUTS)), b2=np.zeros(OUTPUTS))


def sigmoid(z: NDArray[np.floating]) -> NDArray[np.floating]:
    # Clipping keeps exp() finite for any weights; sigmoid is flat there anyway.
    return 1.0 / (1.0 + np.exp(-np.clip(z, -60.0, 60.0)))  # type: ignore[no-any-return]


def forward(w: Weights, x: F64) -> tuple[F64, F64]:
    """Inputs ``(N, d)`` -> hidden activations ``(N, 7)`` and outputs ``(N, 6)``."""
    h = sigmoid(x @ w.w1 + w.b1)
    y = sigmoid(h @ w.w2 + w.b2)
    return h, y  # type: ignore[return-value]


def loss(y: F64, target: F64, sample_weight: F64) -> float:
    """Weighted mean squared error: ``sum_n s_n * |y_n - t_n|^2 / (2 * sum s)``."""
    diff = y - target
    return float(np.sum(sample_weight[:, None] * diff * diff) / (2.0 * sample_weight.sum()))


def backward(w: Weights, x: F64, h: F64, y: F64, target: F64,
             sample_weight: F64) -> Weights:
    """Gradient of ``loss`` with respect to every weight, by backpropagation."""
    scale = sample_weight[:, None] / sample_weight.sum()
    d_out = (y - target) * scale * y * (1.0 - y)          # (N, 6): dL/dz2
    d_hid = (d_out @ w.w2.T) * h * (1.0 - h)              # (N, 7): dL/dz1
    return Weights(w1=x.T @ d_hid, b1=d_hid.sum(axis=0),
                   w2=h.T @ d_out, b2=d_out.sum(axis=0))


@dataclass
class AdamState:
    """First and second moment estimates for each weight array, and the step count."""

    m: list[F64]
    v: list[F64]
    t: int = 0


def adam_init(w: Weights) -> AdamState:
    return AdamState(m=[np.zeros_like(a) for a in w.arrays()],
                     v=[np.zeros_like(a) for a in w.arrays()])


def adam_step(w: Weights, grad: Weights, state: AdamState, lr: float,
              beta1: float = 0.9, beta2: float = 0.999, eps: float = 1e-8) -> None:
    """Update ``w`` in place by one Adam step along ``grad``."""
    state.t += 1
    for i, (p, g) in enumerate(zip(w.arrays(), grad.arrays(), strict=True)):
        state.m[i] = beta1 * state.m[i] + (1.0 - beta1) * g
        state.v[i] = beta2 * state.v[i] + (1.0 - beta2) * g * g
        m_hat = state.m[i] / (1.0 - beta1 ** state.t)
        v_hat = state.v[i] / (1.0 - beta2 ** state.t)
        p -= lr * m_hat / (np.sqrt(v_hat) + eps)


def check_points(points: NDArray[np.floating] | list[float], dims: int) -> NDArray[np.float32]:
    """Emotion points as float32 ``(N, dims)``, clamped to [-1, 1]; non-finite values raise."""
    arr = np.asarray(points, dtype=np.float32)
    if arr.ndim == 1:
        arr = arr.reshape(1, -1)
    if arr.ndim != 2 or arr.shape[1] != dims:
        raise ModelError(f"points must have shape (N, {dims}), got {tuple(arr.shape)}")
    if not np.isfinite(arr).all():
        raise ModelError("points must be finite (got NaN or infinity)")
    return np.clip(arr, np.float32(-1.0), np.float32(1.0))
