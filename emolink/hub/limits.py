"""Per-connection rate limiting: a token bucket, pure (time is passed in)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

POINT_RATE_HZ = 30.0      # sustained points per second a connection may send (3x the client's)
POINT_BURST = 30.0        # points it may send at once
ABUSE_WINDOW_S = 10.0     # excess points are counted over windows this long ...
ABUSE_LIMIT = 200         # ... and more than this many in one window closes the connection
PING_RATE_HZ = 1.0        # pings per second a peer may send (websockets' keepalive: 1 per 20 s)
PING_BURST = 5.0          # pings it may send at once; one more over the rate closes it


SLACK = 1e-3              # of a step: the bucket's allowance for rounding (TokenBucket.ahead)


@dataclass(slots=True)
class TokenBucket:
    """``take(now)`` is False for a point over the rate; ``abusive`` once excess is sustained.

    A bucket of ``burst`` tokens refilled at ``rate`` a second, kept as the generic cell rate
    algorithm keeps it (one time instead of a token count and a time): ``due`` is when the
    bucket would be full again were nothing more taken, and a take is allowed while ``due`` is
    at most ``burst - 1`` takes ahead of now. A take reads three fields and writes one: it runs
    for every point the hub receives.

    A point over the rate is not lost: the room keeps only the latest point anyway, so excess
    points are coalesced into the next frame like any others. What the bucket bounds is how long
    a peer may keep that up: more than ``limit`` refusals within one ``window`` of seconds.
    """

    rate: float = POINT_RATE_HZ
    burst: float = POINT_BURST
    window: float = ABUSE_WINDOW_S
    limit: int = ABUSE_LIMIT
    due: float = -math.inf
    window_start: float = -math.inf
    excess: int = 0
    step: float = field(init=False)     # seconds one take adds to ``due``
    ahead: float = field(init=False)    # how far ``due`` may be ahead of now for a take

    def __post_init__(self) -> None:
        if not self.rate > 0:
            raise ValueError(f"a bucket's rate must be positive, not {self.rate}")
        self.step = 1.0 / self.rate
        # ``due`` is a sum of steps on a clock of large values: rounded, the last take of a
        # full burst can find it a hair past ``(burst - 1) * step``. A thousandth of a step
        # of slack keeps every token of the burst (and allows nothing a token bucket would not
        # but within that thousandth).
        self.ahead = (self.burst - 1.0 + SLACK) * self.step if self.burst >= 1.0 else -math.inf

    def take(self, now: float) -> bool:
        due = self.due
        if due < now:
            due = now
        if due - now <= self.ahead:
            self.due = due + self.step
            return True
        if now - self.window_start >= self.window:
            self.window_start, self.excess = now, 0
        self.excess += 1
        return False

    @property
    def abusive(self) -> bool:
        """Whether the refusals in the current window are over ``limit`` (read after a refusal)."""
        return self.excess > self.limit


MAX_BAD_MESSAGES = 20     # a connection sending more invalid messages than this is closed


@dataclass(frozen=True)
class SessionLimits:
    """The per-connection limits a session enforces (from the hub's configuration)."""

    join_deadline: float = 10.0
    point_rate: float = POINT_RATE_HZ
    point_burst: float = POINT_BURST
    abuse_limit: int = ABUSE_LIMIT
    ping_rate: float = PING_RATE_HZ
    ping_burst: float = PING_BURST
    max_bad: int = MAX_BAD_MESSAGES
    forward_each: bool = False


SNAPSHOT_BUDGET = 64 * 1024 * 1024   # bytes of snapshots on their way to viewers, hub-wide


class SnapshotBudget:
    """Snapshots on their way to viewers, bounded hub-wide: a viewer that never reads holds its
    snapshot's bytes until it is dropped, so joins past the budget are refused (FULL) instead
    of growing the hub's memory. Released when the snapshot is out or the viewer gone."""

    def __init__(self, limit: int = SNAPSHOT_BUDGET) -> None:
        self.limit = limit
        self.pending: dict[int, int] = {}     # connection -> its snapshot's size
        self.total = 0

    def fits(self, size: int) -> bool:
        return self.total + size <= self.limit or not self.pending

    def take(self, conn: int, size: int) -> None:
        self.release(conn)
        self.pending[conn] = size
        self.total += size

    def release(self, conn: int) -> None:
        self.total -= self.pending.pop(conn, 0)
