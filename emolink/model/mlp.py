"""The seed paper's network: d inputs -> 7 sigmoid hidden units -> N sigmoid outputs (the paper's
N is 6; a v2 face's table sets it).

Forward, backward and the update step are separate functions over a plain ``Weights`` record (the
update over its arrays as one flat vector), in the spirit of micrograd: small enough to read at
once. Training runs in float64; inference in
float32, batched over all participants with no Python loop.

Training gives the same bits on every CPU, because every number in it is made by IEEE-754
operations that are correctly rounded everywhere (+, -, *, /, sqrt, rint, ldexp), each its own
numpy call so nothing can be fused into an FMA, in an order fixed here:

- no BLAS: a product with a small dimension k is the sum of its k terms in order (``dot``), and a
  sum over the samples is a fixed pairwise fold (``fold_sum``). BLAS picks its kernel, and with
  it the order of its sums, by CPU (OpenBLAS's Haswell, Zen, SkylakeX, ... kernels give
  different last bits, and 6000 steps of training turn those into 1e-3);
- no transcendental functions: numpy's float64 ``exp`` is Intel's SVML on AVX-512 machines and
  libm elsewhere, and libm itself picks variants by CPU; ``exp`` here is a fixed polynomial.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import ModelError

HIDDEN = 7
OUTPUTS = 6                 # the seed's face (v1); a model's own count is ``Weights.outputs``

F64 = NDArray[np.float64]


@dataclass
class Weights:
    """Layer weights: ``w1`` (d, 7), ``b1`` (7,), ``w2`` (7, N), ``b2`` (N,)."""

    w1: F64
    b1: F64
    w2: F64
    b2: F64

    @property
    def dims(self) -> int:
        return int(self.w1.shape[0])

    @property
    def outputs(self) -> int:
        return int(self.b2.shape[0])

    def arrays(self) -> tuple[F64, F64, F64, F64]:
        return self.w1, self.b1, self.w2, self.b2

    def flat(self) -> F64:
        """All the weights in one vector, in the order of ``arrays()`` (a copy)."""
        return np.concatenate([a.ravel() for a in self.arrays()])

    @classmethod
    def from_flat(cls, flat: F64, dims: int, outputs: int = OUTPUTS) -> Weights:
        """The arrays of a ``flat()`` vector, as views of it: changing ``flat`` changes them."""
        at = (dims * HIDDEN, (dims + 1) * HIDDEN, (dims + 1 + outputs) * HIDDEN)
        return cls(w1=flat[:at[0]].reshape(dims, HIDDEN), b1=flat[at[0]:at[1]],
                   w2=flat[at[1]:at[2]].reshape(HIDDEN, outputs), b2=flat[at[2]:])


def init_weights(dims: int, rng: np.random.Generator, outputs: int = OUTPUTS) -> Weights:
    """Small random weights (Xavier-uniform scale), biases zero.

    ``lo + (hi - lo) * rng.random()`` is what ``rng.uniform(lo, hi)`` computes (the same bits
    here), written as two numpy operations so that no compiler can fuse it into one FMA, as a C
    compiler for arm64 may do inside ``uniform``.
    """
    def uniform(s: float, shape: tuple[int, int]) -> F64:
        return -s + 2.0 * s * rng.random(shape)

    s1 = float(np.sqrt(6.0 / (dims + HIDDEN)))
    s2 = float(np.sqrt(6.0 / (HIDDEN + outputs)))
    return Weights(w1=uniform(s1, (dims, HIDDEN)), b1=np.zeros(HIDDEN),
                   w2=uniform(s2, (HIDDEN, outputs)), b2=np.zeros(outputs))


def dot(a: F64, b: F64) -> F64:
    """``a @ b`` for ``a`` (..., K) and ``b`` (K, J), summed in the order k = 0, 1, ..., K-1."""
    terms = a[..., None] * b                      # (..., K, J): every product, in one pass
    out: F64 = terms[..., 0, :].copy()
    for k in range(1, a.shape[-1]):
        out += terms[..., k, :]
    return out


def fold_sum(a: F64) -> F64:
    """The sum of ``a`` over its last axis, as a pairwise fold in a fixed order.

    The entries are padded with zeros to a power of two, then neighbours are added (``a[0] +
    a[1]``, ``a[2] + a[3]``, ...), and so on up: the order depends on the length only, never on
    the CPU or on numpy's own reduction loops (whose blocking depends on both).
    """
    n = a.shape[-1]
    if n & (n - 1):
        a = np.concatenate([a, np.zeros((*a.shape[:-1], (1 << n.bit_length()) - n))], axis=-1)
    while a.shape[-1] > 1:
        a = a[..., 0::2] + a[..., 1::2]
    return a[..., 0] if n else np.zeros(a.shape[:-1])


LOG2_E = 1.4426950408889634          # 1 / ln 2, rounded
LN2_HI = 6.93147180369123816490e-01   # ln 2 to 32 bits (n * LN2_HI is exact for |n| < 2**20)
LN2_LO = 1.90821492927058770002e-10   # ln 2 - LN2_HI
_EXP_TERMS = tuple(1.0 / math.factorial(k) for k in range(13, -1, -1))   # 1/13!, ..., 1/0!


def exp(z: F64) -> F64:
    """``e**z`` for float64 ``|z| <= 700``, the same bits on every CPU (within 1 ulp of numpy's).

    Cody and Waite's reduction ``z = n ln2 + r`` with ``|r| <= ln2 / 2`` and ln 2 in two parts,
    the Taylor polynomial of degree 13 in ``r`` by Horner's rule (its truncation error is below
    5e-18), then ``2**n`` by ldexp.
    """
    n = np.rint(z * LOG2_E)
    r = (z - n * LN2_HI) - n * LN2_LO
    p = r * _EXP_TERMS[0]
    p += _EXP_TERMS[1]
    for c in _EXP_TERMS[2:]:
        p *= r
        p += c
    return np.ldexp(p, n.astype(np.int64))


def sigmoid(z: F64) -> F64:
    # Clipping keeps exp() finite for any weights; sigmoid is flat there anyway.
    e = exp(np.minimum(np.maximum(-z, -60.0), 60.0))
    e += 1.0
    return 1.0 / e


# Training works on arrays laid out (features, N), so that every elementwise step runs along the
# samples; forward, loss and backward take and give the usual (N, features).

def forward_t(w: Weights, xt: F64) -> tuple[F64, F64]:
    """Inputs ``(d, N)`` -> hidden activations ``(7, N)`` and outputs ``(outputs, N)``."""
    ht = sigmoid(dot(w.w1.T, xt) + w.b1[:, None])
    yt = sigmoid(dot(w.w2.T, ht) + w.b2[:, None])
    return ht, yt


def forward(w: Weights, x: F64) -> tuple[F64, F64]:
    """Inputs ``(N, d)`` -> hidden activations ``(N, 7)`` and outputs ``(N, outputs)``."""
    ht, yt = forward_t(w, np.ascontiguousarray(np.asarray(x, dtype=np.float64).T))
    return ht.T, yt.T


def loss(y: F64, target: F64, sample_weight: F64) -> float:
    """Weighted mean squared error: ``sum_n s_n * |y_n - t_n|^2 / (2 * sum s)``."""
    diff = (y - target).T
    return float(fold_sum(fold_sum(diff * diff * sample_weight)) / (2.0 * fold_sum(sample_weight)))


def gradient_t(w: Weights, xt: F64, ht: F64, yt: F64, target_t: F64, share: F64) -> F64:
    """``flat()`` gradient of ``loss``, by backpropagation, from arrays laid out (features, N);
    ``share`` is each sample's weight over their sum, ``s / fold_sum(s)``."""
    n = xt.shape[1]
    d_out = (yt - target_t) * share * yt * (1.0 - yt)     # (outputs, N): dL/dz2
    d_hid = dot(w.w2, d_out) * ht * (1.0 - ht)            # (7, N): dL/dz1
    # Each sample's share of every gradient, (7d + 7 + 7N + N, N) in flat() order, in one fold.
    shares = np.concatenate([(xt[:, None] * d_hid).reshape(-1, n), d_hid,
                             (ht[:, None] * d_out).reshape(-1, n), d_out])
    return fold_sum(shares)


def backward(w: Weights, x: F64, h: F64, y: F64, target: F64,
             sample_weight: F64) -> Weights:
    """Gradient of ``loss`` with respect to every weight, by backpropagation."""
    def t(a: F64) -> F64:
        return np.ascontiguousarray(a.T)

    g = gradient_t(w, t(x), t(h), t(y), t(target), sample_weight / fold_sum(sample_weight))
    return Weights.from_flat(g, w.dims, w.outputs)


@dataclass
class AdamState:
    """First and second moment estimates of a flat gradient, the step count, and ``beta1**t``
    and ``beta2**t`` kept as running products (``**`` is libm's ``pow``, not the same
    everywhere)."""

    m: F64
    v: F64
    t: int = 0
    beta1_t: float = 1.0
    beta2_t: float = 1.0


def adam_init(params: F64) -> AdamState:
    return AdamState(m=np.zeros_like(params), v=np.zeros_like(params))


def adam_step(params: F64, grad: F64, state: AdamState, lr: float,
              beta1: float = 0.9, beta2: float = 0.999, eps: float = 1e-8) -> None:
    """Update the flat weights ``params`` in place by one Adam step along ``grad``."""
    state.t += 1
    state.beta1_t *= beta1
    state.beta2_t *= beta2
    state.m = beta1 * state.m + (1.0 - beta1) * grad
    state.v = beta2 * state.v + (1.0 - beta2) * grad * grad
    m_hat = state.m / (1.0 - state.beta1_t)
    v_hat = state.v / (1.0 - state.beta2_t)
    params -= lr * m_hat / (np.sqrt(v_hat) + eps)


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
