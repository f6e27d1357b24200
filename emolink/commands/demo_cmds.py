"""``emolink map`` and ``emolink demo``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import EmolinkError
from .args import SubParsers, add_command, has_display, positive_float, positive_int
from .model_cmds import load_model
from .wire_cmds import add_where, check_url

if TYPE_CHECKING:
    from ..model import EmotionModel, TeachingSet

MAX_DEMO_PARTICIPANTS = 1000


def register(sub: SubParsers) -> None:
    p = add_command(sub, "map", "the emotion map window: point, preview, send", run_map)
    add_where(p, name=True)
    p.add_argument("--teach", default=None,
                   help="teaching set for the labels: paper-v2, paper, ekman3d or a TOML file "
                        "(default: the one matching --weights, else paper-v2)")
    p.add_argument("--weights", default=None,
                   help="model for the preview (default: the one matching a built-in --teach, "
                        "else paper-v2; --teach paper draws the seed's faces)")
    p.add_argument("--token", default=None, help="token for a private room (emolink token)")
    p.add_argument("--lang", default=None, metavar="LANG",
                   help="the window's language: ja, ar, en, ... (default: the locale, LANG)")

    p = add_command(sub, "demo", "everything at once: hub, participants, grid, map", run_demo)
    p.add_argument("--participants", type=positive_int, default=24,
                   help="wandering participants (default 24)")
    p.add_argument("--headless", action="store_true",
                   help="no windows: write a snapshot and a GIF (automatic with no display)")
    p.add_argument("--seconds", type=positive_float, default=10.0,
                   help="headless run time (default 10)")
    p.add_argument("--out", default="emolink-demo", help="headless output folder")


def map_model(teach: str | None, weights: str | None) -> tuple[TeachingSet, EmotionModel]:
    """The map's teaching set and preview model: each the built-in one the other names, else
    the default (``--teach paper`` alone draws the seed's faces, ``--weights ekman3d`` alone
    labels Ekman's)."""
    from ..model import BUILTIN_SETS, DEFAULT_SET, load_teaching

    model = load_model(weights or (teach if teach in BUILTIN_SETS else None))
    teaching = load_teaching(teach or (weights if weights in BUILTIN_SETS else DEFAULT_SET))
    if teaching.dims != model.dims:
        raise EmolinkError(f"teaching set '{teaching.name}' has {teaching.dims} axes but the "
                           f"model takes {model.dims}")
    return teaching, model


def run_map(args: argparse.Namespace) -> int:
    from ..sender.map_window import run_map as open_map

    check_url(args.url)
    if not has_display():
        print("emolink map: no display to open a window on", file=sys.stderr)
        return 2
    from ..i18n import choose

    try:
        lang = choose(args.lang)
    except ValueError as exc:
        raise EmolinkError(f"--lang: {exc}") from None
    teaching, model = map_model(args.teach, args.weights)
    open_map(args.url, args.room, args.name, teaching, model, token=args.token, lang=lang)
    return 0


def run_demo(args: argparse.Namespace) -> int:
    from ..demo import run_headless_demo, run_window_demo

    if args.participants > MAX_DEMO_PARTICIPANTS:
        print(f"emolink demo: error: at most {MAX_DEMO_PARTICIPANTS} participants",
              file=sys.stderr)
        return 2
    if args.headless or not has_display():
        print(f"emolink demo: {args.participants} participants for {args.seconds:g} s, "
              "headless ...", flush=True)
        report = run_headless_demo(args.participants, args.seconds, Path(args.out))
        report.pop("image")
        for k, v in report.items():
            print(f"  {k:<38} {v}")
        files = [report[k] for k in ("snapshot", "gif", "mood_snapshot", "recording", "report")
                 if k in report]
        print(f"wrote {', '.join(files[:-1])} and {files[-1]}")
        return 0 if report["convergence"] == 1.0 else 1
    run_window_demo(args.participants)
    return 0
