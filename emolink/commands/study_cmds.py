"""``emolink study run`` (serve a recognition study, answers to the researcher's CSV) and
``emolink study report`` (the confusion matrix, accuracy with Wilson intervals, placement error,
per size)."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import io
import signal
import socket
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import EmolinkError
from .args import MAX_PORT, Parser, SubParsers, add_command, check_writable

if TYPE_CHECKING:
    from ..model.teaching import TeachingSet

DEFAULT_PORT = 8770
WILDCARDS = ("", "0.0.0.0", "::")


def register(sub: SubParsers) -> None:
    p = add_command(sub, "study", "a recognition study of the faces: serve it, report it",
                    run_report)
    inner = p.add_subparsers(dest="study_command", metavar="STEP", parser_class=Parser)
    inner.required = True
    r = add_command(inner, "run", "serve a study page; answers go to your CSV file only",
                    run_study, logs="info")
    r.add_argument("--set", default="paper-v2",
                   help="teaching set: paper-v2 (default), paper, ekman3d, or a TOML file "
                        "(then --model too)")
    r.add_argument("--model", default=None,
                   help="weights file (.emow) drawing the faces (default: the set's built-in)")
    r.add_argument("--sizes", default="48,256",
                   help="face diameters in CSS pixels, comma separated (default 48,256)")
    r.add_argument("--out", required=True, help="CSV file the answers are appended to")
    r.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1: this machine only; "
                        "0.0.0.0 for a class on the same network)")
    r.add_argument("--port", type=int, default=DEFAULT_PORT,
                   help=f"port (default {DEFAULT_PORT}; 0: any free one)")
    r.add_argument("--max-participants", type=int, default=1000,
                   help="refuse new participants past this many (default 1000)")
    r.epilog = ("Prints the link (and a QR code with the roster extra, segno) and serves until "
                "Ctrl-C. The page, the faces and the answers never touch a hub: answers are "
                "POSTed back to this process, which appends one row per answer to --out.")
    q = add_command(inner, "report", "the study's report: confusion matrix, accuracy with "
                    "Wilson 95 % intervals, placement error, per size", run_report)
    q.add_argument("answers", help="the CSV file emolink study run wrote")
    q.add_argument("--out", required=True, help="HTML file to write (its PNG beside it)")
    q.add_argument("--set", default=None,
                   help="teaching set (default: the one named in the file)")
    q.add_argument("--lang", default=None, metavar="LANG",
                   help="the report's language: ja, ar, en, ... (default: the locale, LANG)")


def study_link(host: str, port: int) -> str:
    """The address participants open: the machine's outward address for a wildcard host."""
    if host in WILDCARDS:
        with contextlib.suppress(OSError), socket.socket(socket.AF_INET,
                                                         socket.SOCK_DGRAM) as s:
            s.connect(("192.0.2.1", 9))          # no packet is sent: picks the route's address
            host = s.getsockname()[0]
        if host in WILDCARDS:
            host = socket.gethostname()
    if ":" in host:
        host = f"[{host}]"
    return f"http://{host}:{port}/"


def qr_text(link: str) -> str | None:
    """The link as a QR code in the terminal (segno, the roster extra), or None without it."""
    try:
        import segno
    except ImportError:
        return None
    buf = io.StringIO()
    segno.make(link, error="m").terminal(out=buf, compact=True)
    return buf.getvalue()


def load_study(args: argparse.Namespace) -> tuple[TeachingSet, bytes]:
    from ..model import EmotionModel
    from ..model.teaching import BUILTIN_SETS, load_teaching

    ts = load_teaching(args.set)
    if args.model is not None:
        try:
            data = Path(args.model).read_bytes()
        except OSError as exc:
            raise EmolinkError(f"--model {args.model}: cannot read ({exc.strerror})") from None
    elif args.set in BUILTIN_SETS:
        data = EmotionModel.builtin(args.set).data
    else:
        raise EmolinkError("--set is a file: give --model, the weights trained on it")
    model = EmotionModel(data)
    if model.dims != ts.dims:
        raise EmolinkError(f"the model has {model.dims} axes, the set {ts.dims}")
    return ts, data


def run_study(args: argparse.Namespace) -> int:
    from ..study.server import Study, StudyServer, parse_sizes

    if not 0 <= args.port <= MAX_PORT:
        raise EmolinkError(f"--port must be 0 to {MAX_PORT}")
    if args.max_participants < 1:
        raise EmolinkError("--max-participants must be at least 1")
    check_writable(args.out, "--out")
    ts, data = load_study(args)
    study = Study(ts, args.set, data, parse_sizes(args.sizes), Path(args.out),
                  args.max_participants)

    async def main() -> None:
        async with StudyServer(study).running(args.host, args.port) as server:
            link = study_link(args.host, server.port)
            print(f"Study of {ts.name} at sizes {args.sizes} px: open {link}", flush=True)
            qr = qr_text(link)
            if qr:
                print(qr, end="", flush=True)
            print(f"Answers go to {args.out} and nowhere else; Ctrl-C stops.",
                  flush=True)
            stop = asyncio.Event()
            loop = asyncio.get_running_loop()
            for sig in (signal.SIGINT, signal.SIGTERM):
                with contextlib.suppress(NotImplementedError):
                    loop.add_signal_handler(sig, stop.set)
            await stop.wait()
            print(f"Stopped: {study.rows} answers from {len(study.participants)} participants "
                  f"written to {args.out}.", file=sys.stderr)

    try:
        asyncio.run(main())
    except OSError as exc:
        raise EmolinkError(f"cannot listen on {args.host}:{args.port} ({exc.strerror})") from None
    return 0


def run_report(args: argparse.Namespace) -> int:
    from ..i18n import choose as choose_lang
    from ..model.teaching import load_teaching
    from ..study.report import read_answers, write_report

    check_writable(args.out, "--out")
    answers = read_answers(args.answers)
    names = {a.set for a in answers}
    if args.set is None and len(names) > 1:
        raise EmolinkError(f"{args.answers} mixes sets ({', '.join(sorted(names))}): give --set")
    ts = load_teaching(args.set or (names.pop() if names else "paper-v2"))
    try:
        lang = choose_lang(args.lang)
    except ValueError as exc:
        raise EmolinkError(f"--lang: {exc}") from None
    png = write_report(answers, ts, args.out, lang)
    print(f"wrote {args.out} and {png}")
    return 0
