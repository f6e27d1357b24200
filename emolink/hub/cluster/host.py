"""What the backplane needs of the hub it serves, and nothing more: ``ClusterHost``.

``Hub`` satisfies it structurally; the backplane is typed against this, never against ``Hub``,
so the cluster package does not import the hub's shell (no import cycle) and a change to the
hub's connection core only has to keep these few names.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol

from ..config import HubConfig
from ..directory import Resumable, SeatEffect
from ..events import Event
from ..room import Room


class Incrementable(Protocol):
    """A counter (prometheus-client's ``Counter``)."""

    def inc(self, amount: float = 1) -> None: ...


class ClusterMetrics(Protocol):
    """The hub's cluster counters, read by /metrics."""

    @property
    def redis_messages_in(self) -> Incrementable: ...
    @property
    def redis_messages_out(self) -> Incrementable: ...
    @property
    def redis_reconnects(self) -> Incrementable: ...


class ClusterHost(Protocol):
    """The hub as the backplane sees it.

    ``rooms``: the live rooms by name (read only; the hub adds and removes them);
    ``config``: ``max_participants``, ``heartbeat_ttl`` and ``reap_interval`` are read;
    ``metrics``: the counters above; ``health_problem``: set while part of the cluster is lost
    (/healthz answers 503 with it), None when all is well; ``resume_seats``: what each resume
    secret given here gets back, by the secret's hash (read only: a Redis node that lost them
    is given them again); ``seat_effects``: what Redis must learn of resume seats since the
    last call (taken once a tick); ``notify``: hand an event to a connection (a seat resumed on
    another hub closes its lingering one here).
    """

    @property
    def rooms(self) -> dict[str, Room]: ...
    @property
    def config(self) -> HubConfig: ...
    @property
    def metrics(self) -> ClusterMetrics: ...
    health_problem: str | None
    @property
    def resume_seats(self) -> Mapping[bytes, Resumable]: ...

    def seat_effects(self) -> list[SeatEffect]: ...
    def notify(self, conn: int, event: Event) -> None: ...
