"""``emolink simulate`` and ``emolink send`` as a user runs them."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
from pathlib import Path

from emolink.protocol import quantise
from emolink.receiver import Receiver
from emolink.sender.motion import Wander

from .helpers import running_hub, until


def test_small_simulation_converges_within_budgets() -> None:
    out = subprocess.run([sys.executable, "-m", "emolink", "simulate", "--senders", "30",
                          "--receivers", "3", "--seconds", "2", "--json"],
                         capture_output=True, text=True, timeout=90)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["convergence"] == 1.0
    assert report["points_sent"] > 30
    assert report["payload_bytes_per_point"] <= 6
    assert report["frames_received"] > 0 and report["latency_samples"] > 0
    assert 0 < report["latency_ms_p50"] <= report["latency_ms_p99"]
    assert report["hub_cpu_percent"] > 0


def test_send_command_point_and_path(tmp_path: Path) -> None:
    path = tmp_path / "p.csv"
    path.write_text("t,x,y\n0,0,0\n0.2,0.5,0.5\n0.4,-0.75,0.25\n")

    async def main() -> None:
        async with running_hub() as hub, Receiver(hub.url, "r") as r:
            await r.wait_connected()
            p1 = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "emolink", "send", "--url", hub.url, "--room", "r",
                "--name", "pointer", "--point", "0.5,-1", "--seconds", "3")
            await until(lambda: quantise([0.5, -1]) in r.table.snapshot().values(), timeout=15)
            assert "pointer" in r.table.names
            p2 = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "emolink", "send", "--url", hub.url, "--room", "r",
                "--name", "walker", "--path", str(path))
            assert await asyncio.wait_for(p2.wait(), 20) == 0
            assert await asyncio.wait_for(p1.wait(), 20) == 0
            await until(lambda: len(r.table) == 0, timeout=10, what="both left")
    asyncio.run(main())


def test_send_command_errors_are_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("0,0\n")
    for args in (["--point", "2,0"], ["--path", str(bad)], []):
        out = subprocess.run([sys.executable, "-m", "emolink", "send", "--url", "ws://127.0.0.1:9",
                              "--room", "r", "--name", "n", *args], capture_output=True,
                             text=True, timeout=30)
        assert out.returncode != 0 and len(out.stderr.strip().splitlines()) == 1, out.stderr


def test_wander_is_smooth_bounded_and_visits_the_emotions() -> None:
    w = Wander(seed=3)
    pts = [w.at(t / 50) for t in range(50 * 60)]
    steps = [max(abs(a[0] - b[0]), abs(a[1] - b[1])) for a, b in zip(pts, pts[1:], strict=False)]
    assert max(steps) < 0.1                     # no jumps at 50 Hz
    assert all(-1 <= x <= 1 and -1 <= y <= 1 for x, y in pts)
    corners = {(1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)}
    assert len(corners & {(round(x, 3), round(y, 3)) for x, y in pts}) >= 3


def test_simulate_fills_a_private_room_with_a_token_per_client() -> None:
    import os

    secret = "a-test-secret-that-is-long-enough-0123456789"

    async def main() -> None:
        async with running_hub(secret=secret) as hub:
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "emolink", "simulate", "--url", hub.url, "--senders", "12",
                "--receivers", "2", "--seconds", "2", "--json",
                env={**os.environ, "EMOLINK_SECRET": secret},
                stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
            out, err = await asyncio.wait_for(proc.communicate(), 90)
            assert proc.returncode == 0, err.decode()
            report = json.loads(out)
            assert report["senders"] == 12 and report["convergence"] == 1.0
    asyncio.run(main())
