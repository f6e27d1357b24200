"""``python -m emolink.i18n``: check the catalogs, then write the compiled ones that are stale."""

from __future__ import annotations

import sys

from .build import build, check


def main() -> int:
    problems = check()
    for p in problems:
        print(p, file=sys.stderr)
    if problems:
        print(f"{len(problems)} problems: nothing written", file=sys.stderr)
        return 1
    for path in build():
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
