"""What a cluster keeps in Redis, its timings, and the one script that admits a participant.

Per room R (the ``{R}`` hash tag keeps a room's keys on one Redis Cluster slot):

| key | type | holds |
|---|---|---|
| ``emolink:{R}:names`` | hash | id -> msgpack ``[name, hub id]`` (written at admission) |
| ``emolink:{R}:pts`` | hash | id -> quantised point + 1 stale byte (written per tick) |
| ``emolink:{R}:viewers`` | hash | hub id -> viewers of R on that hub |
| ``emolink:{R}:next`` | string | the last participant id handed out |
| ``emolink:{R}:ch`` | channel | one message per hub per tick: hub id (16 bytes) + a FRAME |
| ``emolink:{R}:resume:<sha256 hex>`` | string | a resumable seat: msgpack ``[id, roles, name,
  hub id]``, written when the secret is given (expiring after ``LIVE_SEAT_TTL_S``), again when
  the seat is held (expiring after the grace), deleted on a leave, taken once by ``CLAIM_LUA`` |

Per hub H, in the hub's own slot (the ``{hub:H}`` tag; no room's script touches it):
``emolink:{hub:H}:hb`` (heartbeat, expires after the heartbeat TTL), ``emolink:{hub:H}:own``
(the rooms where H may hold participants or a viewer count, for reaping H if it dies) and the
channel ``emolink:{hub:H}:moved`` (another hub took one of H's seats with its secret: the
taker's hub id + msgpack ``[room, id]``; H subscribes to it whenever it is up). The set
``emolink:hubs`` lists every registered hub. Only the room keys and the room's channel are ever
in one script or one slot's pipeline; in a Redis Cluster the hub keys and each room may live on
different shards, and the backplane treats each shard as its own fault domain.
"""

from __future__ import annotations

from ..config import HEARTBEAT_TTL_S as HEARTBEAT_TTL_S
from ..config import REAP_INTERVAL_S as REAP_INTERVAL_S

HUB_ID_BYTES = 16                # hub ids are 16 hex characters, at the head of every message
# Defaults of the hub's settings ``heartbeat_ttl`` and ``reap_interval`` (HubConfig): each hub
# refreshes its heartbeat key every TTL / HEARTBEAT_PER_TTL seconds, and the key expires TTL
# after the last refresh.
HEARTBEAT_PER_TTL = 3
REAP_LOCK_S = 30.0               # one hub reaps a dead one; the claim lasts this long at most
DEAD_HUB_MARGIN_S = 2.0          # the reap's own commands and a tick or two
HEARTBEAT_INTERVAL_S = HEARTBEAT_TTL_S / HEARTBEAT_PER_TTL
# A hub killed with SIGKILL loses its participants room-wide within this bound: the heartbeat
# expires (<= TTL), the next reap notices (<= reap interval), then its commands and a tick.
DEAD_HUB_GONE_S = HEARTBEAT_TTL_S + REAP_INTERVAL_S + DEAD_HUB_MARGIN_S


def dead_hub_gone(heartbeat_ttl: float, reap_interval: float) -> float:
    """The documented bound for a dead hub's participants to leave, for these settings."""
    return heartbeat_ttl + reap_interval + DEAD_HUB_MARGIN_S


COUNTS_POLL_S = 1.0              # room-wide watcher and participant counts are polled this often
RECONNECT_MIN_S = 0.2            # backoff after losing Redis: first wait ...
RECONNECT_MAX_S = 2.0            # ... doubling up to this, with +-50% jitter: a node back
                                 # is written to within 3 s, its rooms whole again within 5 s
REDIS_POOL_CONNECTIONS = 16      # connections one hub opens to Redis (per node in a cluster),
                                 # pub/sub's included
CONCURRENT_COMMANDS = 8          # admissions and room loads in flight at once (the writer,
                                 # pub/sub and the polls take the rest of the pool)
REDIS_TIMEOUT_S = 2.0            # a Redis command or connect taking longer counts as an outage
MAX_QUEUED_BATCHES = 40          # tick batches waiting for Redis (2 s at 20 Hz); beyond: resync
LOAD_TIMEOUT_S = 5.0             # loading a room's state for a first viewer
LIVE_SEAT_TTL_S = 24 * 3600     # a live seat's resume key outlives any connection (a safety net:
                                 # a leave deletes it, a hold rewrites it with the grace)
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


def room_of_key(key: str) -> str | None:
    """The room of a room key or channel (``emolink:{R}:...``); None for any other key."""
    if not key.startswith("emolink:{") or key.startswith("emolink:{hub:"):
        return None
    return key[len("emolink:{"):key.rfind("}:")]


def resume_key(room: str, digest: bytes) -> str:
    """A held seat of ``room``, named by its resume secret's SHA-256 (never the secret)."""
    return f"emolink:{{{room}}}:resume:{digest.hex()}"


def moved_channel(hub: str) -> str:
    """Where other hubs tell ``hub`` that a seat of its was resumed on them."""
    return f"emolink:{{hub:{hub}}}:moved"


def heartbeat_key(hub: str) -> str:
    return f"emolink:{{hub:{hub}}}:hb"


def own_key(hub: str) -> str:
    return f"emolink:{{hub:{hub}}}:own"


def room_keys(room: str) -> tuple[str, str, str, str]:
    """The KEYS of ``DROP_HUB_LUA`` and ``FORGET_EMPTY_LUA``: names, pts, viewers, next."""
    return names_key(room), points_key(room), viewers_key(room), next_key(room)


def key_of(cmd: tuple[object, ...]) -> str:
    """The key (or shard channel) that decides which node a command of ours goes to."""
    key = cmd[3] if cmd[0] == "EVAL" else cmd[1]
    return key.decode() if isinstance(key, bytes) else str(key)


# KEYS: names, next (one room's slot);  ARGV: max participants, packed [name, hub].
# Returns the new id, 0 when the room is full room-wide, -1 when every id is taken. The hub has
# put the room in its own set (its slot, another script-free command) before this runs.
ADMIT_LUA = """
if redis.call('HLEN', KEYS[1]) >= tonumber(ARGV[1]) then return 0 end
for _ = 1, 65535 do
  local id = redis.call('INCR', KEYS[2])
  if id > 65535 then redis.call('SET', KEYS[2], 1); id = 1 end
  if redis.call('HSETNX', KEYS[1], id, ARGV[2]) == 1 then return id end
end
return -1
"""

# KEYS: resume key, names (one room's slot); ARGV: roles, name, packed [name, hub] of the hub
# taking the seat. A seat (held, or still live on its old connection) for these roles and this
# name is taken once: the key goes, and the participant's names entry moves to the new hub if
# the holder still has it there (a reaped or reused id is not taken). Returns {id, holder hub},
# or 0 (unknown, expired, spent, another role or name, or the seat is gone): the HELLO joins
# afresh. One GET, one DEL, one HGET, one HSET.
CLAIM_LUA = """
local v = redis.call('GET', KEYS[1])
if not v then return 0 end
local e = cmsgpack.unpack(v)
if e[2] ~= tonumber(ARGV[1]) or e[3] ~= ARGV[2] then return 0 end
redis.call('DEL', KEYS[1])
local n = redis.call('HGET', KEYS[2], e[1])
if not n then return 0 end
local seat = cmsgpack.unpack(n)
if seat[1] ~= e[3] or seat[2] ~= e[4] then return 0 end
redis.call('HSET', KEYS[2], e[1], ARGV[3])
return {e[1], e[4]}
"""

# KEYS: names, pts; ARGV: a hub id, then ids. Each id leaves the room's hashes unless another
# hub holds it there now (a seat resumed on another hub is not taken from it).
LEAVE_LUA = """
for i = 2, #ARGV do
  local n = redis.call('HGET', KEYS[1], ARGV[i])
  if not n or cmsgpack.unpack(n)[2] == ARGV[1] then
    redis.call('HDEL', KEYS[1], ARGV[i])
    redis.call('HDEL', KEYS[2], ARGV[i])
  end
end
return 1
"""

# KEYS: pts; ARGV: point records as in a FRAME (id u16 + q), records of stale participants
# (the same), the record size. Each id's field gets its q and a stale byte (0 or 1): the hub
# sends a tick's points as the FRAME already holds them, and Redis splits them.
POINTS_LUA = """
local size = tonumber(ARGV[3])
for part = 1, 2 do
  local blob, flag = ARGV[part], part == 1 and '\\0' or '\\1'
  local args = {}
  for i = 1, #blob - size + 1, size do
    args[#args + 1] = tostring(string.byte(blob, i) * 256 + string.byte(blob, i + 1))
    args[#args + 1] = string.sub(blob, i + 2, i + size - 1) .. flag
    if #args >= 2000 then redis.call('HSET', KEYS[1], unpack(args)); args = {} end
  end
  if #args > 0 then redis.call('HSET', KEYS[1], unpack(args)) end
end
return 1
"""

# KEYS: names, pts, viewers, next (one room's slot); ARGV: a hub id. Everything of that hub out
# of the room (a hub that died, or one leaving a room it forgot during an outage), then the
# room's keys go if nobody is left. Returns how many participants left.
DROP_HUB_LUA = """
local flat = redis.call('HGETALL', KEYS[1])
local gone = {}
for i = 1, #flat, 2 do
  local entry = cmsgpack.unpack(flat[i + 1])
  if entry[2] == ARGV[1] then gone[#gone + 1] = flat[i] end
end
for i = 1, #gone, 1000 do
  local part = {unpack(gone, i, math.min(i + 999, #gone))}
  redis.call('HDEL', KEYS[1], unpack(part))
  redis.call('HDEL', KEYS[2], unpack(part))
end
redis.call('HDEL', KEYS[3], ARGV[1])
if redis.call('HLEN', KEYS[1]) == 0 and redis.call('HLEN', KEYS[3]) == 0 then
  redis.call('DEL', KEYS[2], KEYS[4])
end
return #gone
"""

# KEYS: names, pts, viewers, next. A room nobody is in, on any hub, leaves nothing behind (its
# ids start over, as on one hub that forgets an empty room): a client making rooms in a loop
# must not grow Redis without bound.
FORGET_EMPTY_LUA = """
if redis.call('HLEN', KEYS[1]) == 0 and redis.call('HLEN', KEYS[3]) == 0 then
  redis.call('DEL', KEYS[2], KEYS[4])
end
return 1
"""

# KEYS: next; ARGV: id. Raise the counter to at least id (a hub restoring its state).
RAISE_NEXT_LUA = """
local n = tonumber(redis.call('GET', KEYS[1]) or '0')
if n < tonumber(ARGV[1]) then redis.call('SET', KEYS[1], ARGV[1]) end
return 1
"""
