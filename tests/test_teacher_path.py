"""A teacher's path as written (issue 32): the README's commands and the hub's start lines run
as they are printed, against a real hub; ``emolink record`` follows the hub's configuration,
says where it writes, keeps quiet and stops cleanly; a class's links share one lifetime."""

from __future__ import annotations

import asyncio
import os
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

import pytest

from emolink.hub.auth import mint_token, verify_token
from emolink.record.mcapio import read_recording
from emolink.sender import Sender
from emolink.web.links import start_lines

from .helpers import running_hub, until
from .redis_server import free_port
from .test_web_browser import SECRET

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent


def env_for(**extra: str) -> dict[str, str]:
    """The environment a teacher's shell has: ``emolink`` on the PATH, no stray EMOLINK_."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("EMOLINK_")}
    env["PATH"] = f"{BIN}{os.pathsep}{env.get('PATH', '')}"
    return env | extra


def readme_block() -> str:
    """The code block under README's "A teacher's path"."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## A teacher's path"):]
    start = section.index("```sh\n") + 6
    return section[start:section.index("\n```", start)]


def commands(block: str) -> list[str]:
    """The block's commands: continuation lines joined, comments and blank lines dropped."""
    out, cur = [], ""
    for line in block.splitlines():
        code = line.split(" #", 1)[0].rstrip() if not line.lstrip().startswith("#") else ""
        if not code and not cur:
            continue
        if code.endswith("\\"):
            cur += code[:-1] + " "
            continue
        out.append((cur + code).strip())
        cur = ""
    return [c for c in out if c]


def record_args(**kw: str) -> list[str]:
    return [sys.executable, "-m", "emolink", "record", *[a for k, v in kw.items()
                                                           for a in (f"--{k}", v)]]


def test_the_readme_teachers_path_runs_as_written(tmp_path: Path) -> None:
    cmds = commands(readme_block())
    assert cmds[0].startswith("export EMOLINK_SECRET=") and cmds[-1].startswith("emolink report")
    assert not any("127.0.0.1" in c or "8765" in c for c in cmds), "the port is the hub's own"
    record = next(c for c in cmds if c.startswith("emolink record"))
    assert record.endswith("&") and "--url" not in record and "--token" not in record
    # The one change for the test: a class of 25 s, not 2 h (the recording stops at its end).
    assert "export EMOLINK_CLASS_LENGTH=2h" in cmds
    cmds = [c.replace("EMOLINK_CLASS_LENGTH=2h", "EMOLINK_CLASS_LENGTH=25s") for c in cmds]
    (tmp_path / "names.txt").write_text("Aiko\n山田 花子\nسارا\n", encoding="utf-8")
    report = cmds.pop()
    # Each command as written, in one shell; the glue between them is the test's: wait for the
    # recording (job 2) to stop by itself, then make the report, then stop the hub (job 1).
    script = "set -e\n" + "\n".join(cmds) + "\nwait %2\necho RECORDED\n" + report + \
        "\nkill %1\nwait %1 || true\necho DONE\n"
    port = free_port()
    proc = subprocess.Popen(["bash", "-c", script], cwd=tmp_path, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=env_for(EMOLINK_PORT=str(port)))
    assert proc.stdout is not None
    lines: list[str] = []
    class_link = ""
    while not class_link:
        line = proc.stdout.readline()
        assert line, f"the script ended early: {lines} {proc.stderr.read() if proc.stderr else ''}"
        lines.append(line.strip())
        if "/?room=7b&token=" in line:
            class_link = line.strip()
    # A student opens the class link and is recorded.
    assert f":{port}/" in class_link
    q = parse_qs(urlsplit(class_link).query)
    ws = "ws://" + urlsplit(class_link).netloc

    async def student() -> None:
        async with Sender(ws, q["room"][0], "Aiko", token=q["token"][0]) as s:
            await s.wait_connected(timeout=15)
            for i in range(30):
                s.set_point(-0.8, -0.2 - i / 100)
                await asyncio.sleep(0.2)
    asyncio.run(student())
    out, err = proc.communicate(timeout=90)
    lines += out.splitlines()
    assert proc.returncode == 0, (lines, err)
    assert "RECORDED" in lines and lines[-1] == "DONE", (lines, err)
    teacher = next(ln for ln in lines if "/view?room=7b&mood=1&token=" in ln)
    assert f":{port}/view" in teacher
    assert any(ln.startswith("3 links: wrote ") for ln in lines), lines
    assert any(ln.startswith("wrote 7b.mcap:") for ln in lines), lines
    # The recorder said where it writes, and nothing every 10 s.
    said = [ln for ln in err.splitlines() if ln.startswith("recording room 7b")]
    assert len(said) == 1 and str(tmp_path / "7b.mcap") in said[0], err
    assert f":{port}" in said[0]
    assert not [ln for ln in err.splitlines() if ln.startswith("recording 7b:")], err
    assert read_recording(tmp_path / "7b.mcap").complete
    for f in ("7b.png", "7b.html", "7b.csv", "names.csv", "names.html"):
        assert (tmp_path / f).stat().st_size > 0, f


def test_a_class_shares_one_lifetime() -> None:
    def minted(*args: str, **env: str) -> float:
        r = subprocess.run([sys.executable, "-m", "emolink", "token", "--room", "7b", *args],
                           capture_output=True, text=True, timeout=60,
                           env=env_for(EMOLINK_SECRET=SECRET, **env))
        assert r.returncode == 0, r.stderr
        token = r.stdout.strip()
        if "token=" in token:
            token = parse_qs(urlsplit(token).query)["token"][0]
        return verify_token(SECRET, token).expires - time.time()

    # Without a class length, every token is the default hour, the teacher's too.
    assert 3590 < minted("--name", "teacher", "--role", "host", "--link") <= 3600
    two_h = {"EMOLINK_CLASS_LENGTH": "2h"}
    students = minted("--class", "30", "--link", **two_h)
    teacher = minted("--name", "teacher", "--role", "host", "--link", **two_h)
    assert 7200 + 890 < students <= 7200 + 900
    assert teacher >= students + 890                   # the teacher's grid outlasts the class
    assert 5400 + 890 < minted("--class", "30", "--class-length", "1:30:00", **two_h) <= 6300
    assert 590 < minted("--name", "Aiko", "--ttl", "600", **two_h) <= 600   # --ttl says it all
    for bad in ({"EMOLINK_CLASS_LENGTH": "two hours"}, {"EMOLINK_CLASS_LENGTH": "-5"}):
        r = subprocess.run([sys.executable, "-m", "emolink", "token", "--room", "7b", "--class",
                            "3"], capture_output=True, text=True, timeout=60,
                           env=env_for(EMOLINK_SECRET=SECRET, **bad))
        assert r.returncode != 0 and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert r.stderr.startswith("emolink token: EMOLINK_CLASS_LENGTH: a length of time")


def test_every_command_the_hubs_start_lines_print_runs(tmp_path: Path) -> None:
    port = free_port()
    hub = subprocess.Popen([sys.executable, "-m", "emolink", "hub"], cwd=tmp_path, text=True,
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                           env=env_for(EMOLINK_SECRET=SECRET, EMOLINK_PORT=str(port),
                                       EMOLINK_HOST="127.0.0.1"))
    try:
        assert hub.stdout is not None
        printed = [hub.stdout.readline().rstrip() for _ in range(5)]
        assert printed[0].startswith("emolink hub listening on")
        assert printed[1:] == start_lines("127.0.0.1", port, private=True)
        found = [m.group(1).strip() for ln in printed[1:]
                 for m in re.finditer(r"((?:emolink token|export) [^()]*?)(?:,|\)|$)", ln)]
        assert len(found) == 4, found
        (tmp_path / "names.txt").write_text("Aiko\nBen\n", encoding="utf-8")
        env = env_for(EMOLINK_SECRET=SECRET)
        for cmd in found:
            if cmd.startswith("export "):
                key, value = cmd.split(" ", 1)[1].split("=", 1)
                env[key] = value
                continue
            r = subprocess.run(shlex.split(cmd), cwd=tmp_path, capture_output=True, text=True,
                               timeout=60, env=env)
            assert r.returncode == 0, (cmd, r.stderr)
            made = r.stdout if "--link" in cmd else (tmp_path / "names.csv").read_text()
            assert f"http://127.0.0.1:{port}/" in made, (cmd, r.stdout)
    finally:
        hub.send_signal(signal.SIGINT)
        hub.wait(20)
    open_lines = start_lines("127.0.0.1", port, private=False, room="7b")
    assert open_lines[1] == f"teacher:  http://127.0.0.1:{port}/view?room=7b&mood=1"


def _recorder(tmp_path: Path, port: int, *extra: str, **env: str) -> subprocess.Popen[str]:
    """``emolink record`` started the way a shell starts a background job: SIGINT ignored."""
    return subprocess.Popen(record_args(room="r", out=str(tmp_path / "r.mcap")) + list(extra),
                            text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=env_for(EMOLINK_PORT=str(port), EMOLINK_HOST="127.0.0.1", **env),
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))


@pytest.mark.parametrize("stop", ["SIGINT", "SIGTERM", "--seconds"])
def test_record_follows_the_hubs_configuration_quietly_and_stops_cleanly(
        tmp_path: Path, stop: str) -> None:
    async def main() -> tuple[int, str, str]:
        async with running_hub(secret=SECRET) as hub, \
                Sender(hub.url, "r", "Aiko", token=mint_token(SECRET, "r", "Aiko", "sender")) as s:
            await s.wait_connected()
            extra = ("--seconds", "3") if stop == "--seconds" else ()
            proc = _recorder(tmp_path, hub.port, *extra, EMOLINK_SECRET=SECRET)
            await until(lambda: (tmp_path / "r.mcap").exists(), timeout=20, what="the file")
            for i in range(15):
                s.set_point(0.5, i / 20)
                await asyncio.sleep(0.2)
            if stop != "--seconds":
                proc.send_signal(getattr(signal, stop))
            out, err = await asyncio.to_thread(proc.communicate, None, 30)
            return proc.returncode, out, err
    code, out, err = asyncio.run(main())
    assert code == 0, err
    assert err.count("\n") == 1 and err.startswith("recording room r from ws://127.0.0.1:"), err
    assert str(tmp_path / "r.mcap") in err, err
    assert out.startswith(f"wrote {tmp_path / 'r.mcap'}: "), out
    rec = read_recording(tmp_path / "r.mcap")
    assert rec.complete and len(rec.epochs) == 1
    assert len(list(rec.frames())) > 5


def test_record_says_what_is_wrong_in_one_line(tmp_path: Path) -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub:
            r = await asyncio.to_thread(
                subprocess.run, record_args(room="r", out=str(tmp_path / "r.mcap"),
                                            seconds="20"), capture_output=True, text=True,
                timeout=60, env=env_for(EMOLINK_PORT=str(hub.port), EMOLINK_HOST="127.0.0.1",
                                        EMOLINK_SECRET="another-secret-" + "x" * 40))
            assert r.returncode == 1, r.stderr
            assert r.stderr.splitlines()[-1].startswith(
                f"emolink record: ws://127.0.0.1:{hub.port} refused the recorder"), r.stderr
    asyncio.run(main())
    port = free_port()                     # no hub there
    r = subprocess.run(record_args(room="r", out=str(tmp_path / "no" / "r.mcap")),
                       capture_output=True, text=True, timeout=60,
                       env=env_for(EMOLINK_PORT=str(port)))
    assert r.returncode != 0 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "does not exist" in r.stderr
    # A hub not up yet: said once when quiet; with -v, a progress line every 10 s.
    (tmp_path / "v").mkdir()
    quiet = _recorder(tmp_path, port, "--seconds", "11")
    loud = _recorder(tmp_path / "v", port, "-v", "--seconds", "11")
    _, err = quiet.communicate(timeout=60)
    lines = err.splitlines()
    assert len(lines) == 2 and lines[1].startswith(f"not connected to ws://127.0.0.1:{port} yet")
    _, err = loud.communicate(timeout=60)
    assert "recording r: 0 frames, 0 participants, connecting" in err, err
