"""``EmotionModel``: the network every receiver runs, ready for batched float32 inference."""

from __future__ import annotations

import threading
from importlib import resources
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .mlp import HIDDEN, OUTPUTS, Weights, check_points, fold_sum
from .params import denormalise
from .weights import model_id, read_weights_file, weights_from_bytes, weights_to_bytes

DEFAULT_MODEL = "paper"


class EmotionModel:
    """Emotion points ``(N, d)`` -> face parameters ``(N, 6)``, one batched call, float32.

    Inference runs the same network as ``mlp.forward`` rewritten for speed, exactly equal in
    real arithmetic: ``sigmoid(z) = (1 + tanh(z / 2)) / 2`` lets the halves fold into the weights,
    so a batch costs two layers of multiply-adds and two tanh passes. Arrays are laid out
    (features, N), and each layer is summed over its few inputs in a fixed order, one
    elementwise multiply and add per input over the whole batch: a point's result is made by the
    same float32 operations whatever the batch around it, so a batch gives exactly what single
    calls give (a matmul would let BLAS choose kernels and summation order by size and CPU). The
    work arrays are kept per thread between calls of the same size, because fresh arrays of a few
    hundred KiB cost more in page faults than the arithmetic. Results may still differ between
    CPUs in the last bits of float32 ``tanh`` (numpy's SIMD loops differ with and without FMA:
    up to 2e-7 in the normalised result, far below a pixel); training, which makes the bytes
    peers share, uses no such function.
    """

    def __init__(self, data: bytes) -> None:
        w = weights_from_bytes(data)
        self.data = data
        self.id = model_id(data)
        self.dims = w.dims
        w1, b1, w2, b2 = w.arrays()
        # t = tanh(a0 + a x);  y = (1 + tanh(b0 + b t)) / 2   (see the class docstring)
        self._a = (0.5 * w1.T).astype(np.float32)                        # (7, d)
        self._a0 = (0.5 * b1[:, None]).astype(np.float32)                # (7, 1)
        self._b = (0.25 * w2.T).astype(np.float32)                       # (6, 7)
        self._b0 = (0.25 * fold_sum(w2.T) + 0.5 * b2)[:, None].astype(np.float32)   # (6, 1)
        self._work = threading.local()

    def _workspace(self, n: int) -> tuple[NDArray[np.float32], NDArray[np.float32],
                                          NDArray[np.float32]]:
        ws = getattr(self._work, "arrays", None)
        if ws is None or ws[0].shape[1] != n:
            ws = (np.empty((self.dims, n), np.float32), np.empty((HIDDEN, n), np.float32),
                  np.empty((HIDDEN, n), np.float32))
            self._work.arrays = ws
        return ws

    @classmethod
    def from_weights(cls, w: Weights) -> EmotionModel:
        return cls(weights_to_bytes(w))

    @classmethod
    def load(cls, path: str | Path) -> EmotionModel:
        return cls(read_weights_file(path))

    @classmethod
    def builtin(cls, name: str = DEFAULT_MODEL) -> EmotionModel:
        """A shipped model: ``"paper"`` (2-D, the default) or ``"ekman3d"`` (3-D)."""
        ref = resources.files("emolink.model").joinpath(f"data/{name}.emow")
        return cls(ref.read_bytes())

    def normalised(self, points: NDArray[np.floating] | list[float]) -> NDArray[np.float32]:
        """Points ``(N, d)`` (clamped to [-1, 1]) -> normalised parameters ``(N, 6)`` in [0, 1].

        The result is a fresh array, laid out (6, N) underneath (``.T`` of it is contiguous).
        """
        x = check_points(points, self.dims)
        xa, ta, term = self._workspace(len(x))
        np.copyto(xa, x.T)
        a, b = self._a, self._b
        # Hidden layer, (7, N): ((a0 + a[:, 0] x0) + a[:, 1] x1) + ..., then tanh.
        np.multiply(a[:, :1], xa[:1], out=ta)
        ta += self._a0
        for k in range(1, self.dims):
            np.multiply(a[:, k:k + 1], xa[k:k + 1], out=term)
            ta += term
        np.tanh(ta, out=ta)
        # Output layer, (6, N), the same way over the 7 hidden units.
        y = b[:, :1] * ta[:1]
        y += self._b0
        t6 = term[:OUTPUTS]
        for k in range(1, HIDDEN):
            np.multiply(b[:, k:k + 1], ta[k:k + 1], out=t6)
            y += t6
        np.tanh(y, out=y)
        y *= np.float32(0.5)
        y += np.float32(0.5)
        return y.T

    def __call__(self, points: NDArray[np.floating] | list[float]) -> NDArray[np.float32]:
        """Points ``(N, d)`` -> physical parameters ``(N, 6)`` (units in params.py)."""
        return denormalise(self.normalised(points))

    def weights(self) -> Weights:
        return weights_from_bytes(self.data)

    def __repr__(self) -> str:
        return f"EmotionModel(id={self.id!r}, topology={self.dims}-7-6)"
