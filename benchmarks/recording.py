"""Recording size: a class of wandering participants recorded for 10 minutes (fake time).

The hub's own Room logic ticks at 20 Hz on a fake clock, every participant sends 10 points a
second (the sender library's rate; a wanderer's point always changes), and the recorder's
messages go to an MCAP file with the live recorder's chunking (closed every second, zstd).
Target: 300 participants for 10 minutes in less than 20 MB.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from emolink.record.mcapio import read_recording
from emolink.record.synth import synth_recording

TARGET_MB = 20.0
FULL = ((30, 600.0), (300, 600.0))
QUICK = ((300, 60.0),)


def measure(participants: int, seconds: float) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "class.mcap"
        t0 = time.monotonic()
        w = synth_recording(path, participants, seconds)
        took = time.monotonic() - t0
        size = path.stat().st_size
        t1 = time.monotonic()
        frames = sum(1 for _ in read_recording(path).frames())
        read_s = time.monotonic() - t1
    return {"participants": participants, "seconds": seconds, "frames": w.frames,
            "read_frames": frames, "mb": size / 1e6, "mb_per_10min": size / 1e6 * 600 / seconds,
            "write_s": took, "read_s": read_s}


def table(quick: bool) -> str:
    rows = [measure(n, s) for n, s in (QUICK if quick else FULL)]
    lines = ["## Recording size", "",
             "`benchmarks/recording.py`: wandering participants at 10 points/s each, the hub's "
             "Room ticking at 20 Hz on a fake clock, recorded as the live recorder does (MCAP, "
             "msgpack hub messages, zstd chunks closed every second). Target: 300 participants "
             f"for 10 minutes under {TARGET_MB:g} MB.", "",
             "| participants | recorded | frames | file MB | MB per 10 min | under target | "
             "write s | read s |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ok = "yes" if r["mb_per_10min"] < TARGET_MB else "**no**"
        lines.append(f"| {r['participants']:.0f} | {r['seconds'] / 60:.0f} min | "
                     f"{r['frames']:.0f} | {r['mb']:.2f} | {r['mb_per_10min']:.2f} | {ok} | "
                     f"{r['write_s']:.1f} | {r['read_s']:.1f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.recording")
    ap.add_argument("--quick", action="store_true", help="300 participants for 1 minute")
    args = ap.parse_args(argv)
    print(table(args.quick))
    return 0


if __name__ == "__main__":
    sys.exit(main())
