"""Handshake floods: limits per address, a fair handshake cap, and a budget for connections
without a token. The pure bookkeeping fed events, then floods over real sockets from many
loopback addresses while honest clients join."""

from __future__ import annotations

import asyncio

from benchmarks.hostile import UPGRADE
from benchmarks.soak_attacks import half_requests, honest
from emolink.hub.admission import Admission
from emolink.hub.auth import mint_token
from emolink.sender import Sender

from .helpers import run, running_hub

SECRET = "a-test-secret-that-is-long-enough-0123456789"


def test_limits_per_address_and_the_new_connection_rate() -> None:
    a = Admission(per_address=3, unjoined_per_address=2, new_per_s=1.0, new_burst=10.0)
    assert [a.admit(i, "10.0.0.1", 0.0).ok for i in range(3)] == [True, True, False]
    a.joined(0)
    assert a.admit(3, "10.0.0.1", 0.0).ok                 # one joined: room for another
    assert not a.admit(4, "10.0.0.1", 0.0).ok             # 3 open now
    assert a.admit(5, "10.0.0.2", 0.0).ok                 # another address is its own
    for c in (0, 1, 3):
        a.closed(c)
    assert not a.open.get("10.0.0.1") and not a.unjoined.get("10.0.0.1")
    b = Admission(new_per_s=2.0, new_burst=2.0)
    verdicts = [b.admit(i, "x", 0.0) for i in range(3)]
    assert [v.ok for v in verdicts] == [True, True, False] and verdicts[2].flood
    assert b.admit(9, "x", 0.6).ok                        # the rate refills


def test_at_the_cap_the_address_holding_most_handshakes_gives_one_up() -> None:
    a = Admission(max_handshakes=4)
    for i in range(4):
        assert a.admit(i, "attacker", 0.0).ok
    v = a.admit(10, "honest", 0.0)
    assert v.ok and v.evict == [0]                        # the attacker's oldest
    assert not a.admit(11, "attacker", 0.0).ok            # it cannot grow at the cap
    v = a.admit(12, "another", 0.0)
    assert v.ok and v.evict == [1]
    assert sorted(a.handshaking) == [2, 3, 10, 12]


def test_a_trusted_proxys_clients_are_counted_by_their_header_address() -> None:
    a = Admission(per_address=2, unjoined_per_address=2)
    for i in range(5):
        assert a.admit(i, "proxy", 0.0, proxy=True).ok      # the proxy itself is not limited
    assert [a.rekey(i, "client") for i in range(3)] == ["", "",
                                                       "too many connections from this address"]
    assert a.rekey(3, "other") == ""


def test_the_budget_for_connections_without_a_token() -> None:
    a = Admission(max_unauthenticated=2)
    for c in (1, 2):
        a.admit(c, f"h{c}", 0.0)
        assert a.mark_unauthenticated(c) == []
    a.joined(1)                                           # its HELLO had a valid token
    assert a.mark_unauthenticated(3) == []
    assert a.mark_unauthenticated(4) == [2]               # over the budget: the oldest goes


def test_honest_clients_join_during_a_handshake_flood_from_one_and_from_fifty_addresses() -> None:
    async def main() -> None:
        async with running_hub(max_handshakes=256) as hub:
            for sources, each in ((["127.0.0.2"], 450), ([f"127.0.3.{k}" for k in range(1, 51)],
                                                         12)):
                held = await half_requests(hub.port, sources, each)
                got = await honest(hub.url, 20)
                assert got >= 19, (sources[0], got)
                assert len(hub.admission.handshaking) <= 256
                for s in held:
                    s.close()
                await asyncio.sleep(0.2)
    run(main(), 90)


def test_connections_without_a_token_cannot_take_the_seats_of_those_with_one() -> None:
    tok = mint_token(SECRET, "c", "Aiko", "sender")

    async def main() -> None:
        async with running_hub(secret=SECRET, max_connections=60) as hub:
            squatters = []
            for _ in range(60):                   # websockets with no token and no HELLO
                r, w = await asyncio.open_connection("127.0.0.1", hub.port)
                w.write(UPGRADE)
                squatters.append((r, w))
            await asyncio.sleep(0.3)
            assert hub.open_sessions <= 15 + 1    # a quarter of the seats at most
            for _ in range(10):
                async with Sender(hub.url, "c", "x", token=tok) as s:
                    await s.wait_connected(3.0)
                    assert s.participant_id
            for _, w in squatters:
                w.close()
    run(main(), 60)
