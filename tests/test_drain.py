"""A drain of 200 receivers: closed with 1012 over the window, they reach a second hub in it."""

from __future__ import annotations

import asyncio
import time

from emolink.hub.ops import DRAIN_CLOSE_SHARE
from emolink.receiver import Receiver
from emolink.reconnect import RESTART_JITTER_S
from emolink.sender import Sender

from .helpers import running_hub, until
from .ophelpers import percentile

RECEIVERS = 200
WINDOW_S = 5.0
POLL_S = 0.02


def test_drain_moves_200_receivers_to_a_second_hub_spread_over_the_window() -> None:
    async def main() -> None:
        async with running_hub() as old, running_hub() as new:
            urls = [old.url, new.url]              # no balancer: the clients' list of hubs
            receivers = [Receiver(urls, "class", name=f"v{i}") for i in range(RECEIVERS)]
            sender = Sender(urls, "class", "Aiko")
            for c in [*receivers, sender]:
                c.start()
            try:
                await until(lambda: all(r.connected.is_set() for r in receivers)
                            and sender.connected.is_set(), timeout=30, what="all joined")
                assert len(old.rooms["class"].viewers) == RECEIVERS
                sender.set_point(0.5, -0.5)
                t0 = time.monotonic()
                drain = asyncio.create_task(old.ops.drain(WINDOW_S))
                arrived: dict[int, float] = {}
                deadline = t0 + WINDOW_S + 5.0
                while len(arrived) < RECEIVERS and time.monotonic() < deadline:
                    now = time.monotonic() - t0
                    for i, r in enumerate(receivers):
                        if i not in arrived and r.url == new.url and r.connected.is_set():
                            arrived[i] = now
                    await asyncio.sleep(POLL_S)
                report = await drain
                times = sorted(arrived.values())
                p10, p50, p90 = (percentile(times, q) for q in (10, 50, 90))
                closes = report.times
                print(f"\ndrain of {RECEIVERS} receivers + 1 sender over {WINDOW_S:g} s: "
                      f"closed {report.closed}, over {min(closes):.2f}..{max(closes):.2f} s; "
                      f"reconnected to the second hub {len(times)}, "
                      f"first {times[0]:.2f} s, p10 {p10:.2f} s, p50 {p50:.2f} s, "
                      f"p90 {p90:.2f} s, last {times[-1]:.2f} s")
                assert report.closed == RECEIVERS + 1
                assert len(arrived) == RECEIVERS, "every receiver reached the second hub"
                assert all(r.restarts == 1 for r in receivers)
                # Within the window, a little slack for a loaded 2-core machine.
                assert times[-1] <= WINDOW_S + 0.5
                # Spread over it, not a herd: the deciles sit near a uniform's.
                span = WINDOW_S * DRAIN_CLOSE_SHARE + RESTART_JITTER_S
                assert p10 <= 0.3 * span and 0.3 * span <= p50 <= 0.7 * span and p90 >= 0.7 * span
                per_second = [sum(1 for t in times if k <= t < k + 1) for k in range(6)]
                assert max(per_second) <= 0.35 * RECEIVERS, per_second
                # The second hub has the room now, with the sender's point.
                await until(lambda: len(new.rooms["class"].viewers) == RECEIVERS
                            and sender.url == new.url and sender.connected.is_set(),
                            what="the room on the second hub")
                await until(lambda: all(len(r.table) == 1 for r in receivers), what="sender seen")
            finally:
                await asyncio.gather(*(c.close() for c in [*receivers, sender]))
    asyncio.run(asyncio.wait_for(main(), 90))
