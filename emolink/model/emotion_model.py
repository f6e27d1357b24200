"""``EmotionModel``: the network every receiver runs, ready for batched float32 inference."""

from __future__ import annotations

import threading
from importlib import resources
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .mlp import HIDDEN, Weights, check_points
from .params import denormalise
from .weights import model_id, read_weights_file, weights_from_bytes, weights_to_bytes

DEFAULT_MODEL = "paper"


class EmotionModel:
    """Emotion points ``(N, d)`` -> face parameters ``(N, 6)``, one batched call, float32.

    Inference runs the same network as ``mlp.forward`` rewritten for speed, exactly equal in
    real arithmetic: ``sigmoid(z) = (1 + tanh(z / 2)) / 2`` lets the halves fold into the weights,
    so a batch costs two matmuls and two tanh passes; biases ride along as a row of ones; arrays
    are laid out (features, N), the orientation BLAS is fast at for such skinny matrices; and the
    work arrays are kept per thread between calls of the same size, because fresh arrays of a few
    hundred KiB cost more in page faults than the arithmetic (measured: 10000 points 0.09 ms this
    way, 0.52 ms written plainly).
    """

    def __init__(self, data: bytes) -> None:
        w = weights_from_bytes(data)
        self.data = data
        self.id = model_id(data)
        self.dims = w.dims
        w1, b1, w2, b2 = w.arrays()
        # t = tanh(A @ [x; 1]);  y = (1 + tanh(B @ [t; 1])) / 2   (see the class docstring)
        self._a = np.hstack([0.5 * w1.T, 0.5 * b1[:, None]]).astype(np.float32)
        self._b = np.hstack([0.25 * w2.T, (0.25 * w2.sum(axis=0) + 0.5 * b2)[:, None]]
                            ).astype(np.float32)
        self._work = threading.local()

    def _workspace(self, n: int) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        ws = getattr(self._work, "arrays", None)
        if ws is None or ws[0].shape[1] != n:
            ws = (np.ones((self.dims + 1, n), np.float32), np.ones((HIDDEN + 1, n), np.float32))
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
        xa, ta = self._workspace(len(x))
        d = self.dims
        np.copyto(xa[:d], x.T)
        np.matmul(self._a, xa, out=ta[:HIDDEN])
        np.tanh(ta[:HIDDEN], out=ta[:HIDDEN])
        y = self._b @ ta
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
