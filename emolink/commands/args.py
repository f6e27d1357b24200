"""Argument helpers shared by every subcommand: the parser class, value types and common options.

They live here, not in ``cli.py``, so that ``cli`` imports ``commands`` and never the reverse.
"""

from __future__ import annotations

import argparse
import logging
import os
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn, TypeAlias

from ..errors import EmolinkError

Command = Callable[[argparse.Namespace], int]

LOG_LEVELS = ("debug", "info", "warning", "error")
MAX_PORT = 65535

# argparse takes anything starting with "-" for an option unless it looks like a negative number;
# "-1,1" or "-0.5,-1,1" is a point, so widen what counts as a number.
_NEGATIVE_POINT = re.compile(r"^-(\d+\.?\d*|\.\d+)(,-?(\d+\.?\d*|\.\d+))*$")


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line, not a usage dump, and which reads
    negative coordinates (``--point -1,1``) as values."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_POINT

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


if TYPE_CHECKING:
    SubParsers: TypeAlias = "argparse._SubParsersAction[Parser]"
else:           # generic only to type checkers
    SubParsers = argparse._SubParsersAction


def add_command(sub: SubParsers, name: str, summary: str, run: Command,
                logs: str = "warning") -> Parser:
    """A subcommand with its one-line ``summary`` (in ``emolink --help`` and its own help),
    the logging options every command has, and ``run`` as what it does."""
    p: Parser = sub.add_parser(name, help=summary, description=summary[:1].upper() + summary[1:]
                               + ".")
    add_log_options(p, logs)
    p.set_defaults(run=run)
    return p


def add_log_options(p: argparse.ArgumentParser, default: str) -> None:
    g = p.add_argument_group("logging")
    g.add_argument("--log-level", choices=LOG_LEVELS, default=None,
                   help=f"how much to log on stderr (default {default})")
    g.add_argument("-v", "--verbose", action="count", default=0,
                   help="log more (repeat for more)")
    g.add_argument("-q", "--quiet", action="count", default=0,
                   help="log less (repeat for less)")
    p.set_defaults(log_default=default)


def setup_logging(args: argparse.Namespace) -> int:
    """Configure the root logger from ``--log-level``/``-v``/``-q``; return the level."""
    if args.log_level:
        level = getattr(logging, args.log_level.upper())
    else:
        base = LOG_LEVELS.index(args.log_default)
        index = min(max(base - args.verbose + args.quiet, 0), len(LOG_LEVELS) - 1)
        level = getattr(logging, LOG_LEVELS[index].upper())
    logging.basicConfig(level=level, format="%(asctime)s %(name)s %(message)s",
                        stream=sys.stderr, force=True)
    return int(level)


def point_arg(text: str) -> tuple[float, ...]:
    """``"X,Y"`` or ``"X,Y,Z"`` -> a tuple of floats in [-1, 1]."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"point must be X,Y or X,Y,Z, got {text!r}") from None
    if len(values) not in (2, 3) or not all(-1.0 <= v <= 1.0 for v in values):
        raise argparse.ArgumentTypeError(f"point must be 2 or 3 numbers in [-1, 1], got {text!r}")
    return values


def _positive(kind: type[int] | type[float]) -> Callable[[str], float]:
    def parse(text: str) -> float:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
        if not value > 0 or value == float("inf"):
            raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
        return value
    parse.__name__ = kind.__name__
    return parse


positive_int = _positive(int)
positive_float = _positive(float)

CLASS_LENGTH_ENV = "EMOLINK_CLASS_LENGTH"
_UNITS = {"s": 1.0, "m": 60.0, "min": 60.0, "h": 3600.0}


def duration_arg(text: str) -> float:
    """A length of time: ``5400``, ``90m``, ``1.5h`` or ``1:30:00`` -> positive seconds."""
    t = text.strip().lower()
    try:
        if ":" in t:
            parts = [float(p) for p in t.split(":")]
            if len(parts) > 3 or any(not 0 <= v < float("inf") for v in parts):
                raise ValueError
            seconds = 0.0
            for v in parts:
                seconds = seconds * 60 + v
        else:
            unit = next((u for u in sorted(_UNITS, key=len, reverse=True) if t.endswith(u)), "")
            seconds = float(t[:len(t) - len(unit)]) * _UNITS.get(unit, 1.0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a length of time looks like 5400, 90m, 1.5h or "
                                         f"1:30:00, not {text!r}") from None
    if not 0 < seconds < float("inf"):
        raise argparse.ArgumentTypeError(f"a length of time must be more than 0, not {text!r}")
    return seconds


def add_class_length(p: argparse.ArgumentParser, what: str) -> None:
    """``--class-length``; ``class_length(args)`` falls back to ``$EMOLINK_CLASS_LENGTH``."""
    p.add_argument("--class-length", type=duration_arg, metavar="LENGTH", default=None,
                   help=f"how long the class lasts: 5400, 90m, 1.5h or 1:30:00 (default "
                        f"${CLASS_LENGTH_ENV}); {what}")


def class_length(args: argparse.Namespace) -> float | None:
    """The class's length in seconds: ``--class-length``, else ``$EMOLINK_CLASS_LENGTH``, else
    None; a bad variable fails with one line naming it."""
    if args.class_length is not None:
        return float(args.class_length)
    text = os.environ.get(CLASS_LENGTH_ENV, "").strip()
    if not text:
        return None
    try:
        return duration_arg(text)
    except argparse.ArgumentTypeError as exc:
        raise EmolinkError(f"{CLASS_LENGTH_ENV}: {exc}") from None


def check_readable(path: str | None, what: str) -> None:
    """Fail with one line unless ``path`` (if given) is a readable file."""
    if path is None:
        return
    if not os.path.isfile(path):
        raise EmolinkError(f"{what} {path}: no such file")
    if not os.access(path, os.R_OK):
        raise EmolinkError(f"{what} {path}: not readable")


def check_writable(path: str | None, what: str) -> None:
    """Fail with one line, before any work, unless a file can be written at ``path``."""
    if path is None:
        return
    target = Path(path)
    folder = target.parent
    if target.is_dir():
        raise EmolinkError(f"{what} {path}: is a folder, give a file name")
    if not folder.is_dir():
        raise EmolinkError(f"{what} {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise EmolinkError(f"{what} {path}: cannot write in {folder}")


def check_image_path(path: str | None, what: str = "--out") -> None:
    """Like ``check_writable``, and the name must end in an image type Pillow writes."""
    if path is None:
        return
    from PIL import Image

    if Path(path).suffix.lower() not in Image.registered_extensions():
        raise EmolinkError(f"{what} {path}: give a file name ending in .png (or .jpg, .gif)")
    check_writable(path, what)


def has_display() -> bool:
    """Whether a window can open: on X11/Wayland systems a display variable must be set;
    macOS and Windows always have their window system."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
