"""/healthz and /metrics on a real hub (127.0.0.1, port 0) under a real simulated room."""

from __future__ import annotations

import asyncio

import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import InvalidStatus

from emolink.hub.ops import DRAIN_CLOSE_SHARE
from emolink.receiver import Receiver
from emolink.simulate import SimConfig, simulate

from .helpers import run, running_hub, until
from .ophelpers import http_get, samples, value

P = "emolink_hub_"




def test_metrics_move_with_a_simulated_room() -> None:
    senders, receivers, seconds = 10, 2, 2.5

    async def main() -> None:
        async with running_hub() as hub:
            status, headers, before = await http_get(hub.port, "/metrics")
            assert status == 200 and headers["content-type"].startswith("text/plain")
            assert value(before, P + "points_in_total") == 0
            sim = asyncio.create_task(simulate(SimConfig(
                senders=senders, receivers=receivers, seconds=seconds, url=hub.url),
                progress=False))
            await until(lambda: sum(len(r.participants) for r in hub.rooms.values()) == senders
                        and sum(len(r.viewers) for r in hub.rooms.values()) == receivers,
                        what="the room filled")
            await asyncio.sleep(0.5)
            t1 = asyncio.get_running_loop().time()
            _, _, mid1 = await http_get(hub.port, "/metrics")
            await asyncio.sleep(1.0)
            t2 = asyncio.get_running_loop().time()
            _, _, mid2 = await http_get(hub.port, "/metrics")
            # During the run: the room as the load says.
            assert value(mid2, P + "rooms") == 1
            assert value(mid2, P + "participants") == senders
            assert value(mid2, P + "viewers") == receivers
            assert value(mid2, P + "connections") == senders + receivers
            assert value(mid2, P + "draining") == 0 and value(mid2, P + "healthy") == 1
            # 10 senders wandering at up to 10 points/s for 1 s: the counter moves by tens.
            moved = value(mid2, P + "points_in_total") - value(mid1, P + "points_in_total")
            assert 20 <= moved <= senders * 10 * (t2 - t1) * 1.5 + 10, moved
            assert value(mid2, P + "frames_out_total") > value(mid1, P + "frames_out_total")
            assert value(mid2, P + "bytes_out_total") > value(mid1, P + "bytes_out_total")
            # One tick per 50 ms, each observed once by the histogram.
            ticks = (value(mid2, P + "tick_duration_seconds_count")
                     - value(mid1, P + "tick_duration_seconds_count"))
            want = hub.config.tick_hz * (t2 - t1)
            assert 0.6 * want <= ticks <= 1.2 * want + 2, (ticks, want)
            assert value(mid2, P + "tick_duration_seconds_bucket", le="+Inf") == \
                value(mid2, P + "tick_duration_seconds_count")
            assert value(mid2, P + "tick_duration_seconds_sum") > 0
            report = await sim
            assert report["convergence"] == 1.0
            await until(lambda: not hub.rooms, what="everyone left")
            _, _, after = await http_get(hub.port, "/metrics")
            assert value(after, P + "points_in_total") == report["points_sent"]
            assert value(after, P + "frames_out_total") >= report["frames_received"]
            assert value(after, P + "participants") == 0 and value(after, P + "rooms") == 0
            # Every client closed the connection itself (the library sends 1011 when its task
            # is cancelled): closes by reason say so, and nothing else closed.
            closes = {k: v for k, v in samples(after).items() if k[0] == P + "closes_total"}
            assert sum(closes.values()) == senders + receivers
            assert all(dict(labels)["reason"] == "peer" for _, labels in closes)
    run(main())


def test_errors_by_code_closes_by_reason_and_a_bearer_token() -> None:
    async def main() -> None:
        async with running_hub(metrics_token="scrape-me") as hub:
            status, headers, _ = await http_get(hub.port, "/metrics")
            assert status == 401 and headers["www-authenticate"].startswith("Bearer")
            status, _, _ = await http_get(hub.port, "/metrics",
                                          {"Authorization": "Bearer wrong"})
            assert status == 401
            async with connect(hub.url) as ws:
                await ws.send(b"\xc1")                       # not msgpack: MALFORMED, close
                await until(lambda: ws.close_code is not None, what="refused")
            auth = {"Authorization": "Bearer scrape-me"}
            status, _, text = await http_get(hub.port, "/metrics", auth)
            assert status == 200
            assert value(text, P + "errors_total", code="MALFORMED") == 1
            assert value(text, P + "closes_total", code="1002", reason="refused") == 1
    run(main())


def test_endpoints_can_be_turned_off_or_moved() -> None:
    async def main() -> None:
        async with running_hub(health=False, metrics=False) as hub:
            assert (await http_get(hub.port, "/healthz"))[0] == 404
            assert (await http_get(hub.port, "/metrics"))[0] == 404
        async with running_hub(metrics_listen="127.0.0.1:0") as hub:
            assert (await http_get(hub.port, "/metrics"))[0] == 404    # not on the hub's port
            port = hub.ops.metrics_port
            assert port is not None and port != hub.port
            status, _, text = await http_get(port, "/metrics")
            assert status == 200 and P + "connections" in text
            assert (await http_get(port, "/"))[0] == 404                 # nothing else there
    run(main())


def test_healthz_flips_to_503_on_drain_and_on_a_health_problem() -> None:
    async def main() -> None:
        async with running_hub() as hub:
            status, _, body = await http_get(hub.port, "/healthz")
            assert (status, body) == (200, "ok\n")
            hub.health_problem = "lost Redis"            # what a cluster hub sets
            status, _, body = await http_get(hub.port, "/healthz")
            assert status == 503 and "lost Redis" in body
            hub.health_problem = None
            receivers = [Receiver(hub.url, "r", name=f"v{i}") for i in range(4)]
            for r in receivers:
                r.start()
            try:
                await asyncio.gather(*(r.wait_connected() for r in receivers))
                drain = asyncio.create_task(hub.ops.drain(1.0))
                await until(lambda: hub.ops.draining, what="draining")
                status, _, body = await http_get(hub.port, "/healthz")
                assert status == 503 and body.startswith("draining")
                with pytest.raises(InvalidStatus) as refused:    # no new websocket
                    async with connect(hub.url):
                        pass
                assert refused.value.response.status_code == 503
                report = await drain
                assert report.closed == 4
                assert max(report.times) <= DRAIN_CLOSE_SHARE * 1.0 + 0.1
                # Each receiver was told 1012 and went straight back (to the refusing hub).
                await until(lambda: all(r.restarts == 1 for r in receivers), what="1012 seen")
                _, _, text = await http_get(hub.port, "/metrics")
                assert value(text, P + "closes_total", code="1012",
                             reason="service restart") == 4
                assert value(text, P + "draining") == 1 and value(text, P + "healthy") == 0
            finally:
                await asyncio.gather(*(r.close() for r in receivers))
    run(main())
