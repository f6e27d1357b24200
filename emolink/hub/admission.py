"""Who may hold a connection before it has joined: limits per address, a fair cap on handshakes,
and a small budget for connections without a token on a private hub. Pure: time is passed in.

A connection is *unjoined* from its first byte until its HELLO is accepted (the HTTP handshake,
then the wait for HELLO). Unjoined connections cost the hub a socket and a little memory each
and are what a flood is made of, so:

* per address: at most ``per_address`` connections, ``unjoined_per_address`` of them unjoined,
  and new connections at ``new_per_s`` a second (bursts of ``new_burst``);
* at most ``max_handshakes`` connections in their HTTP handshake hub-wide; at the cap the
  newcomer takes the place of the oldest handshake of the address that holds the most, so one
  address (or fifty) filling the cap cannot keep out an honest client with one connection;
* on a private hub at most ``max_unauthenticated`` websockets that have shown no valid token
  yet; at that budget a newcomer takes the place of the oldest of them, so connections without a
  token cannot take the seats of those with one (an honest client's HELLO comes at once).

An address is what the limits count by: an IPv4 address, or an IPv6 address's first
``ipv6_prefix`` bits (a /64 by default: one host is handed a whole /64, so counting each IPv6
address alone would give it an unlimited supply). A seat held for its resume secret counts as
one of its address's connections until it is resumed or expires (``hold``), so lost seats cannot
pile up past the budget.

Defaults suit a class joining at once from behind one school's NAT address.
"""

from __future__ import annotations

import ipaddress
from collections import Counter
from dataclasses import dataclass, field

from .limits import TokenBucket

PER_ADDRESS = 1000
UNJOINED_PER_ADDRESS = 512
NEW_PER_S = 100.0
NEW_BURST = 1000.0
MAX_HANDSHAKES = 512
MAX_BUCKETS = 100_000           # addresses whose new-connection rate is remembered
ROOMS_PER_ADDRESS = 50          # rooms an address may be in and still open another
IPV6_PREFIX = 64                # IPv6 addresses count by their /64


def address_key(address: str, ipv6_prefix: int = IPV6_PREFIX) -> str:
    """What the per-address limits count by: the address itself (IPv4, or a name that is no
    address), or for IPv6 its network of ``ipv6_prefix`` bits ("2001:db8:1:2::/64"). An
    IPv4-mapped IPv6 address counts as its IPv4 address."""
    try:
        ip = ipaddress.ip_address(address.split("%", 1)[0])
    except ValueError:
        return address
    if isinstance(ip, ipaddress.IPv6Address):
        if ip.ipv4_mapped is not None:
            return str(ip.ipv4_mapped)
        if ipv6_prefix < 128:
            return str(ipaddress.IPv6Network((ip, ipv6_prefix), strict=False))
    return str(ip)


@dataclass
class Verdict:
    """``admit``: whether the newcomer may go on (``why`` if not), and handshakes to cut."""

    ok: bool
    why: str = ""
    evict: list[int] = field(default_factory=list)
    flood: bool = False          # over the new-connection rate: cut, not answered


class Admission:
    """Counts per address and the handshake queue; the shell asks before it serves."""

    def __init__(self, per_address: int = PER_ADDRESS,
                 unjoined_per_address: int = UNJOINED_PER_ADDRESS,
                 new_per_s: float = NEW_PER_S, new_burst: float = NEW_BURST,
                 max_handshakes: int = MAX_HANDSHAKES, max_unauthenticated: int = 0,
                 ipv6_prefix: int = IPV6_PREFIX) -> None:
        self.per_address, self.unjoined_per_address = per_address, unjoined_per_address
        self.ipv6_prefix = ipv6_prefix
        self.new_per_s, self.new_burst = new_per_s, new_burst
        self.max_handshakes, self.max_unauthenticated = max_handshakes, max_unauthenticated
        self.address_of: dict[int, str] = {}
        self.open: Counter[str] = Counter()
        self.unjoined: Counter[str] = Counter()
        self.handshaking: dict[int, str] = {}          # insertion order: oldest first
        self.handshakes_of: Counter[str] = Counter()
        self.unauthenticated: dict[int, None] = {}      # insertion order: oldest first
        self.held: Counter[str] = Counter()             # seats held for a resume, by address
        self._joined: set[int] = set()
        self._rates: dict[str, TokenBucket] = {}

    def admit(self, conn: int, address: str, now: float, proxy: bool = False) -> Verdict:
        """A new TCP connection from ``address``; ``proxy``: a trusted proxy's, whose clients
        are told apart by their request (``rekey``), so only the handshake cap applies now."""
        address = address_key(address, self.ipv6_prefix)
        if proxy:
            return self._enter(conn, address, Verdict(True), address)
        bucket = self._rates.get(address)
        if bucket is None:
            if len(self._rates) >= MAX_BUCKETS:
                self._rates.clear()
            bucket = self._rates[address] = TokenBucket(self.new_per_s, self.new_burst, limit=0)
        if not bucket.take(now):          # a flood: cut without a word (O(1))
            return Verdict(False, "too many new connections from this address", flood=True)
        if self.open[address] >= self.per_address:
            return Verdict(False, "too many connections from this address")
        if self.unjoined[address] >= self.unjoined_per_address:
            return Verdict(False, "too many connections from this address have not joined")
        return self._enter(conn, address, Verdict(True), address)

    def _enter(self, conn: int, address: str, verdict: Verdict, queue_as: str) -> Verdict:
        if len(self.handshaking) >= self.max_handshakes:
            victim = self._victim(queue_as)
            if victim is None:
                return Verdict(False, "too many handshakes under way")
            verdict.evict.append(victim)
            self.handshake_done(victim)
        self.address_of[conn] = address
        self.open[address] += 1
        self.unjoined[address] += 1
        self.handshaking[conn] = address
        self.handshakes_of[address] += 1
        return verdict

    def _victim(self, newcomer: str) -> int | None:
        """The oldest handshake of the address holding the most, if it holds more than the
        newcomer's address would after joining the queue."""
        top, n = self.handshakes_of.most_common(1)[0]
        if n <= self.handshakes_of[newcomer]:
            return None
        return next(c for c, a in self.handshaking.items() if a == top)

    def rekey(self, conn: int, address: str) -> str:
        """A trusted proxy's connection is from client ``address`` (its header says): counted
        as that address's from now on; why it is refused, or "" if it may go on."""
        address = address_key(address, self.ipv6_prefix)
        old = self.address_of.get(conn)
        if old is None or old == address:
            return ""
        self.address_of[conn] = address
        self._drop(self.open, old)
        self.open[address] += 1
        if conn not in self._joined:
            self._drop(self.unjoined, old)
            self.unjoined[address] += 1
        if self.open[address] > self.per_address:
            return "too many connections from this address"
        if self.unjoined[address] > self.unjoined_per_address:
            return "too many connections from this address have not joined"
        return ""

    def handshake_done(self, conn: int) -> None:
        address = self.handshaking.pop(conn, None)
        if address is not None:
            self.handshakes_of[address] -= 1
            if not self.handshakes_of[address]:
                del self.handshakes_of[address]

    def mark_unauthenticated(self, conn: int) -> list[int]:
        """A websocket with no valid token yet; the oldest such to cut, if over the budget."""
        evict = []
        while 0 < self.max_unauthenticated <= len(self.unauthenticated):
            oldest = next(iter(self.unauthenticated))
            del self.unauthenticated[oldest]
            evict.append(oldest)
        self.unauthenticated[conn] = None
        return evict

    def joined(self, conn: int) -> None:
        """Its HELLO was accepted (with a valid token, on a private hub)."""
        self.unauthenticated.pop(conn, None)
        address = self.address_of.get(conn)
        if address is not None and conn not in self._joined:
            self._joined.add(conn)
            self._drop(self.unjoined, address)

    def closed(self, conn: int) -> None:
        self.handshake_done(conn)
        self.unauthenticated.pop(conn, None)
        address = self.address_of.pop(conn, None)
        if address is None:
            return
        self._drop(self.open, address)
        if conn in self._joined:
            self._joined.discard(conn)
        else:
            self._drop(self.unjoined, address)

    # -- what the directory asks (directory.Addresses) --------------------------------------------

    def address(self, conn: int) -> str | None:
        """The address (``address_key``) connection ``conn`` counts against."""
        return self.address_of.get(conn)

    def hold(self, address: str) -> None:
        """A seat of ``address`` is held for its resume secret: one more of its connections."""
        self.open[address] += 1
        self.held[address] += 1

    def unhold(self, address: str) -> None:
        """A held seat of ``address`` was resumed or expired."""
        if self.held.get(address, 0) > 0:      # (none held: nothing to give back)
            self._drop(self.held, address)
            self._drop(self.open, address)

    @staticmethod
    def _drop(counts: Counter[str], address: str) -> None:
        counts[address] -= 1
        if counts[address] <= 0:
            del counts[address]
