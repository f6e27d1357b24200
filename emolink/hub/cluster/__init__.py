"""A cluster of hubs sharing rooms through Redis, Valkey or a Redis Cluster: the backplane.

``keys`` names what lives in Redis and holds the timings' defaults; ``connect`` makes the client
(one server or a cluster) and splits batches by node; ``backplane.Backplane`` is all the Redis
I/O of one hub, with its subscriptions (``subs``) and faults (``faults``); ``host.ClusterHost``
is what it needs of the hub; ``workers`` runs N hub processes behind one port. The pure
``Room`` never sees Redis: the backplane feeds it remote joins, points, stale marks and leaves,
and takes each tick's local changes from it.
"""

from .keys import (
    DEAD_HUB_GONE_S,
    HEARTBEAT_INTERVAL_S,
    HEARTBEAT_TTL_S,
    REAP_INTERVAL_S,
    dead_hub_gone,
)

__all__ = ["DEAD_HUB_GONE_S", "HEARTBEAT_INTERVAL_S", "HEARTBEAT_TTL_S", "REAP_INTERVAL_S",
           "dead_hub_gone"]
