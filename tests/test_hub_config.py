"""The hub's one configuration: file < environment < flag; --print-config; JSON logs; SIGTERM."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from emolink.cli import build_parser
from emolink.hub.config import MAX_ROOMS, HubConfig
from emolink.hub.options import MASK, ConfigError, resolve, specs
from emolink.sender import Sender

SECRET = "s3cret-s3cret-s3cret-s3cret-s3cret-0123"


def effective(argv: list[str], env: dict[str, str]) -> HubConfig:
    args = build_parser().parse_args(["hub", *argv])
    flags = {k: v for k, v in vars(args).items() if k not in ("config", "print_config", "run")}
    return HubConfig(**resolve(HubConfig, flags, env, args.config).values)


def test_file_then_environment_then_flag(tmp_path: Path) -> None:
    path = tmp_path / "hub.toml"
    path.write_text('max-rooms = 7\nlog_names = false\norigins = ["https://a.example"]\n'
                    'tick-hz = 10\n')
    assert effective([], {}).max_rooms == MAX_ROOMS
    assert effective(["--config", str(path)], {}).max_rooms == 7
    assert effective(["--config", str(path)], {"EMOLINK_MAX_ROOMS": "8"}).max_rooms == 8
    cfg = effective(["--config", str(path), "--max-rooms", "9"], {"EMOLINK_MAX_ROOMS": "8"})
    assert cfg.max_rooms == 9
    assert cfg.log_names is False and cfg.origins == ["https://a.example"] and cfg.tick_hz == 10.0
    # The file can also come from the environment; a bool flag takes a word or stands alone.
    cfg = effective(["--log-names", "on", "--forward-each"], {"EMOLINK_CONFIG": str(path)})
    assert cfg.max_rooms == 7 and cfg.log_names is True and cfg.forward_each is True
    # EMOLINK_SECRET, the secret's variable from before, is the generated one too.
    assert effective([], {"EMOLINK_SECRET": SECRET}).secret == SECRET


def test_every_field_is_an_option_with_a_flag() -> None:
    names = {s.name for s in specs(HubConfig)}
    assert names == set(HubConfig.__dataclass_fields__)
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    hub = sub.choices["hub"]  # type: ignore[index]
    flags = {o for a in hub._actions for o in a.option_strings}
    assert {s.flag for s in specs(HubConfig)} <= flags


@pytest.mark.parametrize("text, env, why", [
    ("max-rooms = 0\n", {}, "max-rooms: expected a positive number"),
    ("no-such-option = 1\n", {}, "unknown option 'no-such-option'"),
    ("port = 70000\n", {}, "expected a port number"),
    ("", {"EMOLINK_LOG_FORMAT": "xml"}, "EMOLINK_LOG_FORMAT: log-format: expected one of"),
    ("max-rooms = true\n", {}, "expected a positive number"),
])
def test_bad_values_say_where(tmp_path: Path, text: str, env: dict[str, str], why: str) -> None:
    path = tmp_path / "hub.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=why):
        resolve(HubConfig, {}, env, str(path))


def emolink(*argv: str, env: dict[str, str] | None = None,
            timeout: float = 30) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "emolink", *argv], capture_output=True,
                          text=True, timeout=timeout, env={**os.environ, **(env or {})})


def test_print_config_masks_secrets_and_names_sources(tmp_path: Path) -> None:
    path = tmp_path / "hub.toml"
    path.write_text(f'metrics-token = "tok-tok-tok"\nmax-rooms = 7\nsecret = "{SECRET}"\n')
    out = emolink("hub", "--config", str(path), "--print-config", "--max-rooms", "9",
                  env={"EMOLINK_STALE_AFTER": "20"})
    assert out.returncode == 0, out.stderr
    assert SECRET not in out.stdout and "tok-tok-tok" not in out.stdout
    lines = {ln.split(" = ")[0]: ln for ln in out.stdout.splitlines() if " = " in ln}
    assert f'"{MASK}"' in lines["secret"] and f'"{MASK}"' in lines["metrics-token"]
    assert lines["max-rooms"].split("#")[0].strip() == "max-rooms = 9"
    assert lines["max-rooms"].endswith("# flag") and lines["stale-after"].endswith("# env")
    assert lines["secret"].endswith("# file") and lines["port"].endswith("# default")
    bad = emolink("hub", "--print-config", env={"EMOLINK_MAX_ROOMS": "-3"})
    assert bad.returncode == 2 and "EMOLINK_MAX_ROOMS" in bad.stderr


def test_json_logs_parse_line_by_line_and_sigterm_drains() -> None:
    """A real ``emolink hub`` with JSON logs and names off: a sender joins; SIGTERM drains it
    (1012), the sender reconnects at once (and is refused: the hub is draining), the hub exits."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "emolink", "hub", "--port", "0", "--log-format", "json",
         "--log-names", "off", "--drain-seconds", "1"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        url = next(w for w in line.split() if w.startswith("ws://"))

        async def main() -> int:
            async with Sender(url, "class-7b", "Aiko") as s:
                await s.wait_connected()
                s.set_point(0.5, 0.5)
                await asyncio.sleep(0.3)
                proc.send_signal(signal.SIGTERM)
                for _ in range(300):                    # at most 3 s
                    if s.restarts:
                        break
                    await asyncio.sleep(0.01)
                return s.restarts
        restarts = asyncio.run(asyncio.wait_for(main(), 20))
        assert restarts == 1
        assert proc.wait(timeout=15) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5)
    assert proc.stderr is not None
    lines = [ln for ln in proc.stderr.read().splitlines() if ln.strip()]
    records = [json.loads(ln) for ln in lines]           # every line is one JSON object
    assert records and all({"time", "level", "event", "room", "id", "reason"} <= r.keys()
                           for r in records)
    events = [r["event"] for r in records]
    for want in ("join", "drain", "leave", "drained", "shutdown"):
        assert want in events, (want, events)
    join = records[events.index("join")]
    assert join["room"] == "class-7b" and join["id"] == 1 and "name" not in join
    assert not any("Aiko" in ln for ln in lines)          # --log-names off
    assert not any("0.5" in json.dumps(r.get("message")) for r in records)  # no points
