"""``emolink view`` and ``emolink face``."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from ..errors import EmolinkError
from .args import (
    SubParsers,
    add_command,
    check_image_path,
    has_display,
    positive_float,
    positive_int,
)
from .model_cmds import load_model
from .wire_cmds import add_client_options, add_where, check_url, client_ssl


def register(sub: SubParsers) -> None:
    p = add_command(sub, "view", "show every participant of a room as a face", run_view)
    add_where(p, name=False)
    p.add_argument("--headless", action="store_true", help="render offscreen, no display")
    p.add_argument("--seconds", type=positive_float, default=5.0,
                   help="with --headless: how long to watch (default 5)")
    p.add_argument("--snapshot", default=None, help="with --headless: write the last frame here")
    p.add_argument("--size", default="1280x720", help="with --headless: WxH (default 1280x720)")
    p.add_argument("--mood", action="store_true",
                   help="show the mood overview (key M toggles it; headless: beside the grid)")
    p.add_argument("--lang", default=None, metavar="LANG",
                   help="the window's language: ja, ar, en, ... (default: the locale, LANG)")
    add_client_options(p)

    p = add_command(sub, "face", "render one face from an emotion point to a PNG", run_face)
    p.add_argument("coords", type=float, nargs="+", metavar="X Y [Z]",
                   help="the emotion point, each in [-1, 1], e.g. -1 1 for surprise")
    p.add_argument("--weights", default=None,
                   help="weights file or built-in name (default: paper-v2; paper: the seed's)")
    p.add_argument("--out", required=True, help="PNG file to write")
    p.add_argument("--size", type=positive_int, default=256, help="pixels (default 256)")


def parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise EmolinkError(f"--size must look like 1280x720, got {text!r}") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise EmolinkError(f"--size must be 16..8192 each way, got {text!r}")
    return w, h


def run_view(args: argparse.Namespace) -> int:
    from ..i18n import choose
    from ..receiver.viewer import run_headless, run_window

    check_url(args.url)
    try:
        lang = choose(args.lang)
    except ValueError as exc:
        raise EmolinkError(f"--lang: {exc}") from None
    if not args.headless and not has_display():
        print("emolink view: no display; use --headless --snapshot FILE", file=sys.stderr)
        return 2
    if args.headless:
        check_image_path(args.snapshot, "--snapshot")
        size = parse_size(args.size)
        report = run_headless(args.url, args.room, args.seconds, args.snapshot, size,
                              token=args.token, ssl=client_ssl(args), mood=args.mood,
                              lang=lang)
        state = "connected" if report["connected"] else "not connected"
        where = f", wrote {args.snapshot}" if args.snapshot else ""
        print(f"{report['frames']} frames, {report['faces']} faces, {state}{where}")
        return 0 if report["connected"] else 1
    run_window(args.url, args.room, args.token, client_ssl(args), mood=args.mood, lang=lang)
    return 0


def run_face(args: argparse.Namespace) -> int:
    from ..face.capture import render_face, save_png

    model = load_model(args.weights)
    if len(args.coords) != model.dims:
        print(f"emolink face: error: this model takes {model.dims} coordinates",
              file=sys.stderr)
        return 2
    if not all(-1.0 <= v <= 1.0 for v in args.coords):
        print("emolink face: error: coordinates must be in [-1, 1]", file=sys.stderr)
        return 2
    if not 16 <= args.size <= 4096:
        print("emolink face: error: --size must be 16..4096", file=sys.stderr)
        return 2
    check_image_path(args.out, "--out")
    params = model(np.array([args.coords]))[0]
    save_png(render_face(params, args.size), args.out)
    print(f"wrote {args.out} ({args.size}x{args.size}, model {model.id})")
    return 0
