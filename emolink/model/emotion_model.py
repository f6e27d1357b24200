"""``EmotionModel``: the network every receiver runs, ready for batched float32 inference."""

from __future__ import annotations

import threading
from importlib import resources
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .mlp import HIDDEN, Weights, check_points, fold_sum
from .params import V1_TABLE, ParamTable
from .teaching import DEFAULT_SET
from .weights import model_id, parse_weights, read_weights_file, weights_to_bytes

DEFAULT_MODEL = DEFAULT_SET


class EmotionModel:
    """Emotion points ``(N, d)`` -> face parameters, one batched call, float32.

    The network's N outputs are the parameters of its ``table`` (normalised: ``normalised``);
    calling the model gives the rows of its face (``table.face``) that renderers draw: the six
    v1 parameters ``(N, 6)``, or all twelve of the v2 face ``(N, 12)`` (``params.V2_PARAMS``,
    each one the table leaves out at its rest value).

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
        w, table = parse_weights(data)
        self.data = data
        self.id = model_id(data)
        self.dims = w.dims
        self.table = table
        self.outputs = w.outputs
        self.face = table.face
        w1, b1, w2, b2 = w.arrays()
        # t = tanh(a0 + a x);  y = (1 + tanh(b0 + b t)) / 2   (see the class docstring)
        self._a = (0.5 * w1.T).astype(np.float32)                        # (7, d)
        self._a0 = (0.5 * b1[:, None]).astype(np.float32)                # (7, 1)
        self._b = (0.25 * w2.T).astype(np.float32)                       # (N, 7)
        self._b0 = (0.25 * fold_sum(w2.T) + 0.5 * b2)[:, None].astype(np.float32)   # (N, 1)
        self._work = threading.local()

    def _workspace(self, n: int) -> tuple[NDArray[np.float32], NDArray[np.float32],
                                          NDArray[np.float32], NDArray[np.float32]]:
        ws = getattr(self._work, "arrays", None)
        if ws is None or ws[0].shape[1] != n:
            ws = (np.empty((self.dims, n), np.float32), np.empty((HIDDEN, n), np.float32),
                  np.empty((HIDDEN, n), np.float32), np.empty((self.outputs, n), np.float32))
            self._work.arrays = ws
        return ws

    @classmethod
    def from_weights(cls, w: Weights, table: ParamTable = V1_TABLE) -> EmotionModel:
        return cls(weights_to_bytes(w, table))

    @classmethod
    def load(cls, path: str | Path) -> EmotionModel:
        return cls(read_weights_file(path))

    @classmethod
    def builtin(cls, name: str = DEFAULT_MODEL) -> EmotionModel:
        """A shipped model: ``"paper-v2"`` (2-D, v2 faces, the default), ``"paper"`` (the seed's
        2-7-6) or ``"ekman3d"`` (3-D, v2 faces)."""
        ref = resources.files("emolink.model").joinpath(f"data/{name}.emow")
        return cls(ref.read_bytes())

    def normalised(self, points: NDArray[np.floating] | list[float]) -> NDArray[np.float32]:
        """Points ``(N, d)`` (clamped to [-1, 1]) -> normalised outputs ``(N, outputs)`` in
        [0, 1], in the table's order.

        The result is a fresh array, laid out (outputs, N) underneath (``.T`` of it is
        contiguous).
        """
        x = check_points(points, self.dims)
        xa, ta, term, t_out = self._workspace(len(x))
        np.copyto(xa, x.T)
        a, b = self._a, self._b
        # Hidden layer, (7, N): ((a0 + a[:, 0] x0) + a[:, 1] x1) + ..., then tanh.
        np.multiply(a[:, :1], xa[:1], out=ta)
        ta += self._a0
        for k in range(1, self.dims):
            np.multiply(a[:, k:k + 1], xa[k:k + 1], out=term)
            ta += term
        np.tanh(ta, out=ta)
        # Output layer, (N, points), the same way over the 7 hidden units.
        y = b[:, :1] * ta[:1]
        y += self._b0
        for k in range(1, HIDDEN):
            np.multiply(b[:, k:k + 1], ta[k:k + 1], out=t_out)
            y += t_out
        np.tanh(y, out=y)
        y *= np.float32(0.5)
        y += np.float32(0.5)
        return y.T

    def physical(self, points: NDArray[np.floating] | list[float]) -> NDArray[np.float32]:
        """Points ``(N, d)`` -> physical values ``(N, outputs)`` in the table's order."""
        return self.table.denormalise(self.normalised(points))

    def __call__(self, points: NDArray[np.floating] | list[float]) -> NDArray[np.float32]:
        """Points ``(N, d)`` -> the face's rows, ``(N, 6)`` for v1 and ``(N, 12)`` for v2, in
        physical units (params.py)."""
        return self.table.face_rows(self.physical(points))

    def weights(self) -> Weights:
        return parse_weights(self.data)[0]

    def __repr__(self) -> str:
        return (f"EmotionModel(id={self.id!r}, topology={self.dims}-7-{self.outputs}, "
                f"face v{self.face})")
