"""The Redis client of one hub: one ``redis-server`` or a Redis Cluster, and its fault domains.

``--redis redis://HOST:PORT/DB`` (or ``rediss://``) is one server, through redis-py's ``Redis``
on a bounded pool. ``--redis redis+cluster://HOST:PORT[,HOST:PORT...]`` (or
``rediss+cluster://``; user, password and query options as in a ``redis://`` URL) is a Redis
Cluster through ``redis.asyncio.cluster.RedisCluster``, every listed node a seed: redis-py
discovers the rest, follows MOVED and ASK, and routes each command by its key's slot.

A *node* is the unit of failure: one name for the single server, the primary's ``host:port`` in
a cluster. ``Shards.run`` sends a batch as one pipeline per node, so a node that is down fails
only its own commands.
"""

from __future__ import annotations

import asyncio
from collections.abc import Sequence
from typing import Any
from urllib.parse import urlsplit, urlunsplit

import redis.asyncio as aioredis
from redis.asyncio.cluster import ClusterNode, RedisCluster
from redis.asyncio.retry import Retry
from redis.backoff import NoBackoff
from redis.exceptions import (
    ClusterDownError,
    MasterDownError,
    RedisClusterException,
    RedisError,
)
from redis.exceptions import ConnectionError as RedisConnectionError
from redis.exceptions import TimeoutError as RedisTimeoutError

from ..options import ConfigError
from . import keys as K

CLUSTER_SCHEMES = {"redis+cluster": "redis", "rediss+cluster": "rediss"}
SINGLE = "redis"                 # the node name of a single server
UNKNOWN = "unknown"              # a slot no node serves (a cluster reconfiguring)
# What counts as "this node is not there": lost connections, timeouts, a cluster that says it
# is down or has no node for a slot. Other errors (a refused command) are bugs, logged as such.
OUTAGE_ERRORS: tuple[type[Exception], ...] = (
    RedisConnectionError, RedisTimeoutError, OSError, ClusterDownError, MasterDownError,
    RedisClusterException)
# Leaving the cluster at shutdown gives up on any of these (and says so).
LEAVE_ERRORS: tuple[type[Exception], ...] = (*OUTAGE_ERRORS, RedisError, TimeoutError)

Command = tuple[Any, ...]
Client = aioredis.Redis | RedisCluster


def cluster_seeds(url: str) -> tuple[str, list[tuple[str, int]]] | None:
    """For a ``redis+cluster://`` URL: (a redis-py URL of the first seed, the other seeds);
    None for any other URL. ConfigError for a cluster URL without a usable host list."""
    parts = urlsplit(url)
    scheme = CLUSTER_SCHEMES.get(parts.scheme)
    if scheme is None:
        return None
    userinfo, _, hosts = parts.netloc.rpartition("@")
    seeds: list[tuple[str, int]] = []
    for item in hosts.split(","):
        host, _, port = item.strip().rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ConfigError(f"redis: {item!r} in {parts.scheme}:// is not HOST:PORT")
        seeds.append((host.strip("[]"), int(port)))
    if parts.path not in ("", "/", "/0"):
        raise ConfigError("redis: a Redis Cluster has only database 0")
    netloc = f"{userinfo}@" if userinfo else ""
    first_host, first_port = seeds[0]
    shown = f"[{first_host}]" if ":" in first_host else first_host
    first = urlunsplit((scheme, f"{netloc}{shown}:{first_port}", "", parts.query, ""))
    return first, seeds[1:]


def open_client(url: str) -> tuple[Client, bool]:
    """The client for ``url`` and whether it is a cluster. Our own backoff (not redis-py's
    retries) decides when to try again, so a lost node fails fast."""
    common: dict[str, Any] = {"socket_timeout": K.REDIS_TIMEOUT_S,
                              "socket_connect_timeout": K.REDIS_TIMEOUT_S,
                              "retry": Retry(NoBackoff(), 0)}
    seeds = cluster_seeds(url)
    if seeds is not None:
        first, others = seeds
        client = RedisCluster.from_url(
            first, startup_nodes=[ClusterNode(h, p) for h, p in others],
            require_full_coverage=False, max_connections=K.REDIS_POOL_CONNECTIONS, **common)
        return client, True
    if not url.startswith(("redis://", "rediss://", "unix://")):
        raise ConfigError(f"redis: expected redis://, rediss://, unix:// or "
                          f"redis+cluster:// URL, got {url!r}")
    # A bounded pool: a class joining at once waits for a connection instead of opening one per
    # HELLO.
    pool = aioredis.BlockingConnectionPool.from_url(
        url, max_connections=K.REDIS_POOL_CONNECTIONS, timeout=K.REDIS_TIMEOUT_S, **common)
    return aioredis.Redis(connection_pool=pool), False


async def server_counters(client: Client) -> tuple[int, int]:
    """(commands processed, bytes in) from ``INFO stats``, summed over every primary."""
    if isinstance(client, RedisCluster):
        await client.initialize()
        infos = list((await client.info("stats", target_nodes=RedisCluster.PRIMARIES)).values())
    else:
        infos = [await client.info("stats")]
    return (sum(int(i["total_commands_processed"]) for i in infos),
            sum(int(i["total_net_input_bytes"]) for i in infos))


class Shards:
    """Which node serves a key, and batches sent as one pipeline per node."""

    def __init__(self, client: Client, cluster: bool) -> None:
        self.client = client
        self.cluster = cluster

    def node_of(self, key: str) -> str:
        if not isinstance(self.client, RedisCluster):
            return SINGLE
        try:
            node = self.client.get_node_from_key(key)
        except (RedisClusterException, IndexError, KeyError):
            return UNKNOWN
        return node.name if node is not None else UNKNOWN

    def nodes(self) -> list[str]:
        """Every primary (the one server's name, for a single server)."""
        if not isinstance(self.client, RedisCluster):
            return [SINGLE]
        return [n.name for n in self.client.get_primaries()]

    async def server_info(self, node: str) -> dict[str, Any]:
        """``INFO server`` of one node (its ``run_id`` changes when it restarts)."""
        if isinstance(self.client, RedisCluster):
            target = self.client.get_node(node_name=node)
            if target is None:
                raise RedisClusterException(f"node {node} is not in the cluster")
            info = await self.client.info("server", target_nodes=target)
        else:
            info = await self.client.info("server")
        return dict(info)

    async def run(self, batch: Sequence[Command]) -> dict[str, list[Any] | BaseException]:
        """Send ``batch`` as one pipeline per node, concurrently; per node, its replies in
        order or the error that stopped it (OUTAGE_ERRORS or a refused command)."""
        by_node: dict[str, list[Command]] = {}
        for cmd in batch:
            by_node.setdefault(self.node_of(K.key_of(cmd)), []).append(cmd)
        names = list(by_node)
        results = await asyncio.gather(*(self._pipe(by_node[n]) for n in names),
                                       return_exceptions=True)
        out: dict[str, list[Any] | BaseException] = {}
        for name, res in zip(names, results, strict=True):
            if isinstance(res, BaseException) and not isinstance(res, Exception):
                raise res                   # cancellation and the like are not outages
            out[name] = res
        return out

    async def _pipe(self, cmds: list[Command]) -> list[Any]:
        pipe = self.client.pipeline(transaction=False)
        for cmd in cmds:
            pipe.execute_command(*cmd)
        return list(await pipe.execute())
