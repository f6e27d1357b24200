"""The ``emolink`` command: one entry point, a subcommand per job.

Each subcommand's work lives in its own module under ``commands``; this file only builds the
parser and runs the chosen command. Mistakes print one line on stderr and exit 2; errors at run
time print one line and exit 1.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from . import __version__
from .commands import register_all
from .commands.args import Command, Parser, setup_logging
from .errors import EmolinkError


def build_parser() -> Parser:
    parser = Parser(prog="emolink", description="Low-bandwidth avatars driven by a point on an "
                    "emotion map. Every command has --help.")
    parser.add_argument("--version", action="version", version=f"emolink {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True
    register_all(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    setup_logging(args)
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
