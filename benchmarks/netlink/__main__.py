"""``scripts/netlink [PROFILE ...] [--out FILE]``: the poor-link bench, the "Poor links" section.

Needs root: it makes two network namespaces joined by a veth pair and removes them after.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path

from benchmarks.report import BENCHMARKS, git_rev, machine, write_section

from .netns import NetnsError
from .profiles import PROFILES
from .table import section


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/netlink", description=__doc__)
    ap.add_argument("profiles", nargs="*", metavar="PROFILE",
                    help=f"profiles to run (default all): {', '.join(PROFILES)}")
    ap.add_argument("--out", default=str(BENCHMARKS), help="file to write (default BENCHMARKS.md)")
    ap.add_argument("--no-write", action="store_true", help="print the table only")
    args = ap.parse_args(argv)
    unknown = [n for n in args.profiles if n not in PROFILES]
    if unknown:
        print(f"scripts/netlink: unknown profile {unknown[0]!r} (known: {', '.join(PROFILES)})",
              file=sys.stderr)
        return 2
    from .bench import run_profile

    # SIGTERM ends the run through its finally blocks: children stopped, namespaces removed.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))

    results = []
    t0 = time.monotonic()
    for name in args.profiles or list(PROFILES):
        print(f"[{time.monotonic() - t0:6.1f} s] {name} ...", file=sys.stderr, flush=True)
        try:
            results.append(run_profile(PROFILES[name]))
        except NetnsError as exc:
            print(f"scripts/netlink: {exc}", file=sys.stderr)
            return 1
    body = section(results, f"commit {git_rev()}; {machine()}")
    print(body)
    if not args.no_write:
        write_section("netlink", body, Path(args.out))
        print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
