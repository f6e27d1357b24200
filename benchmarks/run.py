"""``scripts/bench``: regenerate BENCHMARKS.md (bandwidth, hub capacity, receiver cost)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from benchmarks.report import BENCHMARKS, git_rev, machine, write_section


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/bench")
    ap.add_argument("--quick", action="store_true", help="a fast smoke run with small loads")
    ap.add_argument("--out", default=str(BENCHMARKS), help="file to write (default BENCHMARKS.md)")
    args = ap.parse_args(argv)
    t0 = time.monotonic()
    from benchmarks import (
        bandwidth,
        browser,
        capacity,
        cluster,
        mlp,
        recording,
        render,
        viewer_cpu,
        weak_laptop,
    )

    def step(name: str) -> None:
        print(f"[{time.monotonic() - t0:6.1f} s] {name} ...", file=sys.stderr, flush=True)

    step("bandwidth")
    bw = bandwidth.table(5.0 if args.quick else 60.0)
    step("hub capacity")
    cap = capacity.sweep_table(args.quick)
    step("cluster (Redis)")
    clu = cluster.table(args.quick)
    step("model")
    model = mlp.table(args.quick)
    step("rendering")
    counts = (16, 100) if args.quick else render.COUNTS
    frames = 10 if args.quick else 120
    floor, res = render.measure(counts, frames, 3 if args.quick else 15)
    rend = render.table(floor, res, frames)
    step("rendering in the browser")
    web_frames = 5 if args.quick else 60
    web = browser.table(*browser.measure(browser.COUNTS, web_frames, 2 if args.quick else 10),
                        web_frames)
    step("browser on a weak laptop")
    weak_s = 2.0 if args.quick else 6.0
    weak = weak_laptop.table(weak_laptop.measure(
        (4,) if args.quick else weak_laptop.RATES, weak_s, 1.0 if args.quick else 3.0,
        weak_laptop.QUICK_PAGES if args.quick else weak_laptop.PAGES), weak_s)
    step("recording size")
    rec = recording.table(args.quick)
    step("viewer CPU")
    viewer = viewer_cpu.table(args.quick)
    took = time.monotonic() - t0
    cmd = "scripts/bench" + (" --quick" if args.quick else "")
    head = (f"# Benchmarks\n\nSections are written by the scripts they name; none is typed in "
            f"by hand, and where a target is missed the table says **no**. The last "
            f"`{cmd}` ran on {time.strftime('%Y-%m-%d %H:%M %Z')} at commit {git_rev()} and "
            f"took {took / 60:.1f} minutes. Machine: {machine()}.")
    out = Path(args.out)
    # Keep what other scripts wrote (the soak section); replace this script's sections.
    text = out.read_text(encoding="utf-8") if out.exists() else ""
    first = text.find("<!-- ")
    out.write_text(head + "\n\n" + (text[first:] if first >= 0 else ""), encoding="utf-8")
    for name, body in (("bandwidth", bw), ("capacity", cap), ("cluster", clu),
                       ("model", model),
                       ("render", rend), ("browser", web), ("weak-laptop", weak),
                       ("recording", rec),
                       ("viewer", viewer)):
        write_section(name, body, out)
    print(out.read_text(encoding="utf-8"))
    print(f"wrote {args.out} in {took:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
