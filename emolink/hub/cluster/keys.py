"""What a cluster keeps in Redis, its timings, and the one script that admits a participant.

Per room R (the ``{R}`` hash tag keeps a room's keys on one Redis Cluster slot):

| key | type | holds |
|---|---|---|
| ``emolink:{R}:names`` | hash | id -> msgpack ``[name, hub id]`` (written at admission) |
| ``emolink:{R}:pts`` | hash | id -> quantised point + 1 stale byte (written per tick) |
| ``emolink:{R}:viewers`` | hash | hub id -> viewers of R on that hub |
| ``emolink:{R}:next`` | string | the last participant id handed out |
| ``emolink:{R}:ch`` | channel | one message per hub per tick: hub id (16 bytes) + a FRAME |

Per hub H: ``emolink:hub:H`` (heartbeat, expires after ``HEARTBEAT_TTL_S``) and
``emolink:hub:H:own`` (set of ``R NUL id`` it owns; id 0 marks a viewer count), and the set
``emolink:hubs`` of every registered hub.
"""

from __future__ import annotations

HUB_ID_BYTES = 16                # hub ids are 16 hex characters, at the head of every message
HEARTBEAT_INTERVAL_S = 2.0       # each hub refreshes its heartbeat key this often ...
HEARTBEAT_TTL_S = 6.0            # ... and the key expires this long after the last refresh
REAP_INTERVAL_S = 2.0            # every hub looks for hubs whose heartbeat expired this often
REAP_LOCK_S = 30.0               # one hub reaps a dead one; the claim lasts this long
# A hub killed with SIGKILL loses its participants room-wide within this bound: the heartbeat
# expires (<= HEARTBEAT_TTL_S), the next reap notices (<= REAP_INTERVAL_S), then a tick or two.
DEAD_HUB_GONE_S = 10.0
COUNTS_POLL_S = 1.0              # room-wide watcher and participant counts are polled this often
RECONNECT_MIN_S = 0.2            # backoff after losing Redis: first wait ...
RECONNECT_MAX_S = 5.0            # ... doubling up to this, with +-50% jitter
REDIS_POOL_CONNECTIONS = 16      # connections one hub opens to Redis (plus one for pub/sub)
REDIS_TIMEOUT_S = 2.0            # a Redis command or connect taking longer counts as an outage
MAX_QUEUED_BATCHES = 40          # tick batches waiting for Redis (2 s at 20 Hz); beyond: resync
LOAD_TIMEOUT_S = 5.0             # loading a room's state for a first viewer
SHARDED_PUBSUB_VERSION = 7       # SPUBLISH / SSUBSCRIBE from Redis 7 on

HUBS = "emolink:hubs"


def text(value: bytes | str) -> str:
    return value.decode() if isinstance(value, bytes) else value


def names_key(room: str) -> str:
    return f"emolink:{{{room}}}:names"


def points_key(room: str) -> str:
    return f"emolink:{{{room}}}:pts"


def viewers_key(room: str) -> str:
    return f"emolink:{{{room}}}:viewers"


def next_key(room: str) -> str:
    return f"emolink:{{{room}}}:next"


def channel(room: str) -> str:
    return f"emolink:{{{room}}}:ch"


def room_of_channel(name: bytes | str) -> str:
    text = name.decode() if isinstance(name, bytes) else name
    return text[len("emolink:{"):-len("}:ch")]


def heartbeat_key(hub: str) -> str:
    return f"emolink:hub:{hub}"


def own_key(hub: str) -> str:
    return f"emolink:hub:{hub}:own"


def own_member(room: str, pid: int) -> str:
    return f"{room}\0{pid}"


def parse_own_member(member: bytes | str) -> tuple[str, int]:
    text = member.decode() if isinstance(member, bytes) else member
    room, _, pid = text.rpartition("\0")
    return room, int(pid)


# KEYS: names, next, own;  ARGV: max participants, packed [name, hub], room.
# Returns the new id, 0 when the room is full room-wide, -1 when every id is taken.
ADMIT_LUA = """
if redis.call('HLEN', KEYS[1]) >= tonumber(ARGV[1]) then return 0 end
for _ = 1, 65535 do
  local id = redis.call('INCR', KEYS[2])
  if id > 65535 then redis.call('SET', KEYS[2], 1); id = 1 end
  if redis.call('HSETNX', KEYS[1], id, ARGV[2]) == 1 then
    redis.call('SADD', KEYS[3], ARGV[3] .. '\\0' .. id)
    return id
  end
end
return -1
"""

# KEYS: names, viewers, next, pts. A room nobody is in, on any hub, leaves nothing behind (its
# ids start over, as on one hub that forgets an empty room): a client making rooms in a loop
# must not grow Redis without bound.
FORGET_EMPTY_LUA = """
if redis.call('HLEN', KEYS[1]) == 0 and redis.call('HLEN', KEYS[2]) == 0 then
  redis.call('DEL', KEYS[3], KEYS[4])
end
return 1
"""

# KEYS: next; ARGV: id. Raise the counter to at least id (a hub restoring its state).
RAISE_NEXT_LUA = """
local n = tonumber(redis.call('GET', KEYS[1]) or '0')
if n < tonumber(ARGV[1]) then redis.call('SET', KEYS[1], ARGV[1]) end
return 1
"""
