"""Browser render benchmark: ms per frame for N faces in headless Chromium (software GL).

The page is the hub's own web app on a real hub on 127.0.0.1: the benchmark imports its
modules and, per frame, does what the grid page does with every face changing (smoothing, the
model, face records, one upload, one draw call), then reads one pixel back so the GPU work
(SwiftShader here) is counted. Chromium is Debian's package, driven by playwright.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import shutil
import sys
import tempfile
from collections.abc import AsyncIterator
from typing import Any

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update",
                 "--disable-sync"]
WIDTH, HEIGHT = 1280, 720
COUNTS = (100, 1000)

MEASURE_JS = """async ([n, frames, warmup, width, height]) => {
  const { EmotionModel } = await import('/app/model.js');
  const { faceRecords, gridLayout } = await import('/app/geometry.js');
  const { makeRenderer } = await import('/app/renderer.js');
  const { Smoother } = await import('/app/smoothing.js');
  const canvas = document.createElement('canvas');
  canvas.width = width; canvas.height = height;
  document.body.appendChild(canvas);
  const weights = new Uint8Array(await (await fetch('/model')).arrayBuffer());
  const model = new EmotionModel(weights);
  const renderer = makeRenderer(canvas);
  const layout = gridLayout(n, width, height);
  const ids = Array.from({ length: n }, (_, i) => i + 1);
  const phase = Float32Array.from({ length: 2 * n }, (_, i) => (i * 2.399) % 6.28);
  const smoother = new Smoother(2);
  const dim = new Float32Array(n).fill(1);
  const records = new Float32Array(n * 16);
  const targets = new Float32Array(2 * n);
  const times = [];
  for (let f = 0; f < warmup + frames; f++) {
    const t0 = performance.now();
    for (let i = 0; i < 2 * n; i++) targets[i] = Math.sin(phase[i] + f * 0.05);
    const shown = smoother.update(ids, targets, 1 / 60);
    faceRecords(model.physical(shown, n), layout, dim, n, records);
    renderer.draw(records, n, width, height);
    renderer.finish();
    if (f >= warmup) times.push(performance.now() - t0);
  }
  times.sort((a, b) => a - b);
  const gl = renderer.gl;
  const info = gl && gl.getExtension('WEBGL_debug_renderer_info');
  canvas.remove();
  return { ms: times[times.length >> 1], renderer: renderer.kind,
           gl: info ? gl.getParameter(info.UNMASKED_RENDERER_WEBGL) : renderer.kind };
}"""


@contextlib.asynccontextmanager
async def chromium(**launch: Any) -> AsyncIterator[Any]:
    """Headless Debian Chromium with a fresh profile, through playwright (async API): yields
    a browser context; ``await ctx.new_page()`` opens a tab."""
    from playwright.async_api import async_playwright

    profile = tempfile.mkdtemp(prefix="emolink-chromium-")
    try:
        async with async_playwright() as p:
            ctx = await p.chromium.launch_persistent_context(
                profile, executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS,
                viewport={"width": WIDTH, "height": HEIGHT}, **launch)
            try:
                yield ctx
            finally:
                await ctx.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)


async def measure_async(counts: tuple[int, ...], frames: int,
                        warmup: int) -> tuple[str, dict[int, float]]:
    from emolink.hub import Hub, HubConfig

    hub = Hub(HubConfig(host="127.0.0.1", port=0))
    async with hub.running(), chromium() as browser:
        page = await browser.new_page()
        await page.goto(f"http://127.0.0.1:{hub.port}/view")
        results, gl = {}, "unknown"
        for n in counts:
            r = await page.evaluate(MEASURE_JS, [n, frames, warmup, WIDTH, HEIGHT])
            results[n], gl = float(r["ms"]), f"{r['renderer']}: {r['gl']}"
            print(f"  browser {n:5d} faces: {results[n]:7.2f} ms/frame", file=sys.stderr,
                  flush=True)
        return gl, results


def measure(counts: tuple[int, ...] = COUNTS, frames: int = 60,
            warmup: int = 10) -> tuple[str, dict[int, float]]:
    """(renderer description, {faces: median ms per frame})."""
    return asyncio.run(asyncio.wait_for(measure_async(counts, frames, warmup), 600))


def table(gl: str, results: dict[int, float], frames: int) -> str:
    from benchmarks.report import machine

    lines = [
        "## Rendering in the browser (`scripts/bench`)", "",
        f"Headless Chromium ({CHROMIUM}, `--disable-gpu`: software GL), a {WIDTH}x{HEIGHT} "
        f"canvas, every face changing every frame (smoothing, the model in JS, face records, "
        f"one upload, one draw call, a one-pixel read-back to wait for the GPU); median of "
        f"{frames} frames.", "",
        f"Machine: {machine()}; {gl}.", "",
        "| faces | ms/frame |", "|---:|---:|",
    ]
    lines += [f"| {n} | {ms:.2f} |" for n, ms in results.items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="benchmarks.browser")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--counts", default=",".join(map(str, COUNTS)))
    args = ap.parse_args(argv)
    gl, results = measure(tuple(int(c) for c in args.counts.split(",")), args.frames)
    print(table(gl, results, args.frames))
    return 0


if __name__ == "__main__":
    sys.exit(main())
