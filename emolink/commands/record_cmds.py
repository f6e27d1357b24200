"""``emolink record``, ``emolink replay`` and ``emolink report``."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import AuthError, EmolinkError
from .args import SubParsers, add_command, positive_float
from .wire_cmds import add_client_options, add_where, client_ssl

if TYPE_CHECKING:
    from ..record.timeline import Timeline

PROGRESS_S = 10.0
REPLAY_TOKEN_MARGIN_S = 600.0       # replay tokens outlive the replay by this much


def register(sub: SubParsers) -> None:
    p = add_command(sub, "record", "record a room's frames to an MCAP file", run_record)
    add_where(p, name=False)
    p.add_argument("--out", required=True, help="MCAP file to write (e.g. class.mcap)")
    p.add_argument("--seconds", type=positive_float, default=None,
                   help="stop after this long (default: until Ctrl-C or SIGTERM)")
    p.add_argument("--anonymise", action="store_true",
                   help="write pseudonyms (P001, P002, ...) instead of names")
    add_client_options(p)

    p = add_command(sub, "replay", "play a recording into a room as its participants",
                    run_replay)
    p.add_argument("recording", help="an MCAP file written by emolink record")
    add_where(p, name=False)
    p.add_argument("--speed", type=positive_float, default=1.0, help="time factor (default 1)")
    p.add_argument("--from", dest="from_", default=None, metavar="TIME",
                   help="start this far into the recording: 90, 1:30 or 1:02:03")
    p.add_argument("--to", default=None, metavar="TIME",
                   help="stop this far into the recording (same forms)")
    p.add_argument("--linger", type=float, default=2.0,
                   help="seconds the last participants stay at the end (default 2)")
    add_client_options(p)
    p.epilog = ("On a private hub, set EMOLINK_SECRET (the hub's secret) and replay mints one "
                "sender token per participant; --token suits a recording of one participant.")

    p = add_command(sub, "report", "draw a recording's mood over time (PNG, and HTML)",
                    run_report)
    p.add_argument("recording", help="an MCAP file written by emolink record")
    p.add_argument("--out", required=True,
                   help="PNG (or .pdf/.svg) to write; .html: both; a .csv of the table beside")
    p.add_argument("--teach", default=None,
                   help="teaching set naming the regions (default: paper, or ekman3d for 3-D)")
    p.add_argument("--alert", action="append", default=[], metavar="REGION[:SHARE[:SECONDS]]",
                   help="an alert rule to mark (default: sadness at twice chance for 60 s, "
                        "sadness:0.4:60 on the paper's map); repeatable")
    p.add_argument("--anonymise", action="store_true", help="pseudonyms instead of names")


async def _record(args: argparse.Namespace) -> int:
    from ..record.recorder import Recorder

    rec = Recorder(args.url, args.room, args.out, token=args.token, anonymise=args.anonymise,
                   ssl=client_ssl(args))
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    rec.start()
    t0 = time.monotonic()
    try:
        while not stop.is_set():
            left = None if args.seconds is None else args.seconds - (time.monotonic() - t0)
            if left is not None and left <= 0:
                break
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), min(PROGRESS_S, left or PROGRESS_S))
            state = "connected" if rec.connected.is_set() else "connecting..."
            print(f"recording {args.room}: {rec.frames} frames, {len(rec.table)} participants, "
                  f"{state}", file=sys.stderr, flush=True)
    finally:
        await rec.close()
    size = Path(args.out).stat().st_size
    print(f"wrote {args.out}: {rec.frames} frames, {len(rec.epochs)} connection(s), "
          f"{size / 1e6:.2f} MB")
    return 0 if rec.frames else 1


def run_record(args: argparse.Namespace) -> int:
    from ..aio import run

    return run(_record(args))


def run_replay(args: argparse.Namespace) -> int:
    from ..aio import run
    from ..record.mcapio import read_recording
    from ..record.replay import replay
    from ..record.timeline import build_timeline, parse_offset, window

    tl = build_timeline(read_recording(args.recording))
    if not tl.names:
        raise EmolinkError(f"{args.recording}: no participants recorded")
    try:
        tl = window(tl, parse_offset(args.from_) if args.from_ else 0.0,
                    parse_offset(args.to) if args.to else None)
    except ValueError as exc:
        raise EmolinkError(str(exc)) from None
    token_for = replay_tokens(tl, args)
    print(f"replaying {len(tl.names)} participants, {len(tl.t)} points at {args.speed:g}x ...",
          file=sys.stderr, flush=True)
    rep = run(replay(tl, args.url, args.room, args.speed, token=args.token,
                     ssl=client_ssl(args), linger_s=max(0.0, args.linger),
                     token_for=token_for))
    print(f"replayed {rep.participants} participants, {rep.points} points in "
          f"{rep.seconds:.1f} s")
    return 0


def replay_tokens(tl: Timeline, args: argparse.Namespace) -> Callable[[str], str] | None:
    """One sender token per replayed participant, minted with ``EMOLINK_SECRET`` (valid for
    the replay's length and a margin); None for an open hub. A single ``--token`` is one seat,
    so it may stand only for a recording of one participant."""
    import os

    import numpy as np

    from ..hub.auth import SECRET_ENV, mint_token

    secret = os.environ.get(SECRET_ENV)
    names = set(tl.names)
    if not secret:
        if args.token and len(names) > 1:
            raise EmolinkError(f"--token is one seat, and this recording has {len(names)} "
                               f"participants: set {SECRET_ENV} to the hub's secret so replay "
                               "mints a token for each")
        return None
    span = float(np.nanmax(tl.t) - np.nanmin(tl.joined)) if len(tl.t) else 0.0
    ttl = span / args.speed + max(0.0, args.linger) + REPLAY_TOKEN_MARGIN_S
    try:
        tokens = {n: mint_token(secret, args.room, n, "sender", ttl=ttl) for n in names}
    except AuthError as exc:
        raise EmolinkError(f"cannot mint replay tokens: {exc}") from None
    return tokens.__getitem__


def run_report(args: argparse.Namespace) -> int:
    from ..model import load_teaching
    from ..mood import Regions, parse_rule
    from ..mood.alerts import default_rule
    from ..record.mcapio import read_recording
    from ..record.report import report_data, write_csv, write_html
    from ..record.reportplot import render
    from ..record.timeline import build_timeline

    rec = read_recording(args.recording)
    tl = build_timeline(rec)
    if not tl.samples:
        raise EmolinkError(f"{args.recording}: no frames recorded")
    regions = Regions.from_teaching(load_teaching(
        args.teach or ("paper" if tl.dims == 2 else "ekman3d")))
    try:
        default = default_rule(regions.labels)
        rules = tuple(parse_rule(a) for a in args.alert) if args.alert else \
            ((default,) if default is not None else ())
        for r in rules:
            regions.index(r.region)
    except ValueError as exc:
        raise EmolinkError(str(exc)) from None
    data = report_data(tl, regions, rules, anonymise=args.anonymise)
    out = Path(args.out)
    png = out.with_suffix(".png") if out.suffix == ".html" else out
    # An anonymised report names no room either: a class's room is often its name.
    title = "room (anonymised)" if args.anonymise else f"room {rec.metadata.get('room', '?')}"
    render(data, png, title)
    wrote = [str(png)]
    if out.suffix == ".html":
        write_html(data, png, out, title)
        wrote.append(str(out))
    csv = out.with_suffix(".csv")
    write_csv(data, csv)
    wrote.append(str(csv))
    cut = "" if rec.complete else " (the file was cut short; read up to its last chunk)"
    print(f"{len(tl.names)} participants, {data.t[-1] / 60:.1f} min, {len(data.alerts)} "
          f"alert(s){cut}; wrote {', '.join(wrote)}")
    return 0
