"""``emolink hub``, ``emolink send`` and ``emolink simulate``."""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import json
import logging
import os
import random
import ssl
import sys
import time

from .. import aio
from ..errors import EmolinkError
from ..hub.auth import check_secret
from ..hub.config import HubConfig
from ..hub.logs import setup_hub_logging
from ..hub.options import CONFIG_ENV, ConfigError, add_arguments, render, resolve
from ..hub.server import Hub, check_config
from ..reconnect import CONNECT_TIMEOUT_S, RefusedError
from ..sender.client import DEFAULT_RATE_HZ, Sender
from ..sender.motion import Wander, load_path
from .args import (
    SubParsers,
    add_command,
    check_readable,
    point_arg,
    positive_float,
    positive_int,
)
from .model_cmds import load_model

URL_HELP = "the hub's address, ws://HOST:PORT or wss://HOST:PORT"
ROOM_HELP = "the room's name (anyone who names it joins it, unless the hub is private)"
NAME_HELP = "the name the room shows under your face"
PROBE_TIMEOUT_S = 5.0


def register(sub: SubParsers) -> None:
    p = add_command(sub, "hub", "run a hub that relays points between a room's members",
                    run_hub, logs="info")
    p.description = ("Run a hub. Every option can also be set in a TOML file (--config) or as "
                     "EMOLINK_<OPTION>; flags override the environment, which overrides the file.")
    p.add_argument("--config", default=None, metavar="FILE.toml",
                   help=f"configuration file: option = value, names as the flags "
                        f"(or set {CONFIG_ENV})")
    p.add_argument("--print-config", action="store_true",
                   help="print the effective configuration (secrets masked) and exit")
    add_arguments(p, HubConfig)

    # Default "error": send says why a join failed in its own one line; -v shows the client's log.
    p = add_command(sub, "send", "join a room and send a point, a CSV path or a wander",
                    run_send, logs="error")
    add_where(p, name=True)
    how = p.add_mutually_exclusive_group(required=True)
    how.add_argument("--point", type=point_arg, metavar="X,Y[,Z]",
                     help="send once, then stay (e.g. --point -1,1 for surprise)")
    how.add_argument("--path", metavar="FILE.csv", help="timed points: rows of t,x,y[,z]")
    how.add_argument("--wander", action="store_true", help="a smooth walk through the emotions")
    p.add_argument("--rate", type=positive_float, default=DEFAULT_RATE_HZ,
                   help=f"most updates per second (default {DEFAULT_RATE_HZ:g})")
    p.add_argument("--seconds", type=positive_float, default=None,
                   help="stop after this long (default: run until interrupted, or the path ends)")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of --wander, to repeat a walk (default: random, printed)")
    add_client_options(p)

    p = add_command(sub, "simulate", "wandering senders and receivers on loopback, and a report",
                    run_simulate)
    p.add_argument("--senders", type=positive_int, default=20,
                   help="wandering participants (default 20)")
    p.add_argument("--receivers", type=positive_int, default=2,
                   help="viewers watching the room (default 2)")
    p.add_argument("--rate", type=positive_float, default=DEFAULT_RATE_HZ,
                   help=f"most points per second per sender (default {DEFAULT_RATE_HZ:g})")
    p.add_argument("--seconds", type=positive_float, default=5.0,
                   help="how long the senders wander (default 5)")
    p.add_argument("--url", default=None,
                   help="use the hub at this address instead of starting one (a private one "
                        "when EMOLINK_SECRET is set: a token is minted for each client)")
    p.add_argument("--room", default="sim", help="room to simulate in (default sim)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--hubs", type=positive_int, default=1,
                   help="hub processes sharing the room through --redis (default 1)")
    p.add_argument("--redis", default=None, metavar="URL",
                   help="run the hubs as a cluster on this Redis (redis://HOST:PORT/DB) or "
                        "Redis Cluster (redis+cluster://HOST:PORT,...); receivers on another "
                        "hub")


def add_where(p: argparse.ArgumentParser, name: bool) -> None:
    """``--url`` and ``--room`` (and ``--name``), with their help."""
    p.add_argument("--url", required=True, help=URL_HELP)
    p.add_argument("--room", required=True, help=ROOM_HELP)
    if name:
        p.add_argument("--name", required=True, help=NAME_HELP)


def run_workers(config: HubConfig) -> int:
    """``--workers N``: the supervisor passes every other option on to each worker."""
    from ..hub.cluster.workers import supervise

    if config.redis is None:
        print("emolink hub: error: --workers needs --redis", file=sys.stderr)
        return 2
    argv = sys.argv[sys.argv.index("hub") + 1:]
    argv = strip_options(argv, {"--host", "--port", "--workers"})
    return aio.run(supervise(argv, config.host, config.port, config.workers))


def strip_options(argv: list[str], names: set[str]) -> list[str]:
    """``argv`` without the options ``names`` (given as ``--x V`` or ``--x=V``)."""
    out: list[str] = []
    skip = False
    for a in argv:
        if skip:
            skip = False
        elif a in names:
            skip = True
        elif a.split("=", 1)[0] not in names:
            out.append(a)
    return out


def add_client_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--token", default=None, help="token for a private room (emolink token)")
    p.add_argument("--cafile", default=None, help="trust this CA (PEM) for a wss:// hub")


def check_url(url: str) -> None:
    """Fail with one line unless ``url`` is a ws:// or wss:// address."""
    from websockets.exceptions import InvalidURI
    from websockets.uri import parse_uri

    try:
        parse_uri(url)
    except InvalidURI:
        raise EmolinkError(f"--url {url}: expected ws://HOST:PORT or wss://HOST:PORT") from None


def client_ssl(args: argparse.Namespace) -> ssl.SSLContext | None:
    if not getattr(args, "cafile", None):
        return None
    check_readable(args.cafile, "--cafile")
    try:
        return ssl.create_default_context(cafile=args.cafile)
    except ssl.SSLError as exc:
        raise EmolinkError(f"--cafile {args.cafile}: not a PEM certificate ({exc.reason})") \
            from None


async def probe_hub(url: str, ssl: ssl.SSLContext | None = None,
                    timeout: float = PROBE_TIMEOUT_S) -> None:
    """Open and close one websocket to ``url``; raise EmolinkError saying why it failed."""
    from websockets.asyncio.client import connect
    from websockets.exceptions import InvalidHandshake, InvalidStatus

    try:
        async with connect(url, open_timeout=timeout, ssl=ssl, compression=None):
            pass
    except InvalidStatus as exc:
        raise EmolinkError(f"{url} refused the connection "
                           f"(HTTP {exc.response.status_code})") from None
    except (OSError, InvalidHandshake) as exc:
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise EmolinkError(f"cannot connect to {url}: {why}") from None
    except TimeoutError:
        raise EmolinkError(f"cannot connect to {url}: no answer in {timeout:g} s") from None


def run_hub(args: argparse.Namespace) -> int:
    fields = {f.name for f in dataclasses.fields(HubConfig)}
    flags = {k: v for k, v in vars(args).items() if k in fields}
    try:
        resolved = resolve(HubConfig, flags, os.environ, args.config)
    except ConfigError as exc:
        print(f"emolink hub: error: {exc}", file=sys.stderr)
        return 2
    if args.print_config:
        print(render(HubConfig, resolved), end="")
        return 0
    config = HubConfig(**resolved.values)
    model = load_model(config.model)
    try:
        check_config(config, model)
    except ConfigError as exc:
        print(f"emolink hub: error: {exc}", file=sys.stderr)
        return 2
    if config.workers > 1:
        return run_workers(config)
    setup_hub_logging(config.log_format, logging.getLogger().level)
    if config.secret is not None:
        check_secret(config.secret)
    if bool(config.certfile) != bool(config.keyfile):
        print("emolink hub: error: --certfile and --keyfile go together", file=sys.stderr)
        return 2
    check_readable(config.certfile, "--certfile")
    check_readable(config.keyfile, "--keyfile")
    hub = Hub(config, model)
    try:
        aio.run(hub.serve_forever())
    except ssl.SSLError as exc:
        print(f"emolink hub: cannot use the TLS certificate: {exc.reason}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"emolink hub: cannot listen on {config.host}:{config.port}: {exc.strerror}",
              file=sys.stderr)
        return 1
    return 0


async def _send(args: argparse.Namespace) -> int:
    sender = Sender(args.url, args.room, args.name, rate=args.rate, token=args.token,
                    ssl=client_ssl(args))
    deadline = None if args.seconds is None else time.monotonic() + args.seconds
    async with sender:
        try:
            await sender.wait_connected()
        except RefusedError as exc:        # permanent: the client has stopped retrying
            raise EmolinkError(f"{args.url} refused to let {args.name!r} join: {exc}") from None
        except TimeoutError:
            why = sender.reason or "no answer"
            raise EmolinkError(f"cannot join {args.url} in {CONNECT_TIMEOUT_S:g} s: {why}") \
                from None
        print(f"joined room {args.room!r} as id {sender.participant_id}", flush=True)
        t0 = time.monotonic()
        path = load_path(args.path) if args.path else None
        wander = Wander(args.seed) if args.wander else None
        while deadline is None or time.monotonic() < deadline:
            t = time.monotonic() - t0
            if args.point is not None:
                sender.set_point(*args.point)
            elif wander is not None:
                sender.set_point(*wander.at(t))
            elif path is not None:
                due = [pt for ts, pt in path if ts <= t]
                if due:
                    sender.set_point(*due[-1])
                if t > path[-1][0] and deadline is None:
                    await asyncio.sleep(2.0 / args.rate)    # let the last point go out
                    break
            await asyncio.sleep(0.02)
    print(f"sent {sender.points_sent} points", flush=True)
    return 0


def run_send(args: argparse.Namespace) -> int:
    check_url(args.url)
    if args.path:
        load_path(args.path)        # fail fast on a bad file, before connecting
    if args.wander and args.seed is None:
        # Each wanderer its own walk; the seed is printed so a walk can be repeated.
        args.seed = random.SystemRandom().randrange(1 << 31)
    if args.wander:
        print(f"wandering with --seed {args.seed}", flush=True)
    return aio.run(_send(args))


def run_simulate(args: argparse.Namespace) -> int:
    from ..simulate import SimConfig, simulate

    if args.url is not None:
        check_url(args.url)
        aio.run(probe_hub(args.url))    # one line now, not a 30 s wait and a traceback
    from ..hub.auth import SECRET_ENV

    # With --url and EMOLINK_SECRET set, the hub is taken to be private: a token per client.
    secret = os.environ.get(SECRET_ENV) if args.url is not None else None
    cfg = SimConfig(senders=args.senders, receivers=args.receivers, rate=args.rate,
                    seconds=args.seconds, url=args.url, room=args.room, hubs=args.hubs,
                    redis=args.redis, secret=secret or None)
    try:
        if cfg.redis is not None:
            from ..cluster_sim import simulate_cluster

            report = aio.run(simulate_cluster(cfg, progress=not args.json))
        else:
            report = aio.run(simulate(cfg, progress=not args.json))
    except TimeoutError:
        raise EmolinkError(f"not every client could join {cfg.url or 'the hub'} in time") \
            from None
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        for k, v in report.items():
            print(f"{k:<34} {v}")
    return 0 if report["convergence"] == 1.0 else 1
