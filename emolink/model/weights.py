"""The weights file: a tiny binary format, and the model id derived from it.

Version 1, the seed's face (all little-endian)::

    offset 0   4 bytes   magic b"EMOW"
    offset 4   u8        format version (1)
    offset 5   u8        inputs d (2 or 3)
    offset 6   u8        hidden units (7)
    offset 7   u8        outputs (6)
    offset 8   float32[] w1 (d*7, row-major), b1 (7), w2 (7*6, row-major), b2 (6)

Its outputs are always the six v1 parameters of ``params.V1_PARAMS``, in that order. A 2-7-6 file
is 8 + 69*4 = 284 bytes; a 3-7-6 file 312 bytes.

Version 2 carries its parameter table, so that the file (and with it the model id) says what each
output is::

    offset 0   4 bytes   magic b"EMOW"
    offset 4   u8        format version (2)
    offset 5   u8        inputs d (2 or 3)
    offset 6   u8        hidden units (7)
    offset 7   u8        outputs N (1 to 32)
    offset 8   N entries, in output order, each:
                 u8 name length L (1 to 32), L bytes of name (ASCII [a-z][a-z0-9_]*),
                 float32 lo, float32 hi (finite, lo < hi)
    then       float32[] w1 (d*7, row-major), b1 (7), w2 (7*N, row-major), b2 (N)

Every name is one face's (v1 or v2: ``params.FACES``), each at most once, and its range lies
within that parameter's drawable range; a table that is exactly the v1 six is written as
version 1 (one model, one encoding). The default v2 model (2-7-12) is 8 + 227 + 4*117 = 703
bytes.

These bytes are canonical: the model id is the first 12 hex digits of their SHA-256, so two peers
holding the same id run the same network on the same parameter table, bit for bit.
"""

from __future__ import annotations

import hashlib
import struct
from pathlib import Path

import numpy as np

from ..errors import WeightsError
from .mlp import HIDDEN, OUTPUTS, Weights
from .params import MAX_TABLE, V1_TABLE, ParamTable

MAGIC = b"EMOW"
FORMAT_VERSION = 1
FORMAT_VERSION_TABLE = 2
HEADER = struct.Struct("<4sBBBB")
RANGE = struct.Struct("<ff")
MODEL_ID_HEX = 12
MAX_WEIGHTS_BYTES = 4096


def _shapes(dims: int, outputs: int) -> list[tuple[int, ...]]:
    return [(dims, HIDDEN), (HIDDEN,), (HIDDEN, outputs), (outputs,)]


def table_to_bytes(table: ParamTable) -> bytes:
    """The parameter table as a version-2 file stores it."""
    return b"".join(bytes([len(n)]) + n.encode("ascii") + RANGE.pack(lo, hi)
                    for n, lo, hi in zip(table.names, table.lo, table.hi, strict=True))


def weights_to_bytes(w: Weights, table: ParamTable = V1_TABLE) -> bytes:
    """Canonical bytes of ``w`` (float32) with outputs ``table``: version 1 for the v1 table,
    version 2 (the table in the file) for any other."""
    if len(table) != w.outputs:
        raise WeightsError(f"{w.outputs} outputs but a table of {len(table)} parameters")
    body = b"".join(np.asarray(a, dtype="<f4").tobytes() for a in w.arrays())
    if table.is_v1:
        return HEADER.pack(MAGIC, FORMAT_VERSION, w.dims, HIDDEN, OUTPUTS) + body
    return (HEADER.pack(MAGIC, FORMAT_VERSION_TABLE, w.dims, HIDDEN, w.outputs)
            + table_to_bytes(table) + body)


def _read_table(data: bytes, n: int) -> tuple[ParamTable, int]:
    names, los, his, at = [], [], [], HEADER.size
    for i in range(n):
        if at >= len(data):
            raise WeightsError(f"the parameter table ends in entry {i}")
        size = data[at]
        raw = data[at + 1:at + 1 + size]
        if not 1 <= size <= 32 or len(raw) != size or at + 1 + size + RANGE.size > len(data):
            raise WeightsError(f"parameter table entry {i}: a name of 1 to 32 bytes and a range")
        try:
            name = raw.decode("ascii")
        except UnicodeDecodeError:
            raise WeightsError(f"parameter table entry {i}: the name is not ASCII") from None
        lo, hi = RANGE.unpack_from(data, at + 1 + size)
        names.append(name)
        los.append(lo)
        his.append(hi)
        at += 1 + size + RANGE.size
    return ParamTable(tuple(names), tuple(los), tuple(his)), at


def parse_weights(data: bytes) -> tuple[Weights, ParamTable]:
    """Parse canonical bytes into the network and its parameter table; raise WeightsError on
    any mismatch."""
    if len(data) < HEADER.size or len(data) > MAX_WEIGHTS_BYTES:
        raise WeightsError(f"weights must be {HEADER.size} to {MAX_WEIGHTS_BYTES} bytes, "
                           f"got {len(data)}")
    magic, version, dims, hidden, outputs = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise WeightsError("not an emolink weights file (bad magic)")
    if version == FORMAT_VERSION:
        if dims not in (2, 3) or hidden != HIDDEN or outputs != OUTPUTS:
            raise WeightsError(f"unsupported topology {dims}-{hidden}-{outputs}")
        table, at = V1_TABLE, HEADER.size
    elif version == FORMAT_VERSION_TABLE:
        if dims not in (2, 3) or hidden != HIDDEN or not 1 <= outputs <= MAX_TABLE:
            raise WeightsError(f"unsupported topology {dims}-{hidden}-{outputs}")
        table, at = _read_table(data, outputs)
        if table.is_v1:
            raise WeightsError("a version 2 file with the v1 table: that model is written as "
                               "version 1")
    else:
        raise WeightsError(f"unsupported weights format version {version}")
    shapes = _shapes(dims, outputs)
    count = sum(int(np.prod(s)) for s in shapes)
    if len(data) != at + 4 * count:
        raise WeightsError(f"a {dims}-7-{outputs} weights file is {at + 4 * count} bytes, "
                           f"got {len(data)}")
    flat = np.frombuffer(data, dtype="<f4", offset=at).astype(np.float64)
    if not np.isfinite(flat).all():
        raise WeightsError("weights contain NaN or infinity")
    arrays, k = [], 0
    for s in shapes:
        n = int(np.prod(s))
        arrays.append(flat[k:k + n].reshape(s))
        k += n
    return Weights(*arrays), table


def weights_from_bytes(data: bytes) -> Weights:
    """The network of canonical bytes (``parse_weights`` without the table)."""
    return parse_weights(data)[0]


def model_id(data: bytes) -> str:
    """Short id of canonical weights bytes: 12 hex digits of SHA-256."""
    return hashlib.sha256(data).hexdigest()[:MODEL_ID_HEX]


def save_weights(w: Weights, path: str | Path, table: ParamTable = V1_TABLE) -> str:
    """Write ``w`` to ``path``; return its model id."""
    data = weights_to_bytes(w, table)
    Path(path).write_bytes(data)
    return model_id(data)


def read_weights_file(path: str | Path) -> bytes:
    """The raw bytes of a weights file, validated; raise WeightsError if unusable."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise WeightsError(f"{path}: cannot read ({exc.strerror})") from None
    parse_weights(data)
    return data
