"""The peer of the cluster section: a relay written with Node's ``ws``, under the same load.

What a chat app might write instead of the hub (``node_relay/relay.js``): every incoming point
is sent at once to every viewer, with no ticks, coalescing, limits or backpressure.
"""

from __future__ import annotations

import asyncio
import contextlib
import shutil
import subprocess
from collections.abc import AsyncIterator
from pathlib import Path

from benchmarks.capacity import _Counter
from benchmarks.cluster_load import RoomLoad, Run, drive, peers_on, worker_sockets
from emolink.protocol import ROLE_SEND, ROLE_VIEW

NODE_RELAY = Path(__file__).resolve().parent / "node_relay"
NODE_START_TIMEOUT_S = 15.0


# -- the peer: a Node relay with ws -------------------------------------------------------------

def install_node_relay() -> None:
    """``npm install`` into benchmarks/node_relay when its node_modules is missing."""
    if (NODE_RELAY / "node_modules" / "ws").is_dir():
        return
    npm = shutil.which("npm")
    if npm is None or shutil.which("node") is None:
        raise RuntimeError("node and npm are needed for the peer relay (Node >= 18)")
    subprocess.run([npm, "install", "--no-audit", "--no-fund", "--silent"], cwd=NODE_RELAY,
                   check=True, timeout=300)


@contextlib.asynccontextmanager
async def node_relay() -> AsyncIterator[tuple[int, int]]:
    """``node relay.js`` on a free loopback port: yields (port, pid)."""
    install_node_relay()
    proc = await asyncio.create_subprocess_exec(
        shutil.which("node") or "node", str(NODE_RELAY / "relay.js"), "0",
        stdout=asyncio.subprocess.PIPE)
    try:
        assert proc.stdout is not None
        line = await asyncio.wait_for(proc.stdout.readline(), NODE_START_TIMEOUT_S)
        if not line.startswith(b"listening "):
            raise RuntimeError(f"node relay did not start: {line!r}")
        yield int(line.split()[1]), proc.pid
    finally:
        if proc.returncode is None:
            proc.terminate()
            try:
                await asyncio.wait_for(proc.wait(), 5.0)
            except TimeoutError:
                proc.kill()
                await proc.wait()


async def measure_node(load: tuple[int, float, int], seconds: float,
                       carried_share: float = 0.0) -> Run:
    """The Node relay under ``load`` from the same generator as the hubs (once more if it
    delivered less than ``carried_share``: the better of the two)."""
    best = await _measure_node(load, seconds)
    if best.carried < carried_share:
        second = await _measure_node(load, seconds)
        best.attempts = second.attempts = 2
        best = max(best, second, key=lambda r: r.carried)
    return best


async def _measure_node(load: tuple[int, float, int], seconds: float) -> Run:
    senders_n, rate, receivers_n = load
    async with node_relay() as (port, pid):
        host = "127.0.0.1"
        both = (await worker_sockets(host, port, [pid], [senders_n + receivers_n]))[0]
        counter = _Counter()
        viewers = await peers_on(both[:receivers_n], f"{host}:{port}", ROLE_VIEW, "v",
                                 counter.on_message)
        senders = await peers_on(both[receivers_n:], f"{host}:{port}", ROLE_SEND, "s")
        run = Run("Node ws relay, each point at once", 1, senders_n, rate, receivers_n)
        return await drive(run, [RoomLoad(counter, viewers, senders)], seconds, [pid])


def peer_table(hub: Run, node: Run, carried_share: float) -> list[str]:
    lines = [
        "", "### The peer: a relay written with Node's `ws`", "",
        "What a chat app might write instead (`benchmarks/node_relay/relay.js`, `ws` pinned in "
        "its `package.json`, installed there by the bench when missing): each incoming point "
        "is sent at once to every viewer as its own websocket message (a FRAME of one record, "
        "so the generator counts it as it counts the hub's), with no ticks, coalescing, limits "
        "or backpressure. It reads the generator's HELLO only for its role, answers a "
        "WELCOME-shaped message with an id, and forwards POINTs. Same generator and load for "
        "both; CPU is the server process's user + system time.", "",
        "| server | runs | senders | Hz | receivers | points sent/s | updates delivered/s | "
        "delivered % | p50 ms | p99 ms | server CPU % | updates per CPU-second |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in (hub, node):
        lines.append(f"| {r.name} | {r.attempts} | {r.senders} | {r.rate:g} | {r.receivers} | "
                     f"{r.points_per_s:,.0f} | {r.delivered_per_s:,.0f} | "
                     f"{100 * r.carried:.1f} | {r.p50_ms:.1f} | {r.p99_ms:.1f} | "
                     f"{r.hub_cpu_percent:.0f} | {r.per_cpu_second:,.0f} |")
    ratio = hub.per_cpu_second / max(node.per_cpu_second, 1e-9)
    if min(hub.carried, node.carried) >= carried_share:
        lines += ["", f"Both carried the load; per CPU-second the hub delivers {ratio:.1f}x "
                  "the relay's updates (the hub sends each viewer one frame per tick holding "
                  "every change; the relay one message per point and viewer)."]
    else:
        lines += ["", "Not both carried the load in this run (delivered % above), so no ratio "
                  "is read from it."]
    return lines
