"""The clients' connection life against a real hub: backoff, permanent refusals, reasons."""

from __future__ import annotations

import asyncio
import time

import pytest

from emolink.hub import Hub, HubConfig
from emolink.hub.auth import mint_token
from emolink.receiver import Receiver
from emolink.reconnect import ClientState, RefusedError
from emolink.sender import Sender

from .helpers import run, running_hub, until
from .redis_server import free_port

SECRET = "a-test-secret-that-is-long-enough-0123456789"




def test_backoff_starts_over_after_a_welcome() -> None:
    port = free_port()

    async def main() -> None:
        r = Receiver(f"ws://127.0.0.1:{port}", "r")
        r.start()
        await asyncio.sleep(3.0)          # no hub yet: the delays have grown past 1 s
        assert r.reconnects >= 3 and r.state is not ClientState.JOINED
        assert r.reason is not None and "cannot reach" in r.reason
        hub = Hub(HubConfig(host="127.0.0.1", port=port))
        async with hub.running():
            await r.wait_connected(10)
        # The hub went away right after a WELCOME: retries start over at the first delay
        # (<= 0.25 s, then <= 0.5 s), not at the grown one (>= 2 s).
        await until(lambda: not r.connected.is_set(), 5.0, "the hub gone")
        before = r.reconnects
        await asyncio.sleep(1.0)
        assert r.reconnects - before >= 1
        await r.close()
        assert r.state is ClientState.CLOSED
    run(main())


def test_a_bad_token_is_refused_for_good_with_the_hubs_reason() -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub:
            s = Sender(hub.url, "class", "x", token="not-a-token")
            s.start()
            with pytest.raises(RefusedError, match="invalid token"):
                await s.wait_connected(5)
            await asyncio.sleep(0.6)
            assert s.refused and s.reconnects == 0 and "AUTH" in (s.reason or "")
            await s.close()
            # At the handshake (token in the URL): HTTP 401, also final.
            r = Receiver(hub.url + "/?token=junk", "class")
            r.start()
            with pytest.raises(RefusedError, match="401"):
                await r.wait_connected(5)
            assert r.reconnects == 0
            await r.close()
    run(main())


def test_an_expiring_token_closes_its_connection() -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub:
            tok = mint_token(SECRET, "class", "Aiko", "sender", ttl=2)
            async with Sender(hub.url, "class", "x", token=tok) as s:
                await s.wait_connected()
                assert len(hub.rooms["class"].participants) == 1
                t0 = time.monotonic()
                await until(lambda: s.refused, 6.0, "refused when the token expires")
                assert time.monotonic() - t0 < 4.0
                assert "token expired" in (s.reason or "")
                assert "class" not in hub.rooms
    run(main())
