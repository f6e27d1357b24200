"""The ``emolink`` command: one entry point, a subcommand per job.

Each subcommand's work lives in its own module; this file only parses arguments. Mistakes print
one line on stderr and exit 2; errors at run time print one line and exit 1.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from typing import NoReturn

from . import __version__
from .errors import EmolinkError


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line, not a usage dump."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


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
        if value <= 0:
            raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
        return value
    parse.__name__ = kind.__name__
    return parse


positive_int = _positive(int)
positive_float = _positive(float)

Command = Callable[[argparse.Namespace], int]


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="emolink", description="Low-bandwidth avatars driven by a point on an "
                     "emotion map.")
    parser.add_argument("--version", action="version", version=f"emolink {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    from .commands import register_all
    register_all(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    run: Command = args.run
    try:
        return run(args)
    except EmolinkError as exc:
        print(f"emolink {args.command}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
