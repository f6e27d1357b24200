// The worker of offscreen.js: the WebGL renderer on an OffscreenCanvas. The page posts the
// canvas first (answered "ready", or an error), then frames; the worker keeps only the latest
// frame and draws it once the messages waiting before it are read, so frames that come faster
// than it draws replace each other (a slow worker draws fewer frames, never late ones). Each
// drawn frame is reported back with its number, which covers the frames it replaced.
import { WebGLRenderer } from "./renderer.js";

let renderer = null;
let canvas = null;
let latest = null;
let scheduled = false;
const later = (f) => setTimeout(f, 0);

function drawLatest() {
  scheduled = false;
  const m = latest;
  latest = null;
  if (!m || !renderer) return;
  if (canvas.width !== m.width || canvas.height !== m.height) {
    canvas.width = m.width;
    canvas.height = m.height;
  }
  if (m.background) renderer.background = m.background;
  if (m.records && m.n) renderer.draw(m.records, m.n, m.width, m.height);
  else renderer.clear(m.width, m.height);
  renderer.finish();      // wait for the GPU here: "done" then means drawn, not just queued
  self.postMessage({ done: m.seq });     // this frame and any it replaced
}

self.onmessage = (ev) => {
  const m = ev.data;
  if (m.canvas) {
    canvas = m.canvas;
    try {
      renderer = new WebGLRenderer(canvas);
      self.postMessage({ ready: true });
    } catch (e) {
      self.postMessage({ error: `WebGL in the worker: ${e.message}` });
    }
    return;
  }
  latest = m;
  if (!scheduled) { scheduled = true; later(drawLatest); }
};
