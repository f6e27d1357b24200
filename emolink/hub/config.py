"""The hub's limits and settings (named constants with their defaults), and its counters."""

from __future__ import annotations

import contextlib
from collections import Counter
from dataclasses import dataclass, field

from .admission import (
    IPV6_PREFIX,
    MAX_HANDSHAKES,
    NEW_PER_S,
    PER_ADDRESS,
    ROOMS_PER_ADDRESS,
    UNJOINED_PER_ADDRESS,
)
from .limits import (
    ABUSE_LIMIT,
    MAX_BAD_MESSAGES,
    PING_BURST,
    PING_RATE_HZ,
    POINT_BURST,
    POINT_RATE_HZ,
    SNAPSHOT_BUDGET,
)
from .options import option
from .room import MAX_PARTICIPANTS, SLOW_CLOSE_S, STALE_AFTER_S
from .subscriptions import FULL_VIEW_LIMIT

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
DEFAULT_TICK_HZ = 20.0
JOIN_DEADLINE_S = 10.0          # a connection must send HELLO this soon after the handshake
WRITE_BUFFER_LIMIT = 16 * 1024  # bytes queued for a viewer before it counts as blocked
HEARTBEAT_TTL_S = 6.0           # cluster: a hub whose heartbeat is this old is dead ...
REAP_INTERVAL_S = 2.0           # ... looked for this often by every hub (cluster/keys.py)
RESUME_GRACE_S = 30.0           # a lost sender's seat waits this long for its resume secret
MAX_BACKLOG_S = 0.5             # ... or this many seconds of its link's measured rate
SOCKET_SEND_BUFFER = 32 * 1024  # kernel send buffer per connection (Linux doubles it): a slow
                                # peer's backlog shows up in our write buffer, not in the kernel
MAX_WRITE_BUFFER = 64 * 1024   # bytes queued for any peer, beyond the largest message the hub
                                # itself queued for it, before the connection is aborted
MAX_ROOMS = 1000
STATS_INTERVAL_S = 10.0
LISTEN_BACKLOG = 4096           # pending connections the kernel may queue (a class joining at once)
MAX_CONNECTIONS = 10_000        # open websocket connections; the next gets HTTP 503
PING_INTERVAL_S = 10.0          # keepalive ping every this long ...
PING_TIMEOUT_S = 10.0           # ... and a peer that does not answer in this long is dropped
HANDSHAKE_TIMEOUT_S = 5.0       # a connection must finish its HTTP request this soon
CLOSE_TIMEOUT_S = 2.0           # a closing handshake the peer ignores is cut after this long
__all__ = ["MAX_BAD_MESSAGES"]  # re-exported: the limit tests name
DRAIN_SECONDS = 10.0            # SIGTERM: clients are closed with 1012 over this window
LOG_FORMATS = ("text", "json")


def raise_open_file_limit() -> int:
    """Raise this process's open-file limit to its hard limit; return the new soft limit
    (-1 where the platform has no such limit to raise, as on Windows)."""
    try:
        import resource
    except ImportError:
        return -1
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if hard == resource.RLIM_INFINITY or soft < hard:
        target = hard if hard != resource.RLIM_INFINITY else max(soft, 1 << 20)
        with contextlib.suppress(ValueError, OSError):
            resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
    return resource.getrlimit(resource.RLIMIT_NOFILE)[0]


@dataclass
class HubConfig:
    """Everything a hub can be told at start; defaults are the documented limits.

    Each field is also a flag of ``emolink hub``, a key of its configuration file and an
    ``EMOLINK_`` environment variable (``options.py``): add a field here and it is all three."""

    host: str = option(DEFAULT_HOST, "address to listen on")
    port: int = option(DEFAULT_PORT, "port to listen on; 0 picks a free port", check="port")
    tick_hz: float = option(DEFAULT_TICK_HZ, "frames per second to each viewer", check="positive")
    model: str | None = option(None, "weights file or built-in name the rooms run (default: "
                               "paper-v2; paper: the seed's)",
                               metavar="FILE")
    stale_after: float = option(STALE_AFTER_S, "seconds of silence before a participant is "
                                "marked stale", check="positive")
    slow_close: float = option(SLOW_CLOSE_S, "seconds a blocked viewer whose link makes no "
                               "progress may stay before it is dropped", check="positive")
    max_backlog: float = option(MAX_BACKLOG_S, "seconds of frames queued for a viewer (at its "
                                "link's measured rate) before it is skipped and coalesced",
                                check="positive")
    resume_grace: float = option(RESUME_GRACE_S, "seconds a lost sender's seat is held, stale, "
                                 "for its resume secret", check="positive")
    join_deadline: float = option(JOIN_DEADLINE_S, "seconds a connection has to send HELLO",
                                  check="positive")
    write_buffer_limit: int = option(WRITE_BUFFER_LIMIT, "bytes queued for a viewer before it "
                                     "counts as blocked", check="positive")
    socket_send_buffer: int = option(SOCKET_SEND_BUFFER, "kernel send buffer per connection, "
                                     "bytes (0: the system's)", check="nonneg")
    max_rooms: int = option(MAX_ROOMS, "rooms per hub; then HELLO is refused FULL",
                            check="positive")
    max_participants: int = option(MAX_PARTICIPANTS, "senders per room", check="positive")
    full_view_limit: int = option(FULL_VIEW_LIMIT, "participants a room may have for a viewer "
                                  "that does not SUBSCRIBE to see it whole; past it such a "
                                  "viewer gets the SUMMARY only", check="nonneg")
    max_connections: int = option(MAX_CONNECTIONS, "open websocket connections; the next gets "
                                  "HTTP 503", check="positive")
    max_unauthenticated: int = option(0, "private hub: websockets without a valid token yet "
                                      "(0: a quarter of max-connections)", check="nonneg")
    handshake_timeout: float = option(HANDSHAKE_TIMEOUT_S, "seconds a connection has to finish "
                                      "its HTTP request", check="positive")
    snapshot_budget: int = option(SNAPSHOT_BUDGET, "bytes of room snapshots on their way to "
                                  "viewers, hub-wide; past it a viewer's HELLO is refused FULL",
                                  check="positive")
    max_handshakes: int = option(MAX_HANDSHAKES, "connections in their HTTP handshake; at the "
                                 "cap the address holding most gives one up", check="positive")
    per_address: int = option(PER_ADDRESS, "connections from one address (a seat held for "
                              "its resume secret counts as one)", check="positive")
    rooms_per_address: int = option(ROOMS_PER_ADDRESS, "rooms one address may be in (live or "
                                    "held seats) and still open another", check="positive")
    ipv6_prefix: int = option(IPV6_PREFIX, "IPv6 addresses count as one per prefix of this "
                              "many bits for the per-address limits (128: each its own)",
                              check="positive")
    unjoined_per_address: int = option(UNJOINED_PER_ADDRESS, "connections from one address "
                                       "that have not joined yet", check="positive")
    new_per_address: float = option(NEW_PER_S, "new connections a second from one address "
                                    "(bursts of 10 times as many)", check="positive")
    trusted_proxies: list[str] | None = option(None, "addresses of proxies in front of the hub: "
                                               "their clients' address is the last of "
                                               "--client-address-header", metavar="IP[,IP...]")
    client_address_header: str = option("X-Forwarded-For", "the header a trusted proxy names "
                                        "its client in")
    point_rate: float = option(POINT_RATE_HZ, "points/s per connection before excess is "
                               "counted", check="positive")
    point_burst: float = option(POINT_BURST, "points a connection may send at once",
                                check="positive")
    abuse_limit: int = option(ABUSE_LIMIT, "excess points within 10 s that close a connection",
                              check="positive")
    ping_rate: float = option(PING_RATE_HZ, "pings/s a peer may send ...", check="positive")
    ping_burst: float = option(PING_BURST, "... and at once; one more closes it",
                               check="positive")
    ping_interval: float = option(PING_INTERVAL_S, "keepalive ping every this many seconds",
                                  check="positive")
    ping_timeout: float = option(PING_TIMEOUT_S, "drop a peer silent this long after a ping, "
                                 "seconds", check="positive")
    stats_interval: float = option(STATS_INTERVAL_S, "seconds between stats log lines",
                                   check="positive")
    secret: str | None = option(None, "make rooms private: connections need a token signed "
                                "with this (at least 32 bytes)", secret=True)
    origins: list[str] | None = option(None, "allowed Origin headers (browsers); others get "
                                       "403", metavar="URL[,URL...]")
    embed_origins: list[str] | None = option(None, "sites that may show /embed/map and "
                                             "/embed/grid in an iframe (CSP frame-ancestors); "
                                             "none by default", check="origins",
                                             metavar="URL[,URL...]")
    require_origin: bool = option(False, "with --origins, also refuse clients that send no "
                                  "Origin (native ones)")
    certfile: str | None = option(None, "TLS certificate (PEM): serve wss://", metavar="FILE")
    keyfile: str | None = option(None, "TLS private key (PEM)", metavar="FILE")
    log_format: str = option("text", "log lines as text, or one JSON object per line",
                             check=LOG_FORMATS)
    log_names: bool = option(True, "log participants' names at join and leave (off: ids only)")
    health: bool = option(True, "answer GET /healthz (200 serving, 503 draining or unhealthy)")
    metrics: bool = option(True, "answer GET /metrics (Prometheus text format)")
    metrics_listen: str | None = option(None, "serve /metrics on this HOST:PORT only, not on "
                                        "the hub's port", check="host:port", metavar="HOST:PORT")
    metrics_token: str | None = option(None, "require 'Authorization: Bearer TOKEN' for "
                                       "/metrics", secret=True)
    drain_seconds: float = option(DRAIN_SECONDS, "on SIGTERM, close every client with 1012 "
                                  "spread over this many seconds (0: at once)", check="nonneg")
    redis: str | None = option(None, "join a cluster: rooms are shared with every hub on this "
                               "Redis (redis://HOST:PORT/DB), or on this Redis Cluster "
                               "(redis+cluster://HOST:PORT[,HOST:PORT...])", check="redis-url",
                               metavar="URL")
    heartbeat_ttl: float = option(HEARTBEAT_TTL_S, "cluster: a hub silent this long is dead "
                                  "and its participants leave, seconds", check="positive")
    reap_interval: float = option(REAP_INTERVAL_S, "cluster: each hub looks for dead hubs this "
                                  "often, seconds", check="positive")
    workers: int = option(1, "hub processes on this port, one per core (needs --redis)",
                          check="positive")
    reuse_port: bool = option(False, "share the port with other hub processes (SO_REUSEPORT; "
                              "--workers sets it)")
    # Benchmark only: send each point to every viewer at once instead of batching per tick, to
    # measure what batching saves. Not for production: it multiplies frames by the point rate.
    forward_each: bool = option(False, "benchmark mode: forward every point at once instead "
                                "of per tick")


@dataclass
class HubStats:
    """Counters since start; ``rate()`` turns the deltas into per-second figures."""

    points_in: int = 0
    frames_out: int = 0
    bytes_out: int = 0
    closed_slow: int = 0
    tick_errors: int = 0
    refused_connections: int = 0     # TCP connections refused by the limits per address
    errors: Counter[int] = field(default_factory=Counter)            # ERROR code -> count
    closes: Counter[tuple[int, str]] = field(default_factory=Counter)  # (close code, reason)
    _last: tuple[float, int, int] = field(default=(0.0, 0, 0))

    @property
    def bad_messages(self) -> int:
        """Messages refused with an ERROR, all codes."""
        return sum(self.errors.values())

    def rate(self, now: float) -> tuple[float, float]:
        t0, p0, b0 = self._last
        self._last = (now, self.points_in, self.bytes_out)
        dt = max(now - t0, 1e-9)
        return (self.points_in - p0) / dt, (self.bytes_out - b0) / dt
