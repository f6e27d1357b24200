"""``emolink record``, ``emolink replay`` and ``emolink report``."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import os
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import AuthError, EmolinkError, ProtocolError
from ..hub.auth import SECRET_ENV
from ..protocol.names import check_name
from .args import (
    SubParsers,
    add_class_length,
    add_command,
    check_writable,
    class_length,
    positive_float,
)
from .wire_cmds import ROOM_HELP, add_client_options, add_where, check_url, client_ssl

if TYPE_CHECKING:
    from ..record.timeline import Timeline

PROGRESS_S = 10.0                   # -v: a progress line this often
POLL_S = 0.5                        # how often the recorder looks at its state
RECORD_TTL_S = 12 * 3600.0          # the recorder's own token when it has no length
REPLAY_TOKEN_MARGIN_S = 600.0       # replay tokens outlive the replay by this much


def register(sub: SubParsers) -> None:
    p = add_command(sub, "record", "record a room's frames to an MCAP file", run_record)
    p.add_argument("--url", default=None,
                   help="the hub's address (default: the address and port emolink hub takes "
                        "from the same configuration, EMOLINK_HOST, EMOLINK_PORT, "
                        "EMOLINK_CONFIG, as emolink token --link does)")
    p.add_argument("--room", required=True, help=ROOM_HELP)
    p.add_argument("--out", required=True, help="MCAP file to write (e.g. class.mcap)")
    p.add_argument("--seconds", type=positive_float, default=None,
                   help="stop after this long (default: the class's length, else until "
                        "SIGINT or SIGTERM)")
    add_class_length(p, "the recording stops after it")
    p.add_argument("--anonymise", action="store_true",
                   help="write pseudonyms (P001, P002, ...) instead of names")
    p.add_argument("--name", default="recorder",
                   help="who records, as every participant is told: 'This class is recorded "
                        "by NAME' (default: recorder)")
    add_client_options(p)
    p.epilog = (f"On a private hub, set {SECRET_ENV} (the hub's secret) and record mints its "
                "own viewer token for as long as it records; or give --token. It says where "
                "it writes, then nothing until it stops (-v: a progress line every "
                f"{PROGRESS_S:g} s). SIGINT (Ctrl-C) or SIGTERM (kill PID; kill %N for a "
                "background job, which Ctrl-C does not reach) stops it with the file finished.")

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
    p.add_argument("--lang", default=None, metavar="LANG",
                   help="the report's language: ja, ar, en, ... (default: the locale, LANG)")


def record_url(args: argparse.Namespace) -> str:
    """``--url``, else the websocket address of the hub this machine's configuration
    describes (the one ``emolink token --link`` names)."""
    if args.url:
        check_url(args.url)
        return str(args.url)
    from .token_cmds import default_hub_url

    base = default_hub_url()
    return "wss://" + base[len("https://"):] if base.startswith("https://") \
        else "ws://" + base[len("http://"):]


def record_token(args: argparse.Namespace, seconds: float | None) -> str | None:
    """``--token``, else a viewer token minted with ``EMOLINK_SECRET`` for the recording's
    length and the teacher's slack (RECORD_TTL_S without one), else None (an open hub)."""
    from .token_cmds import TEACHER_SLACK_S, given_or_minted

    return given_or_minted(args.token, args.room, args.name, "viewer",
                           (seconds or RECORD_TTL_S) + TEACHER_SLACK_S)


def _clock(seconds: float) -> str:
    return time.strftime("%H:%M", time.localtime(time.time() + seconds))


def _length(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:g} s"
    return f"{seconds / 60:.0f} min" if seconds < 7200 else f"{seconds / 3600:.1f} h"


async def _record(args: argparse.Namespace, url: str, seconds: float | None,
                  token: str | None) -> int:
    from ..record.recorder import Recorder
    from ..record.report import people

    rec = Recorder(url, args.room, args.out, name=args.name, token=token,
                   anonymise=args.anonymise, ssl=client_ssl(args))
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    until = f"until {_clock(seconds)} (in {_length(seconds)})" if seconds else "until stopped"
    print(f"recording room {args.room} from {url} to {Path(args.out).resolve()} {until}; "
          f"stops on Ctrl-C or kill {os.getpid()}", file=sys.stderr, flush=True)
    rec.start()
    t0 = time.monotonic()
    verbose = logging.getLogger().getEffectiveLevel() <= logging.INFO
    next_line = t0 + PROGRESS_S        # -v: progress; quiet: one line if not connected by then
    refused = None
    try:
        while not stop.is_set():
            now = time.monotonic()
            if rec.refused:
                refused = rec.reason or "refused"
                break
            if rec.closed:                 # a host ended the class: the file is finished
                print(f"recording {args.room}: {rec.reason}", file=sys.stderr, flush=True)
                break
            if seconds is not None and now - t0 >= seconds:
                break
            if now >= next_line:
                connected = rec.connected.is_set()
                if verbose:
                    state = "connected" if connected else f"connecting ({rec.reason or '...'})"
                    print(f"recording {args.room}: {rec.frames} frames, "
                          f"{people(len(rec.table))}, {state}", file=sys.stderr, flush=True)
                    next_line += PROGRESS_S
                else:
                    if not connected:      # once, so a hub that is not up yet is no mystery
                        print(f"not connected to {url} yet ({rec.reason or 'no answer'}): "
                              "still trying", file=sys.stderr, flush=True)
                    next_line = float("inf")
            wake = min(next_line, t0 + seconds if seconds is not None else next_line)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), max(0.0, min(POLL_S, wake - now)))
    finally:
        await rec.close()
    if refused is not None:
        raise EmolinkError(f"{url} refused the recorder: {refused}")
    size = Path(args.out).stat().st_size
    print(f"wrote {args.out}: {rec.frames} frames, {len(rec.epochs)} connection(s), "
          f"{size / 1e6:.2f} MB")
    return 0 if rec.frames else 1


def run_record(args: argparse.Namespace) -> int:
    from ..aio import run

    url = record_url(args)
    check_writable(args.out, "--out")
    try:
        args.name = check_name(args.name)
    except ProtocolError as exc:
        raise EmolinkError(f"--name: {exc}") from None
    seconds = args.seconds if args.seconds is not None else class_length(args)
    return run(_record(args, url, seconds, record_token(args, seconds)))


def run_replay(args: argparse.Namespace) -> int:
    from ..aio import run
    from ..record.mcapio import read_recording
    from ..record.replay import replay
    from ..record.report import people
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
    print(f"replaying {people(len(set(tl.names)))}, {len(tl.t)} points at {args.speed:g}x ...",
          file=sys.stderr, flush=True)
    rep = run(replay(tl, args.url, args.room, args.speed, token=args.token,
                     ssl=client_ssl(args), linger_s=max(0.0, args.linger),
                     token_for=token_for))
    print(f"replayed {people(rep.participants)}, {rep.points} points in "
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
    from ..record.report import head_count, report_data, write_csv, write_html
    from ..record.reportplot import render
    from ..record.timeline import build_timeline

    rec = read_recording(args.recording)
    tl = build_timeline(rec)
    if not tl.samples:
        raise EmolinkError(f"{args.recording}: no frames recorded")
    from ..i18n import choose, translator

    try:
        lang = choose(args.lang)
    except ValueError as exc:
        raise EmolinkError(f"--lang: {exc}") from None
    teaching = load_teaching(args.teach or ("paper" if tl.dims == 2 else "ekman3d"))
    regions = Regions.from_teaching(teaching)
    try:
        default = default_rule(regions.labels)
        rules = tuple(parse_rule(a) for a in args.alert) if args.alert else \
            ((default,) if default is not None else ())
        for r in rules:
            regions.index(r.region)
    except ValueError as exc:
        raise EmolinkError(str(exc)) from None
    data = report_data(tl, regions, rules, anonymise=args.anonymise, lang=lang,
                       words={k: dict(v) for k, v in teaching.words.items()})
    out = Path(args.out)
    png = out.with_suffix(".png") if out.suffix == ".html" else out
    # An anonymised report names no room either: a class's room is often its name.
    t = translator(lang)
    title = t("report.title_anon") if args.anonymise else \
        t("report.title", room=rec.metadata.get("room", "?"))
    render(data, png, title)
    wrote = [str(png)]
    if out.suffix == ".html":
        write_html(data, png, out, title)
        wrote.append(str(out))
    csv = out.with_suffix(".csv")
    write_csv(data, csv)
    wrote.append(str(csv))
    cut = "" if rec.complete else t("report.cut_short")
    print(t("report.cli", count=head_count(data), min=t.number(data.t[-1] / 60, 1),
            alerts=t.n("report.alert_count", len(data.alerts)), cut=cut,
            files=", ".join(wrote)))
    return 0
