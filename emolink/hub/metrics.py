"""The hub's Prometheus metrics: one registry per ``Hub``, read at scrape time.

The hot path stays plain ints: the hub counts points, frames and bytes in ``HubStats`` as it
always has, and ``HubCollector`` turns those into samples only when ``/metrics`` is scraped, so a
point costs no lock or ``Counter.inc()``. Only the tick duration is observed as it happens (a
histogram, once per tick), and the cluster's Redis counters are ordinary prometheus-client
``Counter`` objects the cluster code increments (``hub.metrics.redis_messages_in.inc()``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import Protocol

from prometheus_client import CollectorRegistry, Counter, Histogram, generate_latest
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, Metric
from prometheus_client.registry import Collector

from ..protocol import ErrorCode
from .config import HubStats
from .room import Room

PREFIX = "emolink_hub_"
# Tick duration buckets, seconds: a tick of a few idle rooms takes ~0.1 ms, the 50 ms of a
# 20 Hz tick is the budget.
TICK_BUCKETS_S = (0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25)


def code_name(code: int) -> str:
    try:
        return ErrorCode(code).name
    except ValueError:
        return str(code)


class MetricsSource(Protocol):
    """What the collector reads from a hub at scrape time."""

    stats: HubStats
    open_sessions: int

    @property
    def rooms(self) -> Mapping[str, Room]: ...
    def blocked(self, conn: int) -> bool: ...


class HubCollector(Collector):
    """Gauges and counters read from the hub's rooms and ``HubStats`` at scrape time."""

    def __init__(self, hub: MetricsSource, draining: Callable[[], bool],
                 healthy: Callable[[], bool]) -> None:
        self.hub, self.draining, self.healthy = hub, draining, healthy

    def collect(self) -> Iterator[Metric]:
        hub, stats = self.hub, self.hub.stats
        rooms = list(hub.rooms.values())
        conns = hub.open_sessions

        def gauge(name: str, text: str, value: float) -> GaugeMetricFamily:
            return GaugeMetricFamily(PREFIX + name, text, value=value)

        def counter(name: str, text: str, value: float) -> CounterMetricFamily:
            return CounterMetricFamily(PREFIX + name, text, value=value)

        yield gauge("connections", "Open websocket connections.", conns)
        yield gauge("rooms", "Rooms with anyone in them.", len(rooms))
        yield gauge("participants", "Senders in all rooms.",
                    sum(len(r.participants) for r in rooms))
        yield gauge("viewers", "Viewers in all rooms.", sum(len(r.viewers) for r in rooms))
        yield gauge("blocked_viewers", "Viewers whose write buffer is over the limit now.",
                    sum(1 for r in rooms for v in list(r.viewers) if hub.blocked(v)))
        yield gauge("draining", "1 while the hub drains (SIGTERM), else 0.",
                    1 if self.draining() else 0)
        yield gauge("healthy", "1 while /healthz answers 200, else 0.",
                    1 if self.healthy() else 0)
        yield counter("points_in", "POINT messages received.", stats.points_in)
        yield counter("frames_out", "Messages sent to viewers by ticks.", stats.frames_out)
        yield counter("bytes_out", "Payload bytes sent to viewers by ticks.", stats.bytes_out)
        yield counter("dropped_viewers", "Viewers dropped for staying blocked.",
                      stats.closed_slow)
        yield counter("tick_errors", "Room ticks that raised (logged with a traceback).",
                      stats.tick_errors)
        errors = CounterMetricFamily(PREFIX + "errors", "ERROR messages sent, by code.",
                                     labels=["code"])
        for code, n in sorted(stats.errors.items()):
            errors.add_metric([code_name(code)], n)
        yield errors
        closes = CounterMetricFamily(PREFIX + "closes", "Connections closed, by close code and "
                                     "reason (reason 'peer': the client closed or was lost).",
                                     labels=["code", "reason"])
        for (code, reason), n in sorted(stats.closes.items()):
            closes.add_metric([str(code), reason], n)
        yield closes


class HubMetrics:
    """A hub's registry: the collector above, the tick histogram and the cluster's counters."""

    def __init__(self, hub: MetricsSource, draining: Callable[[], bool],
                 healthy: Callable[[], bool]) -> None:
        self.registry = CollectorRegistry(auto_describe=False)
        self.registry.register(HubCollector(hub, draining, healthy))
        self.tick_seconds = Histogram(PREFIX + "tick_duration_seconds",
                                      "Time to run one tick of every room, seconds.",
                                      buckets=TICK_BUCKETS_S, registry=self.registry)
        # For a hub in a cluster (a Redis backplane): incremented by the cluster code.
        self.redis_messages_in = Counter(PREFIX + "redis_messages_in",
                                         "Messages received from Redis.", registry=self.registry)
        self.redis_messages_out = Counter(PREFIX + "redis_messages_out",
                                          "Messages published to Redis.", registry=self.registry)
        self.redis_reconnects = Counter(PREFIX + "redis_reconnects",
                                        "Reconnections to Redis.", registry=self.registry)

    def render(self) -> bytes:
        """The Prometheus text exposition of everything in the registry."""
        return generate_latest(self.registry)
