"""Render benchmark: ms per frame for N faces, every face changing every frame, headless.

Each frame does what the viewer does: new targets for every face, smoothing, the batched model,
geometry, one upload and one draw call, then glFinish so the GPU (llvmpipe) work is counted.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

from benchmarks.report import gl_renderer
from emolink.face.capture import offscreen_window

WIDTH, HEIGHT = 1280, 720
COUNTS = (16, 100, 400, 1000, 4000)
TARGETS = {1000: 8.0, 4000: 16.7}


def measure(counts: tuple[int, ...], frames: int, warmup: int) -> tuple[float, dict[int, float]]:
    window = offscreen_window(WIDTH, HEIGHT)
    from pyglet import gl

    from emolink.face.geometry import face_geometry, grid_layout, instance_data
    from emolink.face.renderer import FaceRenderer, clear
    from emolink.model import EmotionModel
    from emolink.receiver.smoothing import Smoother

    model = EmotionModel.builtin()
    renderer = FaceRenderer(capacity=max(counts))
    rng = np.random.default_rng(0)

    def floor_frame() -> None:
        clear()
        gl.glFinish()

    floor = []
    for i in range(warmup + frames):
        t0 = time.perf_counter()
        floor_frame()
        if i >= warmup:
            floor.append((time.perf_counter() - t0) * 1000)
    results = {}
    for n in counts:
        layout = grid_layout(n, WIDTH, HEIGHT)
        ids = np.arange(1, n + 1)
        smoother = Smoother(2)
        buf = np.zeros((n, 16), dtype=np.float32)
        phase = rng.uniform(0, 6.28, (n, 2)).astype(np.float32)
        times = []
        for i in range(warmup + frames):
            t0 = time.perf_counter()
            targets = np.sin(phase + np.float32(i * 0.05)).astype(np.float32)  # all move
            shown = smoother.update(ids, targets, 1 / 60)
            recs = instance_data(face_geometry(model(shown)), layout, 1.0, out=buf)
            clear()
            renderer.draw(recs, (WIDTH, HEIGHT))
            gl.glFinish()
            if i >= warmup:
                times.append((time.perf_counter() - t0) * 1000)
        results[n] = statistics.median(times)
        print(f"  {n:5d} faces: {results[n]:7.2f} ms/frame", file=sys.stderr, flush=True)
    global GL_RENDERER
    GL_RENDERER = gl_renderer()
    window.close()
    return statistics.median(floor), results


GL_RENDERER = "unknown"


def table(floor: float, results: dict[int, float], frames: int) -> str:
    from benchmarks.report import machine

    lines = [
        "## Rendering (`scripts/bench_render`)", "",
        f"Headless {WIDTH}x{HEIGHT}, every face changing every frame (smoothing, batched model, "
        f"geometry, one upload, one instanced draw, glFinish); median of {frames} frames.", "",
        f"Machine: {machine()}; {GL_RENDERER}.", "",
        "| faces | ms/frame | minus empty frame | target | met |",
        "|---:|---:|---:|---:|:---|",
        f"| 0 (clear + finish) | {floor:.2f} | - | - | - |",
    ]
    for n, ms in results.items():
        target = TARGETS.get(n)
        met = "-" if target is None else ("yes" if ms <= target else "**no**")
        lines.append(f"| {n} | {ms:.2f} | {ms - floor:.2f} | "
                     f"{'-' if target is None else f'<= {target}'} | {met} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_render")
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--warmup", type=int, default=15)
    ap.add_argument("--counts", default=",".join(map(str, COUNTS)))
    ap.add_argument("--no-write", action="store_true", help="print only; leave BENCHMARKS.md")
    args = ap.parse_args(argv)
    counts = tuple(int(c) for c in args.counts.split(","))
    floor, results = measure(counts, args.frames, args.warmup)
    text = table(floor, results, args.frames)
    print(text)
    if not args.no_write:
        from benchmarks.report import write_section
        write_section("render", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
