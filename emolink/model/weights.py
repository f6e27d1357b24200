"""The weights file: a tiny binary format, and the model id derived from it.

Layout (all little-endian)::

    offset 0   4 bytes   magic b"EMOW"
    offset 4   u8        format version (1)
    offset 5   u8        inputs d (2 or 3)
    offset 6   u8        hidden units (7)
    offset 7   u8        outputs (6)
    offset 8   float32[] w1 (d*7, row-major), b1 (7), w2 (7*6, row-major), b2 (6)

A 2-7-6 file is 8 + 69*4 = 284 bytes; a 3-7-6 file 312 bytes. These bytes are canonical: the model
id is the first 12 hex digits of their SHA-256, so two peers holding the same id run the same
network, bit for bit.
"""

from __future__ import annotations

import hashlib
import struct
from pathlib import Path

import numpy as np

from ..errors import WeightsError
from .mlp import HIDDEN, OUTPUTS, Weights

MAGIC = b"EMOW"
FORMAT_VERSION = 1
HEADER = struct.Struct("<4sBBBB")
MODEL_ID_HEX = 12
MAX_WEIGHTS_BYTES = 1024


def _shapes(dims: int) -> list[tuple[int, ...]]:
    return [(dims, HIDDEN), (HIDDEN,), (HIDDEN, OUTPUTS), (OUTPUTS,)]


def weights_to_bytes(w: Weights) -> bytes:
    """Canonical bytes of ``w`` (float32)."""
    body = b"".join(np.asarray(a, dtype="<f4").tobytes() for a in w.arrays())
    return HEADER.pack(MAGIC, FORMAT_VERSION, w.dims, HIDDEN, OUTPUTS) + body


def weights_from_bytes(data: bytes) -> Weights:
    """Parse canonical bytes; raise WeightsError on any mismatch."""
    if len(data) < HEADER.size or len(data) > MAX_WEIGHTS_BYTES:
        raise WeightsError(f"weights must be {HEADER.size} to {MAX_WEIGHTS_BYTES} bytes, "
                           f"got {len(data)}")
    magic, version, dims, hidden, outputs = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise WeightsError("not an emolink weights file (bad magic)")
    if version != FORMAT_VERSION:
        raise WeightsError(f"unsupported weights format version {version}")
    if dims not in (2, 3) or hidden != HIDDEN or outputs != OUTPUTS:
        raise WeightsError(f"unsupported topology {dims}-{hidden}-{outputs}")
    shapes = _shapes(dims)
    count = sum(int(np.prod(s)) for s in shapes)
    if len(data) != HEADER.size + 4 * count:
        raise WeightsError(f"a {dims}-7-6 weights file is {HEADER.size + 4 * count} bytes, "
                           f"got {len(data)}")
    flat = np.frombuffer(data, dtype="<f4", offset=HEADER.size).astype(np.float64)
    if not np.isfinite(flat).all():
        raise WeightsError("weights contain NaN or infinity")
    arrays, at = [], 0
    for s in shapes:
        n = int(np.prod(s))
        arrays.append(flat[at:at + n].reshape(s))
        at += n
    return Weights(*arrays)


def model_id(data: bytes) -> str:
    """Short id of canonical weights bytes: 12 hex digits of SHA-256."""
    return hashlib.sha256(data).hexdigest()[:MODEL_ID_HEX]


def save_weights(w: Weights, path: str | Path) -> str:
    """Write ``w`` to ``path``; return its model id."""
    data = weights_to_bytes(w)
    Path(path).write_bytes(data)
    return model_id(data)


def read_weights_file(path: str | Path) -> bytes:
    """The raw bytes of a weights file, validated; raise WeightsError if unusable."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise WeightsError(f"{path}: cannot read ({exc.strerror})") from None
    weights_from_bytes(data)
    return data
