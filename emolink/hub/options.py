"""The hub's options, generated from one table: the fields of ``HubConfig``.

Each field is declared once with ``option(default, help, ...)``; from that one line come the
command-line flag (``max_rooms`` -> ``--max-rooms``), its help text with the default, the key in
a configuration file (``max-rooms = 500``, TOML), the environment variable (``EMOLINK_MAX_ROOMS``)
and its line in ``--print-config``. A new field (a cluster's ``redis``, say) needs nothing else.

Precedence, lowest first: the default, the configuration file, the environment, the command line.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import re
import tomllib
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

from ..errors import EmolinkError

ENV_PREFIX = "EMOLINK_"
CONFIG_ENV = "EMOLINK_CONFIG"    # the configuration file, when --config is not given
MAX_NUMBER = 1e9                 # numbers are finite and at most this (no inf, no 1e308)
MASK = "********"                # how --print-config shows a secret that is set
TRUE_WORDS = frozenset({"on", "true", "yes", "1"})
FALSE_WORDS = frozenset({"off", "false", "no", "0"})
# An origin as CSP's frame-ancestors takes it: scheme://host[:port], the host possibly
# "*.example.org" or an IPv6 literal in brackets; no path, no trailing slash.
ORIGIN = re.compile(r"https?://(?:(?:\*\.)?[a-z0-9-]+(?:\.[a-z0-9-]+)*|\[[0-9a-f:.]+\])"
                    r"(?::[0-9]{1,5})?\Z")

Source = str                      # "default", "file", "env" or "flag"


class ConfigError(EmolinkError):
    """A configuration value or file that cannot be used; the message says which and why."""


def option(default: Any, help: str, *, check: str | tuple[str, ...] | None = None,
           secret: bool = False, metavar: str | None = None) -> Any:
    """A ``HubConfig`` field that is also a flag, a config key and an environment variable.

    ``check``: "positive", "nonneg", "port" (0..65535), "host:port", "redis-url", "origins" (a
    list of origins, as ``ORIGIN``) or a tuple of allowed words; ``secret`` values are masked
    by ``--print-config`` (and so are credentials inside any URL)."""
    meta = {"help": help, "check": check, "secret": secret, "metavar": metavar}
    return dataclasses.field(default=default, metadata={"option": meta})


@dataclass(frozen=True)
class Spec:
    """One option as read from its field: name, parsed type and how to show it."""

    name: str                     # the field name, e.g. "max_rooms"
    kind: str                     # "int", "float", "str", "bool" or "list"
    optional: bool                # None is a valid value (no default)
    default: Any
    help: str
    check: str | tuple[str, ...] | None
    secret: bool
    metavar: str | None

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")

    @property
    def key(self) -> str:
        return self.name.replace("_", "-")

    @property
    def env(self) -> str:
        return ENV_PREFIX + self.name.upper()

    def parse(self, value: Any) -> Any:
        """A value from a flag, the environment (strings) or TOML (native types), checked."""
        if isinstance(value, str) and self.optional and value.strip().lower() in ("", "none"):
            if self.secret or self.kind == "list":
                # An empty secret or allowlist must not quietly turn a private hub open, or its
                # Origin check off (a deploy template with an unset variable): leaving the
                # option out is the way to say "none".
                raise ConfigError(f"{self.key}: empty; leave it unset for none")
            return None
        try:
            out = _convert(self.kind, value)
        except (TypeError, ValueError):
            raise ConfigError(f"{self.key}: expected {_describe(self)}, "
                              f"got {_shown(value)}") from None
        if self.kind == "list" and not out:
            raise ConfigError(f"{self.key}: empty; leave it unset for none")
        _check(self, out)
        return out


def _convert(kind: str, value: Any) -> Any:
    if kind == "bool":
        if isinstance(value, bool):
            return value
        word = str(value).strip().lower()
        if word in TRUE_WORDS:
            return True
        if word in FALSE_WORDS:
            return False
        raise ValueError(value)
    if kind == "list":
        if isinstance(value, list) and all(isinstance(v, str) for v in value):
            return list(value)
        if isinstance(value, str):
            return [v.strip() for v in value.split(",") if v.strip()]
        raise TypeError(value)
    if isinstance(value, bool):
        raise TypeError(value)              # TOML's true is not a number
    if kind == "int":
        if isinstance(value, float):
            raise TypeError(value)
        return int(value)
    if kind == "float":
        return float(value)
    if not isinstance(value, str):
        raise TypeError(value)
    return value


def _check(spec: Spec, value: Any) -> None:
    check = spec.check
    if value is None or check is None:
        return
    if isinstance(check, tuple):
        ok = value in check
    elif check == "positive":
        ok = math.isfinite(value) and 0 < value <= MAX_NUMBER
    elif check == "nonneg":
        ok = math.isfinite(value) and 0 <= value <= MAX_NUMBER
    elif check == "port":
        ok = 0 <= value <= 65535
    elif check == "host:port":
        ok = _host_port_ok(value)
    elif check == "redis-url":
        ok = _redis_url_ok(value)
    elif check == "origins":
        ok = all(ORIGIN.match(v) for v in value)
    else:
        raise AssertionError(f"unknown check {check!r}")
    if not ok:
        raise ConfigError(f"{spec.key}: expected {_describe(spec)}, got {_shown(value)}")


_HOST = re.compile(r"[A-Za-z0-9.:\-]*")     # a name, IPv4, bare IPv6 (the port is after the last :)


def _host_port_ok(value: str) -> bool:
    host, sep, port = value.rpartition(":")
    return (bool(sep) and port.isascii() and port.isdigit() and int(port) <= 65535
            and _HOST.fullmatch(host) is not None)


def _redis_url_ok(value: str) -> bool:
    """A URL redis understands: redis:// or rediss:// with a host, a port in range and a numeric
    database, unix:// with a path, or redis+cluster:// with HOST:PORT seeds."""
    scheme, sep, rest = value.partition("://")
    if sep and scheme in ("redis+cluster", "rediss+cluster"):   # seeds: HOST:PORT[,HOST:PORT...]
        seeds = rest.split("/", 1)[0].split("?", 1)[0].rpartition("@")[2]
        return all(_host_port_ok(seed) for seed in seeds.split(","))
    try:
        url = urlsplit(value)
        url.port                            # noqa: B018 - raises on a port out of range
    except ValueError:
        return False
    if url.scheme == "unix":
        return bool(url.path)
    db = url.path.lstrip("/")
    return (url.scheme in ("redis", "rediss") and bool(url.hostname)
            and (not db or db.isascii() and db.isdigit()))


_SECRET_QUERY = re.compile(r"(?i)((?:^|&)[^=&]*(?:pass|token|secret|key|auth)[^=&]*=)[^&]*")


def mask_credentials(text: str) -> str:
    """``text`` with any URL's password (or bare user info) and secret-looking query values
    masked: ``redis://:hunter2@db/0`` -> ``redis://:********@db/0``."""
    if "://" not in text:
        return text
    scheme, _, rest = text.partition("://")
    netloc, slash, tail = rest.partition("/")
    if "@" in netloc:
        userinfo, _, hostport = netloc.rpartition("@")
        user, colon, _ = userinfo.partition(":")
        netloc = f"{user}:{MASK}@{hostport}" if colon else f"{MASK}@{hostport}"
    path, qmark, query = tail.partition("?")
    if qmark:
        query = _SECRET_QUERY.sub(lambda m: m.group(1) + MASK, query)
    return f"{scheme}://{netloc}{slash}{path}{qmark}{query}"


def _shown(value: Any) -> str:
    """A value for an error message, with credentials masked."""
    return repr(mask_credentials(value)) if isinstance(value, str) else repr(value)


def _describe(spec: Spec) -> str:
    if isinstance(spec.check, tuple):
        return "one of " + ", ".join(spec.check)
    words = {"positive": f"a positive number up to {MAX_NUMBER:g}",
             "nonneg": f"a number from 0 to {MAX_NUMBER:g}",
             "port": "a port number 0..65535",
             "host:port": "HOST:PORT with a port number 0..65535",
             "redis-url": "a redis://HOST:PORT/DB URL (or rediss://, unix://PATH, or "
                          "redis+cluster://HOST:PORT[,HOST:PORT...])",
             "origins": "origins such as https://chat.example.org (scheme://host[:port], "
                        "no path)"}
    if spec.check in words:
        return words[spec.check]
    return {"bool": "on or off", "list": "a comma-separated list", "int": "an integer",
            "float": "a number"}.get(spec.kind, "a string")


def specs(cls: type[Any]) -> list[Spec]:
    """The options of a dataclass made with ``option()``, in field order."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        meta = f.metadata.get("option")
        if meta is None:
            continue
        kind, optional = _kind(hints[f.name])
        out.append(Spec(f.name, kind, optional, f.default, meta["help"], meta["check"],
                        meta["secret"], meta["metavar"]))
    return out


def _kind(hint: Any) -> tuple[str, bool]:
    args = typing.get_args(hint)
    optional = type(None) in args
    if optional:
        (hint,) = [a for a in args if a is not type(None)]
    if typing.get_origin(hint) is list:
        return "list", optional
    names = {bool: "bool", int: "int", float: "float", str: "str"}
    return names[hint], optional


# -- the command line ----------------------------------------------------------------------------

def add_arguments(parser: argparse.ArgumentParser, cls: type[Any]) -> None:
    """One flag per option. Flags not given are absent from the namespace (so the file and the
    environment can supply them); a bool flag alone means on (``--forward-each``), or takes a
    word (``--log-names off``)."""
    for spec in specs(cls):
        def parse(text: str, spec: Spec = spec) -> Any:
            try:
                return spec.parse(text)
            except ConfigError as exc:
                raise argparse.ArgumentTypeError(str(exc)) from None
        parse.__name__ = spec.kind
        shown = "set" if spec.secret and spec.default else spec.default
        default = "" if spec.default is None else f" (default {_show(shown)})"
        kw: dict[str, Any] = {"type": parse, "dest": spec.name, "default": argparse.SUPPRESS,
                              "help": f"{spec.help}{default}; config {spec.key}, env {spec.env}"}
        if spec.kind == "bool":
            kw.update(nargs="?", const=True, metavar="on|off")
        elif isinstance(spec.check, tuple):
            kw["metavar"] = "{" + ",".join(spec.check) + "}"
        elif spec.metavar:
            kw["metavar"] = spec.metavar
        else:
            kw["metavar"] = "N" if spec.kind in ("int", "float") else spec.name.upper()
        parser.add_argument(spec.flag, **kw)


def _show(value: Any) -> str:
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, list):
        return ",".join(value)
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


# -- files, the environment, and the result ------------------------------------------------------

def load_file(path: str, cls: type[Any]) -> dict[str, Any]:
    """The options in a TOML file (keys as the flags without dashes: ``max-rooms = 500``;
    underscores work too). An unknown key or a bad value is a ConfigError."""
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    by_key = {s.key: s for s in specs(cls)}
    out = {}
    for key, value in data.items():
        spec = by_key.get(key.replace("_", "-"))
        if spec is None:
            raise ConfigError(f"{path}: unknown option {key!r}")
        try:
            out[spec.name] = spec.parse(value)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None
    return out


def from_env(env: Mapping[str, str], cls: type[Any]) -> dict[str, Any]:
    """The options set as ``EMOLINK_<NAME>`` variables."""
    out = {}
    for spec in specs(cls):
        if spec.env in env:
            try:
                out[spec.name] = spec.parse(env[spec.env])
            except ConfigError as exc:
                raise ConfigError(f"{spec.env}: {exc}") from None
    return out


@dataclass
class Resolved:
    """The effective values, and where each came from."""

    values: dict[str, Any]
    sources: dict[str, Source]


def resolve(cls: type[Any], flags: Mapping[str, Any], env: Mapping[str, str] | None = None,
            path: str | None = None) -> Resolved:
    """Defaults, then the file at ``path`` (or ``$EMOLINK_CONFIG``), then the environment, then
    the flags given (a namespace's ``vars()``: only options actually on the command line)."""
    env = os.environ if env is None else env
    path = path or env.get(CONFIG_ENV) or None
    values = {s.name: s.default for s in specs(cls)}
    sources = dict.fromkeys(values, "default")
    layers: list[tuple[Source, Mapping[str, Any]]] = [
        ("file", load_file(path, cls) if path else {}), ("env", from_env(env, cls)),
        ("flag", {k: v for k, v in flags.items() if k in values})]
    for source, layer in layers:
        for name, value in layer.items():
            values[name], sources[name] = value, source
    return Resolved(values, sources)


def render(cls: type[Any], resolved: Resolved) -> str:
    """The effective configuration as a TOML file (secrets masked), each line with its source."""
    lines = []
    for spec in specs(cls):
        value = resolved.values[spec.name]
        source = resolved.sources[spec.name]
        if value is None:
            lines.append(f"# {spec.key} =  (not set)")
            continue
        if spec.secret:
            text = f'"{MASK}"'
        elif isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, list):
            text = "[" + ", ".join(_quote(mask_credentials(v)) for v in value) + "]"
        elif isinstance(value, str):
            text = _quote(mask_credentials(value))
        else:
            text = repr(value)
        lines.append(f"{spec.key} = {text}".ljust(40) + f"  # {source}")
    return "\n".join(lines) + "\n"


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'
