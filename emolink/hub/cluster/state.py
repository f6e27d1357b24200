"""What one hub's backplane holds, shared by its parts (``backplane``, ``subs``, ``faults``)."""

from __future__ import annotations

import asyncio
from collections.abc import Coroutine
from dataclasses import dataclass, field
from typing import Any

from redis.asyncio.client import PubSub

from ...protocol import Frame
from ..room import Room
from . import keys as K
from .connect import Client, Command, Shards
from .host import ClusterHost


@dataclass
class Link:
    """A room this hub shows to viewers: subscribed, and loaded from Redis once."""

    room: Room
    ready: asyncio.Event = field(default_factory=asyncio.Event)
    buffer: list[bytes] | None = field(default_factory=list)   # messages while loading


@dataclass
class BackplaneStats:
    """Counters since start: commands and bytes sent to Redis, messages published, the
    writer's rounds (one for every batch queued when it looks)."""

    commands: int = 0
    bytes_out: int = 0
    published: int = 0
    outages: int = 0
    rounds: int = 0


@dataclass
class Batch:
    """One tick's commands for the writer. ``own`` and ``disown``: rooms to add to and take out
    of this hub's own set, decided when the writer sends them (adds first, removals last), so
    an admission and a removal of the same room cannot pass each other."""

    commands: list[Command] = field(default_factory=list)
    own: set[str] = field(default_factory=set)
    disown: set[str] = field(default_factory=set)
    done: asyncio.Future[None] | None = None

    def __bool__(self) -> bool:
        return bool(self.commands or self.own or self.disown or self.done)


class BackplaneState:
    """The attributes every part of the backplane reads, and the helpers they share."""

    host: ClusterHost
    id: str
    _idb: bytes
    redis: Client
    shards: Shards
    down: dict[str, float]            # node -> when it was lost (time.monotonic)
    sharded: bool
    links: dict[str, Link]
    stats: BackplaneStats
    pubsub: PubSub | None
    batch: Batch
    queue: asyncio.Queue[Batch]
    owned: set[str]                   # rooms in this hub's own set, as far as it knows
    viewers_sent: dict[str, int]
    run_ids: dict[str, str]
    gate: asyncio.Semaphore           # bounds this hub's concurrent commands
    _subscribing: asyncio.Lock        # one subscription request at a time
    _tasks: set[asyncio.Task[Any]]
    _reader: asyncio.Task[None] | None
    _recovering: set[str]

    @property
    def up(self) -> bool:
        """Every node of the cluster is reachable."""
        return not self.down

    def node_of_room(self, room: str) -> str:
        return self.shards.node_of(room_slot_key(room))

    def room_up(self, room: str) -> bool:
        return self.node_of_room(room) not in self.down

    @property
    def hub_node(self) -> str:
        """The node holding this hub's own keys (heartbeat, own set)."""
        return self.shards.node_of(K.own_key(self.id))

    # Each part calls these of the others (the backplane, its subscriptions, its faults).

    def spawn(self, coro: Coroutine[Any, Any, Any]) -> asyncio.Task[Any]:
        raise NotImplementedError

    def mark_down(self, node: str, exc: BaseException) -> None:
        raise NotImplementedError

    def publish(self, room: str, data: bytes) -> Command:
        raise NotImplementedError

    def frame_commands(self, room: Room, frame: Frame) -> list[Command]:
        raise NotImplementedError

    def points_commands(self, room: Room, frame: Frame) -> list[Command]:
        raise NotImplementedError

    def leave_commands(self, room: str, pids: list[int], publish: bool = True) -> list[Command]:
        raise NotImplementedError

    def viewer_commands(self, room: str, count: int) -> list[Command]:
        raise NotImplementedError

    async def send(self, cmds: list[Command]) -> dict[str, list[Any] | BaseException]:
        raise NotImplementedError

    async def load(self, link: Link, full: bool = False) -> None:
        raise NotImplementedError

    async def close_pubsub(self) -> None:
        raise NotImplementedError

    def on_moved(self, data: bytes) -> None:
        raise NotImplementedError

    async def check_owner(self, room: str, pid: int) -> None:
        raise NotImplementedError

    def let_go(self, room: str, pid: int, name: str, hub: str) -> None:
        raise NotImplementedError

    async def subscribe_moved(self) -> None:
        raise NotImplementedError


def room_slot_key(room: str) -> str:
    """Any key of ``room``: they all share one slot."""
    return K.names_key(room)
