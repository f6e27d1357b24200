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
PONG_RATE_HZ = 2.0        # pongs per second a peer may send (answers to our keepalive ping,
PONG_BURST = 10.0         # or unsolicited heartbeats); one more over the rate closes it
FRAGMENT_RATE_HZ = 20.0   # continuation frames per second (a fragmented message is refused
FRAGMENT_BURST = 40.0     # anyway); one more over the rate closes the connection
REQUEST_RATE_HZ = 5.0     # SUBSCRIBE and MEMBERS requests per second a viewer may send ...
REQUEST_BURST = 10.0      # ... and at once; one more: ERROR RATE, the request not applied
REQUEST_ABUSE_LIMIT = 50  # requests (or a room's notices) over the rate within 10 s: a flood
MAX_FRAMES_PER_READ = 64  # frames handled before the shell lets other connections run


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


NOTICE_RATE_HZ = 0.1      # a room's notices (NOTICE "notice"): one every 10 s ...
NOTICE_BURST = 3.0        # ... after a few at once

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
    pong_rate: float = PONG_RATE_HZ
    pong_burst: float = PONG_BURST
    fragment_rate: float = FRAGMENT_RATE_HZ
    fragment_burst: float = FRAGMENT_BURST
    request_rate: float = REQUEST_RATE_HZ
    request_burst: float = REQUEST_BURST
    max_bad: int = MAX_BAD_MESSAGES
    forward_each: bool = False


SNAPSHOT_BUDGET = 64 * 1024 * 1024   # bytes of snapshots on their way to viewers, hub-wide


SNAPSHOT_SHARE_PER_ADDRESS = 4      # one address may hold at most 1/4 of the budget


class SnapshotBudget:
    """Snapshots on their way to viewers, bounded hub-wide: a viewer that never reads holds its
    snapshot's bytes until it is dropped, so joins past the budget are refused (FULL) instead
    of growing the hub's memory. Released when the snapshot is out or the viewer gone.

    A snapshot is one buffer shared by every viewer that joins in its tick (the shell queues
    it without a copy), so a buffer is charged once, however many hold it, and freed with its
    last holder. One address may hold at most a ``SNAPSHOT_SHARE_PER_ADDRESS``th of the budget:
    viewers that never read, from one address, cannot keep another address's viewer out."""

    def __init__(self, limit: int = SNAPSHOT_BUDGET, shared: bool = True) -> None:
        self.limit = limit
        # Whether the transports keep the buffer they are given (uvloop does) or copy what the
        # kernel did not take (asyncio's selector transports, bytearray.extend, on 3.11): then
        # every holder is charged its own copy.
        self.shared = shared
        self.pending: dict[int, int] = {}     # connection -> its snapshot's size
        self.total = 0                        # bytes of distinct buffers held
        self._held: dict[int, tuple[int, str | None]] = {}   # connection -> (buffer, address)
        self._buffers: dict[int, tuple[bytes, int]] = {}  # id(buffer) -> (buffer, holders)
        self._of_address: dict[tuple[str, int], int] = {}    # (address, buffer) -> holders
        self._address_bytes: dict[str, int] = {}        # address -> bytes of its buffers

    def fits(self, size: int, body: bytes = b"", address: str | None = None) -> bool:
        """Whether a viewer of ``address`` may take ``body`` (``size`` bytes) now."""
        key = id(body)
        new = 0 if self.shared and key in self._buffers else size
        if self.total + new > self.limit and self.pending:
            return False
        if address is None or (address, key) in self._of_address:
            return True
        mine = self._address_bytes.get(address, 0)
        return mine == 0 or mine + size <= self.limit // SNAPSHOT_SHARE_PER_ADDRESS

    def take(self, conn: int, body: bytes, address: str | None = None) -> None:
        self.release(conn)
        key, size = id(body) if self.shared else -conn, len(body)   # (-conn: its own copy)
        _, holders = self._buffers.get(key, (body, 0))
        if holders == 0:
            self.total += size
        self._buffers[key] = (body, holders + 1)      # (kept: its id stays its own)
        if address is not None:
            n = self._of_address.get((address, key), 0)
            if n == 0:
                self._address_bytes[address] = self._address_bytes.get(address, 0) + size
            self._of_address[(address, key)] = n + 1
        self._held[conn] = (key, address)
        self.pending[conn] = size

    def release(self, conn: int) -> None:
        size = self.pending.pop(conn, None)
        if size is None:
            return
        key, address = self._held.pop(conn)
        body, holders = self._buffers.pop(key)
        if holders > 1:
            self._buffers[key] = (body, holders - 1)
        else:
            self.total -= size
        if address is not None:
            n = self._of_address.pop((address, key)) - 1
            if n:
                self._of_address[(address, key)] = n
            else:
                left = self._address_bytes.pop(address) - size
                if left:
                    self._address_bytes[address] = left
