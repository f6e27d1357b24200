"""``emolink simulate``: wandering senders and receivers on loopback, and a report.

The hub runs in its own process (unless ``url`` names one), so its CPU is measured apart from the
load generator. Latency is measured from a sender's send to a receiver's arrival on the same
monotonic clock (both live in this process). Every loop here is bounded in time.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import sys
import time
from collections.abc import AsyncIterator
from dataclasses import dataclass

import numpy as np

from .protocol import Frame, quantise
from .receiver.client import Receiver
from .sender.client import Sender
from .sender.motion import Wander

HUB_START_TIMEOUT_S = 15.0
HUB_LOG_LINES = 100_000       # most log lines kept from a hub process
CONNECT_TIMEOUT_S = 30.0
SETTLE_TIMEOUT_S = 10.0
MOTION_HZ = 25.0
MAX_LATENCY_SAMPLES = 200_000


@dataclass
class SimConfig:
    senders: int = 20
    receivers: int = 2
    rate: float = 10.0
    seconds: float = 5.0
    url: str | None = None
    room: str = "sim"
    tick_hz: float = 20.0
    hubs: int = 1                 # hub processes (a cluster when redis is set)
    redis: str | None = None      # redis://HOST:PORT/DB: the hubs share rooms through it
    secret: str | None = None     # a private hub's secret: one token minted per client

    def token(self, name: str, role: str) -> str | None:
        """A token for client ``name`` on a private hub (one seat each), else None."""
        if not self.secret:
            return None
        from .hub.auth import mint_token

        return mint_token(self.secret, self.room, name, role, self.seconds + 600.0)


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` from Linux's /proc; NaN where there is no
    /proc (macOS, Windows), so a report there says "nan" for the hub's CPU instead of failing."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, AttributeError, ValueError):    # no /proc; no os.sysconf on Windows
        return float("nan")


class HubProcess:
    """``emolink hub`` as a child process; with ``quiet=False`` its log lines collect in
    ``log`` as they arrive (draining the pipe, which a full pipe would otherwise stall)."""

    def __init__(self, proc: asyncio.subprocess.Process, url: str, log: list[str],
                 reader: asyncio.Task[None] | None) -> None:
        self.proc, self.url, self.log, self._reader = proc, url, log, reader

    @property
    def pid(self) -> int:
        return self.proc.pid

    @property
    def port(self) -> int:
        return int(self.url.rsplit(":", 1)[1])

    @classmethod
    async def start(cls, *extra: str, port: int = 0, tick_hz: float = 20.0,
                    quiet: bool = True, python_flags: tuple[str, ...] = ()) -> HubProcess:
        proc = await asyncio.create_subprocess_exec(
            sys.executable, *python_flags, "-m", "emolink", "hub", "--port", str(port),
            *(["--quiet"] if quiet else []), "--tick-hz", str(tick_hz), *extra,
            stdout=asyncio.subprocess.PIPE, stderr=None if quiet else asyncio.subprocess.PIPE)
        log: list[str] = []

        async def collect() -> None:
            assert proc.stderr is not None
            async for raw in proc.stderr:
                log.append(raw.decode(errors="replace"))
                del log[:-HUB_LOG_LINES]
        reader = None if quiet else asyncio.create_task(collect())
        assert proc.stdout is not None
        try:
            line = await asyncio.wait_for(proc.stdout.readline(), HUB_START_TIMEOUT_S)
        except TimeoutError:
            line = b""
        url = next((w for w in line.decode().split() if w.startswith("ws://")), None)
        hub = cls(proc, url or "", log, reader)
        if url is None:
            await hub.stop()
            raise RuntimeError(f"hub did not start: {line!r}")
        return hub

    def logged(self, text: str) -> bool:
        return any(text in line for line in self.log)

    async def stop(self) -> str:
        """Terminate (kill if it lingers), drain the log, and return it."""
        if self.proc.returncode is None:
            self.proc.terminate()
            try:
                await asyncio.wait_for(self.proc.wait(), 5.0)
            except TimeoutError:
                self.proc.kill()
                await self.proc.wait()
        if self._reader is not None:
            with contextlib.suppress(TimeoutError, asyncio.CancelledError):
                await asyncio.wait_for(self._reader, 5.0)
        return "".join(self.log)


@contextlib.asynccontextmanager
async def hub_process(tick_hz: float = 20.0, extra: tuple[str, ...] = (), quiet: bool = True,
                      python_flags: tuple[str, ...] = ()
                      ) -> AsyncIterator[tuple[str, int, list[str]]]:
    """A hub process for the length of the block: yields (url, pid, log lines so far).
    ``python_flags`` go to its interpreter."""
    hub = await HubProcess.start(*extra, tick_hz=tick_hz, quiet=quiet,
                                 python_flags=python_flags)
    try:
        yield hub.url, hub.pid, hub.log
    finally:
        await hub.stop()


class LatencyProbe:
    """Send times per (participant id, point), matched against arrivals at receivers."""

    def __init__(self) -> None:
        self.sent: dict[tuple[int, bytes], float] = {}
        self.samples: list[float] = []

    def on_sent(self, sender: Sender, q: bytes, t: float) -> None:
        self.sent[(sender.participant_id, q)] = t

    def on_frame(self, frame: Frame, now: float, dims: int) -> None:
        if frame.full or len(self.samples) >= MAX_LATENCY_SAMPLES:
            return
        rec = frame.records(dims)
        for pid, q in zip(rec["id"].tolist(), rec["q"], strict=True):
            t = self.sent.get((pid, q.tobytes()))
            if t is not None:
                self.samples.append(now - t)


async def simulate(cfg: SimConfig, progress: bool = True) -> dict[str, object]:
    """Run the simulation on one hub; return the report (see protocol.md for the byte figures).
    ``cluster_sim.simulate_cluster`` runs it across hubs on Redis."""
    async with contextlib.AsyncExitStack() as stack:
        if cfg.url is None:
            url, hub_pid, _ = await stack.enter_async_context(hub_process(cfg.tick_hz))
        else:
            url, hub_pid = cfg.url, 0
        return await run_room(cfg, url, hub_pid, progress)


async def run_room(cfg: SimConfig, url: str, hub_pid: int, progress: bool,
               sender_urls: list[str] | None = None,
               receiver_urls: list[str] | None = None) -> dict[str, object]:
    lat = LatencyProbe()
    receivers: list[Receiver] = []
    for i in range(cfg.receivers):
        def on_frame(frame: Frame, now: float, i: int = i) -> None:
            lat.on_frame(frame, now, receivers[i].table.dims)
        rurl = receiver_urls[i % len(receiver_urls)] if receiver_urls else url
        receivers.append(Receiver(rurl, cfg.room, name=f"viewer{i}", on_frame=on_frame,
                                  token=cfg.token(f"viewer{i}", "viewer")))
    senders = [Sender(sender_urls[i % len(sender_urls)] if sender_urls else url, cfg.room,
                      f"sim{i:04d}", rate=cfg.rate, token=cfg.token(f"sim{i:04d}", "sender"))
               for i in range(cfg.senders)]
    for s in senders:
        s.on_sent = lambda q, t, s=s: lat.on_sent(s, q, t)
    walks = [Wander(seed=i) for i in range(cfg.senders)]
    for r in receivers:
        r.start()
    for s in senders:
        s.start()
    try:
        clients: list[Sender | Receiver] = [*senders, *receivers]
        await asyncio.wait_for(asyncio.gather(*(c.wait_connected(CONNECT_TIMEOUT_S)
                                                for c in clients)), CONNECT_TIMEOUT_S)
        bytes0 = [r.bytes_received for r in receivers]
        wire0 = [r.wire_bytes_received for r in receivers]
        frames0 = [r.frames for r in receivers]
        cpu0 = cpu_seconds(hub_pid) if hub_pid else 0.0
        t0 = time.monotonic()
        next_progress = t0 + 1.0
        while (t := time.monotonic() - t0) < cfg.seconds:
            for s, w in zip(senders, walks, strict=True):
                s.set_point(*w.at(t))
            if progress and time.monotonic() >= next_progress:
                next_progress += 1.0
                sent = sum(s.points_sent for s in senders)
                print(f"\r  {t:5.1f}/{cfg.seconds:g} s  points sent {sent}  frames "
                      f"{sum(r.frames for r in receivers)}", end="", file=sys.stderr, flush=True)
            await asyncio.sleep(1.0 / MOTION_HZ)
        elapsed = time.monotonic() - t0
        hub_cpu = (cpu_seconds(hub_pid) - cpu0) / elapsed if hub_pid else float("nan")
        if progress:
            print(file=sys.stderr)
        # Senders now rest; the final point of each must reach every receiver.
        expected = {s.participant_id: quantise(s._latest or (0.0, 0.0)) for s in senders}
        settle0 = time.monotonic()
        matched = 0
        while time.monotonic() - settle0 < SETTLE_TIMEOUT_S:
            matched = sum(r.table.point_of(pid) == q for r in receivers
                          for pid, q in expected.items())
            if matched == len(expected) * len(receivers):
                break
            await asyncio.sleep(0.05)
        settle = time.monotonic() - settle0
        points = sum(s.points_sent for s in senders)
        up_payload = sum(s.bytes_sent for s in senders)
        up_wire = sum(s.wire_bytes_sent for s in senders)
        down = sum(r.bytes_received for r in receivers) - sum(bytes0)
        down_wire = sum(r.wire_bytes_received for r in receivers) - sum(wire0)
        frames = sum(r.frames for r in receivers) - sum(frames0)
        ms = np.array(lat.samples) * 1000.0 if lat.samples else np.array([np.nan])
        return {
            "senders": cfg.senders, "receivers": cfg.receivers, "rate_hz": cfg.rate,
            "seconds": round(elapsed, 2),
            "points_sent": points,
            "frames_received": frames,
            "payload_bytes_per_point": round(up_payload / max(points, 1), 2),
            "up_wire_bytes_per_sender_per_s": round(up_wire / cfg.senders / elapsed, 1),
            "down_payload_bytes_per_receiver_per_s": round(down / cfg.receivers / elapsed, 1),
            "down_wire_bytes_per_receiver_per_s": round(down_wire / cfg.receivers / elapsed, 1),
            "down_wire_bytes_per_participant_per_s": round(
                down_wire / cfg.receivers / cfg.senders / elapsed, 2),
            "latency_ms_p50": round(float(np.percentile(ms, 50)), 1),
            "latency_ms_p99": round(float(np.percentile(ms, 99)), 1),
            "latency_samples": len(lat.samples),
            "hub_cpu_percent": round(100.0 * hub_cpu, 1),
            "convergence": matched / max(len(expected) * len(receivers), 1),
            "converged_in_s": round(settle, 2),
        }
    finally:
        await asyncio.gather(*(s.close() for s in senders), *(r.close() for r in receivers))
