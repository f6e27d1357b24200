"""A newcomer's mistakes, through the real ``emolink`` command: one line, non-zero exit."""

from __future__ import annotations

import asyncio
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from emolink.protocol import quantise
from emolink.receiver import Receiver

from .helpers import running_hub, until

COMMANDS = ("train", "model", "hub", "send", "token", "simulate", "view", "face", "map", "demo")


def emolink(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "emolink", *args], capture_output=True,
                          text=True, timeout=timeout)


def one_line_error(out: subprocess.CompletedProcess[str]) -> str:
    assert out.returncode != 0, out
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert "Traceback" not in out.stderr
    return lines[0]


@pytest.mark.parametrize("args, says", [
    (["face", "1", "1", "--out", "/nonexistent/x.png"], "folder /nonexistent does not exist"),
    (["face", "1", "1", "--out", "noext"], "ending in .png"),
    (["view", "--url", "ws://127.0.0.1:9", "--room", "r", "--headless", "--snapshot",
      "/nonexistent/x.png"], "folder /nonexistent does not exist"),
    (["hub", "--port", "70000"], "port number 0..65535, got 70000"),
    (["hub", "--port", "0", "--certfile", "/nonexistent/c.pem", "--keyfile",
      "/nonexistent/k.pem"], "--certfile /nonexistent/c.pem: no such file"),
    (["send", "--url", "localhost:8765", "--room", "r", "--name", "n", "--point", "0,0"],
     "expected ws://HOST:PORT"),
    (["train", "--out", "/nonexistent/w.emow"], "folder /nonexistent does not exist"),
])
def test_ordinary_mistakes_are_one_clear_line(args: list[str], says: str) -> None:
    assert says in one_line_error(emolink(*args))


def test_simulate_to_nothing_fails_at_once() -> None:
    out = emolink("simulate", "--url", "ws://127.0.0.1:9", "--seconds", "1", timeout=20)
    assert "cannot connect to ws://127.0.0.1:9" in one_line_error(out)


def test_teaching_file_mistakes(tmp_path: Path) -> None:
    latin1 = tmp_path / "latin1.toml"
    latin1.write_bytes('name = "caf\u00e9"\n'.encode("latin-1"))
    assert "not UTF-8" in one_line_error(emolink("train", "--teach", str(latin1)))
    paper = (Path(__file__).parent.parent / "emolink/model/data/paper.toml").read_text()
    typo = tmp_path / "typo.toml"
    typo.write_text(paper.replace("blends = [", "blend = [", 1))
    assert "unknown field 'blend'" in one_line_error(emolink("train", "--teach", str(typo)))
    face_typo = tmp_path / "face_typo.toml"
    face_typo.write_text(paper.replace("eye_width", "eye_widht", 1))
    assert "eye_widht" in one_line_error(emolink("train", "--teach", str(face_typo)))


def test_train_writes_no_weights_when_the_fit_fails(tmp_path: Path) -> None:
    out_file = tmp_path / "w.emow"
    out = emolink("train", "--epochs", "2", "--out", str(out_file))
    assert out.returncode == 1
    assert "misses its bounds" in out.stderr and "not written" in out.stderr
    assert not out_file.exists()


def test_negative_coordinates_as_written() -> None:
    out = emolink("model", "--at", "-1,-1")
    assert out.returncode == 0, out.stderr
    assert "at -1, -1:" in out.stdout
    out = emolink("model", "--weights", "ekman3d", "--at", "-0.5,-.5,-1")
    assert out.returncode == 0 and "at -0.5, -0.5, -1:" in out.stdout, out.stderr


def test_help_everywhere() -> None:
    top = emolink("--help")
    for name in COMMANDS:
        line = next(ln for ln in top.stdout.splitlines() if ln.strip().startswith(name + " "))
        assert len(line.split()) > 3, line          # a one-line description follows the name
        sub = emolink(name, "--help")
        assert sub.returncode == 0
        assert "--log-level" in sub.stdout and "-v, --verbose" in sub.stdout
        assert "-q, --quiet" in sub.stdout
        # Every option has help text: argparse prints the option alone on its line otherwise.
        for ln in sub.stdout.splitlines():
            words = ln.split()
            if ln.startswith("  -") and not ln.startswith("  -h"):
                assert len(words) > 2 or ln.rstrip().endswith(("}", "]")) or \
                    words[-1].isupper(), f"{name}: {ln!r} has no help"


def test_send_negative_point_and_random_printed_wander_seed() -> None:
    async def main() -> None:
        async with running_hub() as hub, Receiver(hub.url, "r") as r:
            await r.wait_connected()
            p = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "emolink", "send", "--url", hub.url, "--room", "r",
                "--name", "surprised", "--point", "-1,1", "--seconds", "2")
            await until(lambda: quantise([-1, 1]) in r.table.snapshot().values(), timeout=15,
                        what="the point -1,1")
            assert await asyncio.wait_for(p.wait(), 20) == 0
            seeds = []
            for _ in range(2):
                w = await asyncio.create_subprocess_exec(
                    sys.executable, "-m", "emolink", "send", "--url", hub.url, "--room", "r",
                    "--name", "w", "--wander", "--seconds", "0.5",
                    stdout=asyncio.subprocess.PIPE)
                stdout, _ = await asyncio.wait_for(w.communicate(), 20)
                assert w.returncode == 0
                first = stdout.decode().splitlines()[0]
                assert first.startswith("wandering with --seed "), first
                seeds.append(int(first.split()[-1]))
            assert seeds[0] != seeds[1]
    asyncio.run(main())


def test_seed_zero_moves_at_once() -> None:
    async def main() -> None:
        async with running_hub() as hub, Receiver(hub.url, "r") as r:
            await r.wait_connected()
            p = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "emolink", "send", "--url", hub.url, "--room", "r",
                "--name", "zero", "--wander", "--seed", "0", "--seconds", "5",
                stdout=asyncio.subprocess.DEVNULL)
            await until(lambda: "zero" in r.table.names, timeout=15, what="the join")
            pid = int(r.table.ids[r.table.names.index("zero")])
            seen = {r.table.point_of(pid)}
            await until(lambda: bool(seen.add(r.table.point_of(pid))) or len(seen) >= 3,
                        timeout=1.0, what="seed 0 moving within a second")
            assert await asyncio.wait_for(p.wait(), 20) == 0
    asyncio.run(main())


def test_cpu_figure_falls_back_without_proc() -> None:
    from emolink.simulate import cpu_seconds

    assert cpu_seconds(os.getpid()) > 0                 # Linux: read from /proc
    assert math.isnan(cpu_seconds(2**22 + 12345))       # no such /proc entry: NaN, no error


SECRET = "s" * 40


def test_send_says_why_it_cannot_join() -> None:
    out = emolink("send", "--url", "ws://127.0.0.1:9", "--room", "r", "--name", "n", "--point",
                  "0,0", timeout=30)
    line = one_line_error(out)
    assert "cannot join ws://127.0.0.1:9" in line and "cannot reach the hub" in line, line

    async def main() -> None:
        async with running_hub(secret=SECRET) as hub:
            t0 = time.monotonic()
            p = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "emolink", "send", "--url", hub.url, "--room", "r",
                "--name", "n", "--token", "not-a-token", "--point", "0,0",
                stderr=asyncio.subprocess.PIPE)
            _, err = await asyncio.wait_for(p.communicate(), 30)
            lines = err.decode().strip().splitlines()
            assert p.returncode == 1 and len(lines) == 1, lines
            assert "refused" in lines[0] and "AUTH" in lines[0], lines[0]
            assert time.monotonic() - t0 < 4.5      # a permanent refusal: no 5 s of retrying
    asyncio.run(main())
