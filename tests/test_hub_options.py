"""The hub's option values: credentials in URLs masked by --print-config, an empty allowlist
refused like an empty secret, and address and URL mistakes as one-line errors naming the option."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from emolink.hub.config import HubConfig
from emolink.hub.options import MASK, ConfigError, mask_credentials, resolve

PASSWORD = "hunter2-in-the-url"


def run_hub(*argv: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    full_env = {k: v for k, v in os.environ.items() if not k.startswith("EMOLINK_")}
    full_env.update(env or {})
    return subprocess.run([sys.executable, "-m", "emolink", "hub", *argv], capture_output=True,
                          text=True, timeout=30, env=full_env)


@pytest.mark.parametrize("url, shown", [
    (f"redis://:{PASSWORD}@db.example:6379/0", f"redis://:{MASK}@db.example:6379/0"),
    (f"redis://app:{PASSWORD}@db.example/2", f"redis://app:{MASK}@db.example/2"),
    (f"rediss://{PASSWORD}@db.example", f"rediss://{MASK}@db.example"),
    (f"redis://db.example/0?password={PASSWORD}&socket_timeout=3",
     f"redis://db.example/0?password={MASK}&socket_timeout=3"),
    ("redis://db.example:6379/0", "redis://db.example:6379/0"),
    ("https://a.example", "https://a.example"),
    ("no url at all", "no url at all"),
])
def test_credentials_in_urls_are_masked(url: str, shown: str) -> None:
    assert mask_credentials(url) == shown


def test_print_config_masks_a_redis_password_wherever_it_came_from(tmp_path: Path) -> None:
    url = f"redis://app:{PASSWORD}@127.0.0.1:6379/0"
    path = tmp_path / "hub.toml"
    path.write_text(f'redis = "{url}"\n')
    for argv, env in ((["--redis", url], {}), ([], {"EMOLINK_REDIS": url}),
                      (["--config", str(path)], {})):
        out = run_hub(*argv, "--print-config", env=env)
        assert out.returncode == 0, out.stderr
        assert PASSWORD not in out.stdout + out.stderr
        assert f'redis = "redis://app:{MASK}@127.0.0.1:6379/0"' in out.stdout


@pytest.mark.parametrize("argv, env, toml", [
    (["--origins", ""], {}, None), (["--origins", ","], {}, None),
    ([], {"EMOLINK_ORIGINS": ""}, None), ([], {"EMOLINK_ORIGINS": " "}, None),
    ([], {}, 'origins = ""\n'), ([], {}, "origins = []\n"), ([], {}, 'origins = "none"\n'),
])
def test_an_empty_origin_allowlist_is_refused_like_an_empty_secret(
        tmp_path: Path, argv: list[str], env: dict[str, str], toml: str | None) -> None:
    if toml is not None:
        path = tmp_path / "hub.toml"
        path.write_text(toml)
        argv = ["--config", str(path)]
    out = run_hub(*argv, "--print-config", env=env)
    assert out.returncode == 2 and out.stdout == ""
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "origins: empty; leave it unset for none" in lines[0]


def test_a_real_allowlist_still_works() -> None:
    values = resolve(HubConfig, {}, {"EMOLINK_ORIGINS": "https://a.example, https://b.example"}
                     ).values
    assert values["origins"] == ["https://a.example", "https://b.example"]
    assert resolve(HubConfig, {}, {}).values["origins"] is None     # unset: no allowlist


@pytest.mark.parametrize("flag, value", [
    ("--metrics-listen", "127.0.0.1:84572"),       # was port 19036 (84572 mod 65536)
    ("--metrics-listen", "nonsense"),              # was a traceback
    ("--metrics-listen", ":-1"),                   # was an error naming the hub's address
    ("--metrics-listen", "127.0.0.1:"),
    ("--metrics-listen", "127.0.0.1:９１００"),    # digits, but not ASCII ones
    ("--metrics-listen", "bad host:9100"),
    ("--redis", "notaurl"),                        # was a traceback
    ("--redis", "http://127.0.0.1:6379/0"),
    ("--redis", "redis://127.0.0.1:99999/0"),
    ("--redis", "redis://127.0.0.1:6379/zero"),
    ("--redis", "redis:///0"),
    ("--redis", "unix://"),
])
def test_bad_addresses_are_one_line_errors_naming_the_option(flag: str, value: str) -> None:
    for argv, env in (([flag, value], {}),
                      ([], {"EMOLINK_" + flag[2:].upper().replace("-", "_"): value})):
        out = run_hub(*argv, env=env)
        assert out.returncode == 2, out
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1, out.stderr
        assert f"{flag[2:]}: expected" in lines[0] and "Traceback" not in out.stderr
        assert "hub's" not in lines[0] and "cannot listen" not in lines[0]


def test_a_bad_redis_url_with_a_password_does_not_echo_it() -> None:
    out = run_hub("--redis", f"redis://:{PASSWORD}@db:99999/0")
    assert out.returncode == 2 and PASSWORD not in out.stderr and MASK in out.stderr


@pytest.mark.parametrize("name, value", [
    ("metrics_listen", "127.0.0.1:9100"), ("metrics_listen", ":0"),
    ("metrics_listen", "localhost:65535"), ("metrics_listen", "::1:9100"),
    ("redis", "redis://127.0.0.1:6379/0"), ("redis", "redis://localhost"),
    ("redis", f"rediss://app:{PASSWORD}@db.example:6380/3"), ("redis", "unix:///run/redis.sock"),
])
def test_good_addresses_pass(name: str, value: str) -> None:
    env = {"EMOLINK_" + name.upper(): value}
    assert resolve(HubConfig, {}, env).values[name] == value


def test_a_config_file_with_a_bad_port_names_the_file_and_the_option(tmp_path: Path) -> None:
    path = tmp_path / "hub.toml"
    path.write_text('metrics-listen = "0.0.0.0:70000"\n')
    with pytest.raises(ConfigError, match=r"hub.toml: metrics-listen: expected HOST:PORT"):
        resolve(HubConfig, {}, {}, str(path))
