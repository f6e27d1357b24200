// Faces drawn off the main thread: a canvas handed to a worker (OffscreenCanvas) that runs the
// WebGL renderer there. Without a GPU the browser reads every WebGL frame back for its
// software compositor, and on the main thread that read waits for the whole draw: a big
// grid's page then spends most of its time waiting. In a worker the wait and the read are the
// worker's, and the page's own work (the table, the model, the labels, the overview) keeps its
// frame rate. The worker draws the latest frame at its own animation frames (a slow worker
// draws fewer frames, never late ones).
// `makeOffscreenRenderer` falls back to `makeRenderer` (the main thread) where the browser has
// no OffscreenCanvas WebGL or may not start the worker (a page of another origin importing
// this module cannot start a worker from the hub's origin).
import { RECORD_FLOATS } from "./geometry.js";
import { makeRenderer } from "./renderer.js";

const READY_MS = 3000;          // a worker that has not said it can draw by then is given up
const STOPPED_MS = 3000;        // as is one silent this long with frames it has not drawn

function offscreenWebGL() {
  try {
    const probe = new OffscreenCanvas(1, 1).getContext("webgl");
    if (!probe) return false;
    const lose = probe.getExtension("WEBGL_lose_context");
    if (lose) lose.loseContext();          // the worker makes its own; free this one now
    return true;
  } catch (e) {
    return false;
  }
}

export class WorkerRenderer {
  constructor(canvas, worker) {
    this.kind = "webgl";
    this.offscreen = true;         // the canvas's size is the worker's to set (per frame)
    this.canvas = canvas;
    this.worker = worker;
    this.main = null;              // the main-thread renderer that took over, if the worker failed
    this.background = null;        // as the main-thread renderers: set to change the colour
    this.drawCalls = 0;            // frames drawn
    this.sent = 0;                 // frames posted to the worker ...
    this.done = 0;                 // ... and the last of them it has drawn or passed over
    this.doneAt = 0;               // when it last said so (ms)
    this.onDone = null;            // called when it does (a page waiting to draw)
    this.onFail = null;            // called once the main thread draws instead (draw again)
    this.ready = false;            // the worker said it has WebGL; until then ...
    this.waiting = null;           // ... only the latest frame is kept, here
    this.error = "";
    worker.onmessage = (ev) => {
      if (ev.data.error) this.fail(ev.data.error);
      else if (ev.data.ready) {
        this.ready = true;
        this.doneAt = performance.now();
        const m = this.waiting;
        this.waiting = null;
        if (m) this.post(m);
      } else if (ev.data.done) {
        this.done = ev.data.done;
        this.doneAt = performance.now();
        if (this.onDone) this.onDone();
        this.drawCalls += 1;
      }
    };
    worker.onerror = (ev) => {
      ev.preventDefault();
      this.fail(ev.message || "the renderer's worker did not start");
    };
    const offscreen = canvas.transferControlToOffscreen();
    worker.postMessage({ canvas: offscreen }, [offscreen]);
    setTimeout(() => { if (!this.ready) this.fail("the renderer's worker did not answer"); },
      READY_MS);
  }

  // The worker cannot draw (no WebGL there, no module workers): draw on the main thread, on a
  // fresh canvas in the place of the one handed over.
  fail(error) {
    if (this.main) return;
    console.warn(`drawing on the main thread: ${error}`);
    this.error = error;
    this.worker.terminate();
    this.waiting = null;
    const fresh = this.canvas.cloneNode(false);
    this.canvas.replaceWith(fresh);
    this.main = makeRenderer(fresh);
    if (this.background) this.main.background = this.background;
    Object.assign(this, { kind: this.main.kind, canvas: this.main.canvas, offscreen: false });
    if (this.onFail) this.onFail();
  }

  // Whether the worker still has two frames to draw: a page that computes more frames than
  // the worker draws only makes work that is thrown away (the worker draws the latest). A
  // worker silent for a second is not waited for.
  behind() {
    return !this.main && this.sent - this.done >= 2 && performance.now() - this.doneAt < 1000;
  }

  send(msg) {
    if (this.background) msg.background = this.background;
    if (!this.ready) { this.waiting = msg; return; }
    if (this.sent - this.done >= 2 && performance.now() - this.doneAt > STOPPED_MS) {
      this.fail("the renderer's worker stopped answering");
      this.draw(msg.records || new Float32Array(0), msg.n, msg.width, msg.height);
      return;
    }
    this.post(msg);
  }

  post(msg) {
    this.sent += 1;
    msg.seq = this.sent;
    this.worker.postMessage(msg, msg.records ? [msg.records.buffer] : []);
  }

  clear(width, height) {
    if (this.main) { this.main.clear(width, height); return; }
    this.send({ width, height, n: 0, records: null });
  }

  // records: n * RECORD_FLOATS floats (geometry.faceRecords), copied: the caller keeps its
  // array.
  draw(records, n, width, height) {
    if (this.main) {
      this.main.draw(records, n, width, height);
      this.drawCalls += 1;
      return;
    }
    this.send({ width, height, n, records: records.slice(0, n * RECORD_FLOATS) });
  }

  finish() {}

  dispose() {
    this.worker.terminate();
  }
}

// A renderer for `canvas`: in a worker when it can be, else on the main thread.
export function makeOffscreenRenderer(canvas, force2d = false) {
  if (!force2d && typeof Worker !== "undefined" && canvas.transferControlToOffscreen
      && offscreenWebGL()) {
    let worker = null;
    try {
      worker = new Worker(new URL("./renderer-worker.js", import.meta.url), { type: "module" });
    } catch (e) {
      worker = null;                  // another origin's page, or workers not allowed
    }
    if (worker) return new WorkerRenderer(canvas, worker);
  }
  return makeRenderer(canvas, force2d);
}
