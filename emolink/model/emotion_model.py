"""``EmotionModel``: the network every receiver runs, ready for batched float32 inference."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .mlp import Weights, check_points, sigmoid
from .params import denormalise
from .weights import model_id, read_weights_file, weights_from_bytes, weights_to_bytes

DEFAULT_MODEL = "paper"


class EmotionModel:
    """Emotion points ``(N, d)`` -> face parameters ``(N, 6)``, one batched call, float32."""

    def __init__(self, data: bytes) -> None:
        w = weights_from_bytes(data)
        self.data = data
        self.id = model_id(data)
        self.dims = w.dims
        # float32 copies: inference cost is two small matmuls over the whole batch.
        self._w1, self._b1, self._w2, self._b2 = (a.astype(np.float32) for a in w.arrays())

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
        """Points ``(N, d)`` (clamped to [-1, 1]) -> normalised parameters ``(N, 6)`` in [0, 1]."""
        x = check_points(points, self.dims)
        h = sigmoid(x @ self._w1 + self._b1)
        return sigmoid(h @ self._w2 + self._b2).astype(np.float32, copy=False)

    def __call__(self, points: NDArray[np.floating] | list[float]) -> NDArray[np.float32]:
        """Points ``(N, d)`` -> physical parameters ``(N, 6)`` (units in params.py)."""
        return denormalise(self.normalised(points))

    def weights(self) -> Weights:
        return weights_from_bytes(self.data)

    def __repr__(self) -> str:
        return f"EmotionModel(id={self.id!r}, topology={self.dims}-7-6)"
