"""The hub's points-in capacity at two commits, in one run on one machine.

``python -m benchmarks.capacity_compare BASE_SRC`` runs the same load (``benchmarks.capacity``:
a hub process, a light generator process) against a hub started from ``BASE_SRC`` (a checkout
of the earlier commit) and against this tree's hub, alternating, and writes the section
``capacity-compare`` of BENCHMARKS.md. Only the hub process runs the other source: the
generator is the same code for both.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import site
import subprocess
import sys
import time
from pathlib import Path

from benchmarks.capacity import LoadResult, measure
from benchmarks.report import machine, write_section

WHERE = "import emolink; print(emolink.__file__)"
CONFIGS = ((2000, 10.0, 10), (4000, 10.0, 100))


def per_cpu_second(r: LoadResult) -> float:
    """Points in per hub CPU-second. Below saturation points in/s is what was sent and the cost
    shows as CPU, so capacity is what one core would ingest."""
    return r.hub_points_per_s / max(r.hub_cpu_percent / 100, 1e-9)


def rev(src: str) -> str:
    return subprocess.run(["git", "-C", src, "rev-parse", "--short", "HEAD"], capture_output=True,
                          text=True).stdout.strip() or "?"


def run_with(src: str | None, cfg: tuple[int, float, int], seconds: float) -> LoadResult:
    """One measurement with the hub process importing emolink from ``src`` (None: this tree).

    An editable install puts a finder on ``sys.meta_path`` that answers ``import emolink``
    before ``PYTHONPATH`` is looked at, and ``-m`` puts the working directory (this tree) first:
    the hub from ``src`` runs without either (``python -S -P``), with ``src`` and the
    site-packages on its path instead."""
    old = os.environ.get("PYTHONPATH")
    flags: tuple[str, ...] = ()
    if src is not None:
        os.environ["PYTHONPATH"] = os.pathsep.join([src, *site.getsitepackages()])
        flags = ("-S", "-P")
        found = subprocess.run([sys.executable, *flags, "-c", WHERE],
                               capture_output=True, text=True).stdout.strip()
        if not found or not Path(found).resolve().is_relative_to(Path(src).resolve()):
            raise SystemExit(f"the hub from {src} would import emolink from {found or 'nowhere'}")
    try:
        return asyncio.run(measure(*cfg, seconds, "batched", 1, python_flags=flags,
                                   full_view=src is None))
    finally:
        if old is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = old


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.capacity_compare")
    ap.add_argument("base_src", help="a checkout of the earlier commit")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--min-ratio", type=float, default=0.9,
                    help="points in per hub CPU-second, after / before, that passes")
    ap.add_argument("--title", default="Hub capacity before and after")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    here = str(Path(__file__).resolve().parents[1])
    t0 = time.monotonic()
    lines = [f"## {args.title} (`benchmarks/capacity_compare.py`)",
             "", f"The same load against a hub from commit {rev(args.base_src)} and from "
             f"{rev(here)}, alternating, {args.repeats} runs each, {args.seconds:g} s measured; "
             "the median run of each by points in per hub CPU-second (every run's figure in "
             f"brackets, low-high). Machine: {machine()}.", "",
             "| senders x Hz | receivers | hub | points in/s | updates delivered/s | hub CPU % | "
             "p99 ms |", "|---|---:|---|---:|---:|---:|---:|"]
    verdicts = []
    for cfg in CONFIGS:
        runs: dict[str, list[LoadResult]] = {"before": [], "after": []}
        for _ in range(args.repeats):
            runs["before"].append(run_with(args.base_src, cfg, args.seconds))
            runs["after"].append(run_with(None, cfg, args.seconds))
        # The median run of each side by the figure compared (not by points in/s, which is
        # what was sent and nearly the same in every run).
        med = {k: sorted(v, key=per_cpu_second)[len(v) // 2] for k, v in runs.items()}
        for k in ("before", "after"):
            r = med[k]
            lines.append(f"| {cfg[0]} x {cfg[1]:g} | {cfg[2]} | {k} | {r.hub_points_per_s:,.0f} "
                         f"| {r.delivered_per_s:,.0f} | {r.hub_cpu_percent:.0f} | {r.p99_ms:.1f} |")
        spread = {k: (min(map(per_cpu_second, v)), max(map(per_cpu_second, v)))
                  for k, v in runs.items()}
        verdicts.append((cfg, per_cpu_second(med["before"]), per_cpu_second(med["after"]),
                         spread))
        print(lines[-2], lines[-1], sep="\n", file=sys.stderr, flush=True)
    lines += ["", "| load | points in per hub CPU-second, before (runs) | after (runs) | "
              f"after / before | >= {args.min_ratio:g} |", "|---|---:|---:|---:|:---|"]
    for cfg, before, after, spread in verdicts:
        ratio = after / before
        ok = "yes" if ratio >= args.min_ratio else "**no**"
        runs_of = {k: f"{lo:,.0f}-{hi:,.0f}" for k, (lo, hi) in spread.items()}
        lines.append(f"| {cfg[0]} x {cfg[1]:g} Hz x {cfg[2]} | {before:,.0f} "
                     f"({runs_of['before']}) | {after:,.0f} ({runs_of['after']}) | "
                     f"{ratio:.2f}x | {ok} |")
    lines.append(f"\n({(time.monotonic() - t0) / 60:.1f} minutes.)")
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        write_section("capacity-compare", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
