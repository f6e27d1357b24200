"""``emolink hub``, ``emolink send`` and ``emolink simulate``."""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import os
import ssl
import sys
import time
from typing import Any

from .. import aio
from ..cli import point_arg, positive_float, positive_int
from ..hub.auth import DEFAULT_TTL_S, ROLES, SECRET_ENV, check_secret, mint_token
from ..hub.config import (
    DEFAULT_HOST,
    DEFAULT_PORT,
    DEFAULT_TICK_HZ,
    JOIN_DEADLINE_S,
    MAX_CONNECTIONS,
    MAX_ROOMS,
    PING_INTERVAL_S,
    PING_TIMEOUT_S,
    HubConfig,
)
from ..hub.limits import POINT_RATE_HZ
from ..hub.room import MAX_PARTICIPANTS
from ..hub.server import Hub
from ..sender.client import DEFAULT_RATE_HZ, Sender
from ..sender.motion import Wander, load_path
from ..web.links import DEFAULT_HUB_URL, join_url
from .model_cmds import load_model


def register(sub: argparse._SubParsersAction[Any]) -> None:
    p = sub.add_parser("hub", help="run a hub")
    p.add_argument("--host", default=DEFAULT_HOST, help=f"default {DEFAULT_HOST}")
    p.add_argument("--port", type=int, default=DEFAULT_PORT,
                   help=f"default {DEFAULT_PORT}; 0 picks a free port")
    p.add_argument("--tick-hz", type=positive_float, default=DEFAULT_TICK_HZ,
                   help=f"frames per second to each viewer (default {DEFAULT_TICK_HZ:g})")
    p.add_argument("--model", default=None,
                   help="weights file the rooms run (default: the paper's model)")
    p.add_argument("--quiet", action="store_true", help="log warnings only")
    p.add_argument("--secret", default=None,
                   help=f"make rooms private: connections need a token signed with this "
                        f"(or set {SECRET_ENV})")
    p.add_argument("--origins", default=None, metavar="URL[,URL...]",
                   help="allowed Origin headers (browsers); others get 403")
    p.add_argument("--certfile", default=None, help="TLS certificate (PEM): serve wss://")
    p.add_argument("--keyfile", default=None, help="TLS private key (PEM)")
    p.add_argument("--max-connections", type=positive_int, default=MAX_CONNECTIONS,
                   help=f"default {MAX_CONNECTIONS}; over it: HTTP 503")
    p.add_argument("--max-rooms", type=positive_int, default=MAX_ROOMS,
                   help=f"default {MAX_ROOMS}")
    p.add_argument("--max-participants", type=positive_int, default=MAX_PARTICIPANTS,
                   help=f"senders per room, default {MAX_PARTICIPANTS}")
    p.add_argument("--point-rate", type=positive_float, default=POINT_RATE_HZ,
                   help=f"points/s per connection before excess is counted, "
                        f"default {POINT_RATE_HZ:g}")
    p.add_argument("--join-deadline", type=positive_float, default=JOIN_DEADLINE_S,
                   help=f"seconds to send HELLO, default {JOIN_DEADLINE_S:g}")
    p.add_argument("--ping-interval", type=positive_float, default=PING_INTERVAL_S,
                   help=f"keepalive ping every N s, default {PING_INTERVAL_S:g}")
    p.add_argument("--ping-timeout", type=positive_float, default=PING_TIMEOUT_S,
                   help=f"drop a peer silent this long after a ping, default {PING_TIMEOUT_S:g}")
    p.add_argument("--stats-interval", type=positive_float, default=10.0,
                   help="seconds between stats log lines (default 10)")
    p.add_argument("--forward-each", action="store_true",
                   help="benchmark mode: forward every point at once instead of per tick")
    add_cluster_options(p)
    p.set_defaults(run=run_hub)

    p = sub.add_parser("send", help="send one participant's point to a room")
    p.add_argument("--url", required=True)
    p.add_argument("--room", required=True)
    p.add_argument("--name", required=True)
    how = p.add_mutually_exclusive_group(required=True)
    how.add_argument("--point", type=point_arg, metavar="X,Y[,Z]", help="send once, then stay")
    how.add_argument("--path", metavar="FILE.csv", help="timed points: rows of t,x,y[,z]")
    how.add_argument("--wander", action="store_true", help="a smooth walk through the emotions")
    p.add_argument("--rate", type=positive_float, default=DEFAULT_RATE_HZ,
                   help=f"most updates per second (default {DEFAULT_RATE_HZ:g})")
    p.add_argument("--seconds", type=positive_float, default=None,
                   help="stop after this long (default: run until interrupted, or the path ends)")
    p.add_argument("--seed", type=int, default=0, help="seed of --wander")
    add_client_options(p)
    p.set_defaults(run=run_send)

    p = sub.add_parser("token", help="mint a token for a private room (hub --secret)")
    p.add_argument("--room", required=True)
    p.add_argument("--name", required=True)
    p.add_argument("--role", required=True, choices=sorted(ROLES))
    p.add_argument("--ttl", type=positive_float, default=DEFAULT_TTL_S,
                   help=f"seconds it stays valid, default {DEFAULT_TTL_S}")
    p.add_argument("--secret", default=None, help=f"the hub's secret (or set {SECRET_ENV})")
    p.add_argument("--link", action="store_true",
                   help="print a browser link with the token (the map for a sender, the grid "
                        "for a viewer or host) instead of the bare token")
    p.add_argument("--hub-url", default=DEFAULT_HUB_URL,
                   help=f"the hub's address for --link (default {DEFAULT_HUB_URL})")
    p.set_defaults(run=run_token)

    p = sub.add_parser("simulate", help="senders and receivers on loopback, with a report")
    p.add_argument("--senders", type=positive_int, default=20)
    p.add_argument("--receivers", type=positive_int, default=2)
    p.add_argument("--rate", type=positive_float, default=DEFAULT_RATE_HZ)
    p.add_argument("--seconds", type=positive_float, default=5.0)
    p.add_argument("--url", default=None, help="use this hub instead of starting one")
    p.add_argument("--room", default="sim")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--hubs", type=positive_int, default=1,
                   help="hub processes sharing the room through --redis (default 1)")
    p.add_argument("--redis", default=None, metavar="redis://HOST:PORT/DB",
                   help="run the hubs as a cluster on this Redis; receivers on another hub")
    p.set_defaults(run=run_simulate)


def add_cluster_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--redis", default=None, metavar="redis://HOST:PORT/DB",
                   help="join a cluster: rooms are shared with every hub on this Redis")
    p.add_argument("--workers", type=positive_int, default=1,
                   help="hub processes on this port, one per core (needs --redis; default 1)")
    p.add_argument("--reuse-port", action="store_true", help=argparse.SUPPRESS)


def run_workers(args: argparse.Namespace) -> int:
    """``--workers N``: the supervisor passes every other option on to each worker."""
    from ..hub.cluster.workers import supervise

    if args.redis is None:
        print("emolink hub: error: --workers needs --redis", file=sys.stderr)
        return 2
    argv = sys.argv[sys.argv.index("hub") + 1:]
    argv = strip_options(argv, {"--host", "--port", "--workers"})
    return aio.run(supervise(argv, args.host, args.port, args.workers))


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


def client_ssl(args: argparse.Namespace) -> ssl.SSLContext | None:
    if not getattr(args, "cafile", None):
        return None
    return ssl.create_default_context(cafile=args.cafile)


def run_token(args: argparse.Namespace) -> int:
    secret = args.secret or os.environ.get(SECRET_ENV)
    if not secret:
        print(f"emolink token: error: give --secret or set {SECRET_ENV}", file=sys.stderr)
        return 2
    token = mint_token(secret, args.room, args.name, args.role, args.ttl)
    if args.link:
        try:
            print(join_url(args.hub_url, args.room, args.name, args.role, token))
        except ValueError as exc:
            print(f"emolink token: error: {exc}", file=sys.stderr)
            return 2
        return 0
    print(token)
    return 0


def setup_logging(quiet: bool = False) -> None:
    logging.basicConfig(level=logging.WARNING if quiet else logging.INFO,
                        format="%(asctime)s %(name)s %(message)s", stream=sys.stderr)


def run_hub(args: argparse.Namespace) -> int:
    setup_logging(args.quiet)
    if args.workers > 1:
        return run_workers(args)
    model = load_model(args.model)
    secret = args.secret or os.environ.get(SECRET_ENV) or None
    if secret is not None:
        check_secret(secret)
    if bool(args.certfile) != bool(args.keyfile):
        print("emolink hub: error: --certfile and --keyfile go together", file=sys.stderr)
        return 2
    config = HubConfig(
        host=args.host, port=args.port, tick_hz=args.tick_hz, forward_each=args.forward_each,
        stats_interval=args.stats_interval, secret=secret,
        origins=args.origins.split(",") if args.origins else None,
        certfile=args.certfile, keyfile=args.keyfile, max_connections=args.max_connections,
        max_rooms=args.max_rooms, max_participants=args.max_participants,
        point_rate=args.point_rate, join_deadline=args.join_deadline,
        ping_interval=args.ping_interval, ping_timeout=args.ping_timeout,
        redis_url=args.redis, reuse_port=args.reuse_port)
    hub = Hub(config, model)
    try:
        aio.run(hub.serve_forever())
    except ssl.SSLError as exc:
        print(f"emolink hub: cannot use the TLS certificate: {exc.reason}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"emolink hub: cannot listen on {args.host}:{args.port}: {exc.strerror}",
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
        except TimeoutError:
            why = f": {sender.last_error.text}" if sender.last_error else ""
            print(f"emolink send: cannot join {args.url}{why}", file=sys.stderr)
            return 1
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
    setup_logging(quiet=True)
    if args.path:
        load_path(args.path)        # fail fast on a bad file, before connecting
    return aio.run(_send(args))


def run_simulate(args: argparse.Namespace) -> int:
    from ..simulate import SimConfig, simulate

    setup_logging(quiet=True)
    cfg = SimConfig(senders=args.senders, receivers=args.receivers, rate=args.rate,
                    seconds=args.seconds, url=args.url, room=args.room, hubs=args.hubs,
                    redis=args.redis)
    report = aio.run(simulate(cfg, progress=not args.json))
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        for k, v in report.items():
            print(f"{k:<34} {v}")
    return 0 if report["convergence"] == 1.0 else 1
