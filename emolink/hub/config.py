"""The hub's limits and settings (named constants with their defaults), and its counters."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field

from .limits import ABUSE_LIMIT, PING_BURST, PING_RATE_HZ, POINT_BURST, POINT_RATE_HZ
from .room import MAX_PARTICIPANTS, SLOW_CLOSE_S, STALE_AFTER_S

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
DEFAULT_TICK_HZ = 20.0
JOIN_DEADLINE_S = 10.0          # a connection must send HELLO this soon after the handshake
WRITE_BUFFER_LIMIT = 16 * 1024  # bytes queued for a viewer before it counts as blocked
SOCKET_SEND_BUFFER = 32 * 1024  # kernel send buffer per connection (Linux doubles it): a slow
                                # peer's backlog shows up in our write buffer, not in the kernel
MAX_WRITE_BUFFER = 64 * 1024   # bytes queued for any peer, beyond the largest message the hub
                                # itself queued for it, before the connection is aborted
MAX_EARLY_EVENTS = 8            # messages a peer may pipeline before its session starts
MAX_BAD_MESSAGES = 20           # a connection sending more invalid messages than this is closed
MAX_ROOMS = 1000
STATS_INTERVAL_S = 10.0
LISTEN_BACKLOG = 4096           # pending connections the kernel may queue (a class joining at once)
MAX_CONNECTIONS = 10_000        # open websocket connections; the next gets HTTP 503
PING_INTERVAL_S = 10.0          # keepalive ping every this long ...
PING_TIMEOUT_S = 10.0           # ... and a peer that does not answer in this long is dropped
CLOSE_TIMEOUT_S = 2.0           # a closing handshake the peer ignores is cut after this long


def raise_open_file_limit() -> int:
    """Raise this process's open-file limit to its hard limit; return the new soft limit."""
    import resource

    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if hard == resource.RLIM_INFINITY or soft < hard:
        target = hard if hard != resource.RLIM_INFINITY else max(soft, 1 << 20)
        with contextlib.suppress(ValueError, OSError):
            resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
    return resource.getrlimit(resource.RLIMIT_NOFILE)[0]


@dataclass
class HubConfig:
    """Everything a hub can be told at start; defaults are the documented limits."""

    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT
    tick_hz: float = DEFAULT_TICK_HZ
    stale_after: float = STALE_AFTER_S
    slow_close: float = SLOW_CLOSE_S
    join_deadline: float = JOIN_DEADLINE_S
    write_buffer_limit: int = WRITE_BUFFER_LIMIT
    socket_send_buffer: int = SOCKET_SEND_BUFFER
    max_rooms: int = MAX_ROOMS
    max_participants: int = MAX_PARTICIPANTS
    max_connections: int = MAX_CONNECTIONS
    point_rate: float = POINT_RATE_HZ
    point_burst: float = POINT_BURST
    abuse_limit: int = ABUSE_LIMIT
    ping_rate: float = PING_RATE_HZ         # pings a second a peer may send ...
    ping_burst: float = PING_BURST          # ... and at once; one more closes it
    ping_interval: float = PING_INTERVAL_S
    ping_timeout: float = PING_TIMEOUT_S
    stats_interval: float = STATS_INTERVAL_S
    secret: str | None = None               # rooms are private: connections need a token
    origins: list[str] | None = None        # allowed Origin headers (None: any, or none)
    certfile: str | None = None             # TLS: serve wss://
    keyfile: str | None = None
    redis_url: str | None = None            # a cluster: rooms shared through this Redis
    reuse_port: bool = False                # SO_REUSEPORT: several hubs on one port (workers)
    # Benchmark only: send each point to every viewer at once instead of batching per tick, to
    # measure what batching saves. Not for production: it multiplies frames by the point rate.
    forward_each: bool = False


@dataclass
class HubStats:
    """Counters since start; ``rate()`` turns the deltas into per-second figures."""

    points_in: int = 0
    bad_messages: int = 0
    frames_out: int = 0
    bytes_out: int = 0
    closed_slow: int = 0
    tick_errors: int = 0
    _last: tuple[float, int, int] = field(default=(0.0, 0, 0))

    def rate(self, now: float) -> tuple[float, float]:
        t0, p0, b0 = self._last
        self._last = (now, self.points_in, self.bytes_out)
        dt = max(now - t0, 1e-9)
        return (self.points_in - p0) / dt, (self.bytes_out - b0) / dt
