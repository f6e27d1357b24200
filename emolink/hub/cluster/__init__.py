"""A cluster of hubs sharing rooms through Redis (or Valkey): the backplane.

``keys`` names what lives in Redis and holds the timings; ``backplane.Backplane`` is all the
Redis I/O of one hub; ``workers`` runs N hub processes behind one port. The pure ``Room`` never
sees Redis: the backplane feeds it remote joins, points, stale marks and leaves, and takes each
tick's local changes from it.
"""

from .keys import DEAD_HUB_GONE_S, HEARTBEAT_INTERVAL_S, HEARTBEAT_TTL_S, REAP_INTERVAL_S

__all__ = ["DEAD_HUB_GONE_S", "HEARTBEAT_INTERVAL_S", "HEARTBEAT_TTL_S", "REAP_INTERVAL_S"]
