"""What the bench's child processes share: the start handshake, the clock, and their logs.

A child (one in each namespace) is started with one JSON argument, connects its clients, prints
``ready <json>`` and waits for ``go <T0>`` on stdin. ``T0`` is a ``time.monotonic()`` instant:
CLOCK_MONOTONIC is the same in every network namespace, so send and arrival times taken in
different processes compare directly.
"""

from __future__ import annotations

import asyncio
import json
import sys
import time
from typing import Any

import numpy as np


def qcode(q: bytes | np.ndarray) -> int:
    """A two-axis quantised point as one integer (x << 8 | y): what the logs store."""
    return int(q[0]) << 8 | int(q[1])


class Log:
    """Append-only columns (participant id, point code, time), saved as numpy arrays."""

    def __init__(self) -> None:
        self.pid: list[int] = []
        self.q: list[int] = []
        self.t: list[float] = []

    def add(self, pid: int, q: int, t: float) -> None:
        self.pid.append(pid)
        self.q.append(q)
        self.t.append(t)

    def arrays(self, prefix: str) -> dict[str, np.ndarray]:
        return {f"{prefix}_pid": np.array(self.pid, dtype=np.int32),
                f"{prefix}_q": np.array(self.q, dtype=np.int32),
                f"{prefix}_t": np.array(self.t, dtype=np.float64)}


async def ready_then_go(info: dict[str, Any]) -> float:
    """Say ``ready`` with ``info``; return the ``T0`` the bench answers with."""
    print("ready " + json.dumps(info), flush=True)
    line = await asyncio.get_running_loop().run_in_executor(None, sys.stdin.readline)
    if not line.startswith("go "):
        raise SystemExit(f"expected 'go T0', got {line!r}")
    return float(line.split()[1])


async def sleep_until(t: float) -> None:
    await asyncio.sleep(max(0.0, t - time.monotonic()))


def save(path: str, meta: dict[str, Any], **arrays: np.ndarray) -> None:
    columns: dict[str, Any] = {"meta": np.array(json.dumps(meta)), **arrays}
    np.savez(path, **columns)
