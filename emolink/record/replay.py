"""Replay: a recording played into a room as its original participants, at ``speed`` times.

Every recorded participant (each key of the timeline) becomes a ``Sender`` with its recorded
name, joining when it joined and leaving when it left, sending each recorded point at its
recorded time divided by ``speed``. Senders send at most ``rate`` points a second (coalescing, as
the hub did), and always the last.

On a private hub a token is one seat, so each participant needs its own: ``token_for(name)``
gives it (``emolink replay`` mints them with the hub's secret). One ``token`` for everyone
would make each join replace the last.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass
from ssl import SSLContext

import numpy as np

from ..protocol import dequantise
from ..sender.client import DEFAULT_RATE_HZ, Sender
from .timeline import Timeline

MAX_RATE_HZ = 25.0          # under the hub's 30 points/s a connection
JOIN_TIMEOUT_S = 15.0


@dataclass
class ReplayReport:
    participants: int
    points: int
    seconds: float


async def replay(tl: Timeline, url: str, room: str, speed: float = 1.0,
                 token: str | None = None, ssl: SSLContext | None = None,
                 progress: Callable[[float, int], None] | None = None,
                 linger_s: float = 1.0,
                 token_for: Callable[[str], str] | None = None) -> ReplayReport:
    """Play ``tl`` into ``room``; those still there at the end stay ``linger_s`` seconds more
    (so viewers see the final state), then everyone leaves and this returns. ``token_for``
    (a participant's name -> its token) wins over ``token``, which suits one participant."""
    if speed <= 0:
        raise ValueError("speed must be positive")
    if token is not None and token_for is None and len(set(tl.names)) > 1:
        raise ValueError("a token is one seat: replaying several participants needs one token "
                         "each (token_for)")
    rate = min(DEFAULT_RATE_HZ * speed, MAX_RATE_HZ)
    joined_at = tl.joined[np.isfinite(tl.joined)]
    t0 = float(joined_at.min()) if len(joined_at) else 0.0
    # One schedule of actions by time: (time after start in s, order, key, action index).
    n_keys = len(tl.names)
    order = np.argsort(tl.t, kind="stable")
    times = (tl.t[order] - t0) / speed
    keys, points = tl.key[order], dequantise(tl.q[order])
    joins = (tl.joined - t0) / speed
    leaves = (tl.left - t0) / speed
    senders: dict[int, Sender] = {}
    start = time.monotonic()

    async def at(t: float) -> None:
        delay = start + t - time.monotonic()
        if delay > 0:
            await asyncio.sleep(delay)

    async def join(k: int) -> None:
        name = tl.names[k]
        s = Sender(url, room, name, rate=rate, ssl=ssl,
                   token=token_for(name) if token_for is not None else token)
        senders[k] = s
        s.start()

    async def leave(k: int) -> None:
        s = senders.pop(k, None)
        if s is not None:
            await s.close()

    events: list[tuple[float, int, int, int]] = []       # (time, kind, key, point index)
    events += [(float(joins[k]), 0, k, -1) for k in range(n_keys) if np.isfinite(joins[k])]
    events += [(float(leaves[k]), 2, k, -1) for k in range(n_keys) if not np.isnan(leaves[k])]
    events.sort()
    i_point = 0
    try:
        for when, kind, k, _unused in events + [(float("inf"), 3, -1, -1)]:
            # Points due before this membership event go out first.
            while i_point < len(times) and times[i_point] <= when:
                await at(float(times[i_point]))
                s = senders.get(int(keys[i_point]))
                if s is not None:
                    s.set_point(*(float(v) for v in points[i_point]))
                i_point += 1
                if progress is not None and i_point % 1000 == 0:
                    progress(time.monotonic() - start, i_point)
            if kind == 3:
                break
            await at(when)
            await (join(k) if kind == 0 else leave(k))
        if senders:
            await asyncio.wait_for(asyncio.gather(
                *(s.wait_connected(JOIN_TIMEOUT_S) for s in senders.values())),
                JOIN_TIMEOUT_S)
            await asyncio.sleep(2.0 / rate + linger_s)  # the final points go out, and stay
    finally:
        with contextlib.suppress(Exception):
            await asyncio.gather(*(s.close() for s in senders.values()))
    return ReplayReport(n_keys, len(times), time.monotonic() - start)
