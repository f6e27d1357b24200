import { Receiver } from "./emolink.js";
import { frameChanges } from "./protocol.js";
import { EmolinkElement, FIRST_STEP_S, LINK_ATTRIBUTES, reducedMotion, STALE_BRIGHTNESS }
  from "./element.js";
import { faceRecords, gridLayout } from "./geometry.js";
import { makeRenderer } from "./renderer.js";
import { Smoother } from "./smoothing.js";

// <emolink-grid hub room [token]>: every participant as a face with the name under it, stale
// ones dimmed (all of them while the link is down). The `receiver` property is the Receiver.
export class EmolinkGrid extends EmolinkElement {
  static observedAttributes = LINK_ATTRIBUTES;

  constructor() {
    super();
    this.facesCanvas = document.createElement("canvas");
    this.facesCanvas.setAttribute("part", "faces");
    this.labelsCanvas = document.createElement("canvas");
    this.labelsCanvas.setAttribute("role", "img");
    this.statusEl = document.createElement("div");
    this.statusEl.className = "status";
    this.statusEl.setAttribute("role", "status");
    this.root.append(this.facesCanvas, this.labelsCanvas, this.statusEl);
    this.renderer = null;
    this.smoother = new Smoother(2);
    this.last = 0;
    this.draws = 0;
  }

  get receiver() { return this.link; }

  start() {
    const opts = this.linkOptions();
    if (!opts) return;
    if (!this.renderer) {
      this.renderer = makeRenderer(this.facesCanvas);
      this.facesCanvas = this.renderer.canvas;
    }
    const receiver = new Receiver(opts);
    this.follow(receiver, this.statusEl);
    for (const t of ["model", "state", "joined", "watchers"]) {
      receiver.addEventListener(t, () => this.redraw());
    }
    receiver.addEventListener("frame", (e) => {    // a heartbeat changes nothing: no draw
      if (frameChanges(e.detail.frame)) this.redraw();
    });
  }

  stop() {
    super.stop();
    const gl = this.renderer && this.renderer.gl;
    const lose = gl && gl.getExtension("WEBGL_lose_context");
    if (lose) lose.loseContext();
    this.renderer = null;
  }

  draw(now) {
    const r = this.link;
    if (!r || !this.renderer) return;
    const [w, h, dpr] = this.fit(this.facesCanvas);
    this.fit(this.labelsCanvas);
    const rows = r.table.rows();
    const n = rows.ids.length;
    const labelPx = n && gridLayout(n, w, h)[2] > 14 * dpr ? 16 * dpr : 0;
    const layout = gridLayout(n, w, h, labelPx);
    const dt = this.last ? Math.min((now - this.last) / 1000, 1) : FIRST_STEP_S;
    this.last = now;
    if (this.smoother.dims !== r.table.dims) this.smoother = new Smoother(r.table.dims);
    const shown = this.smoother.update(rows.ids, rows.points, reducedMotion() ? 1e9 : dt);
    const model = r.model;
    if (model && n && model.dims === r.table.dims) {
      const down = r.state !== "joined";
      const dim = rows.stale.map((s) => (s || down ? STALE_BRIGHTNESS : 1));
      this.renderer.draw(faceRecords(model.physical(shown, n), layout, dim, n), n, w, h);
    } else {
      this.renderer.clear(w, h);
    }
    this.labels(rows, layout, w, h, dpr, labelPx);
    this.labelsCanvas.setAttribute("aria-label",     // each name isolated (FSI ... PDI)
      `${n} in the room: ${rows.names.map((x) => `\u2068${x}\u2069`).join(", ")}`);
    this.draws += 1;
    let moving = false;
    for (let i = 0; i < shown.length && !moving; i++) {
      moving = Math.abs(shown[i] - rows.points[i]) > 1e-3;
    }
    if (moving) this.redraw();
    else this.last = 0;
  }

  labels({ names, stale }, layout, w, h, dpr, labelPx) {
    const ctx = this.labelsCanvas.getContext("2d");
    ctx.clearRect(0, 0, w, h);
    if (!labelPx) return;
    ctx.font = `${Math.min(13 * dpr, Math.max(8 * dpr, layout[2] * 0.22))}px system-ui, sans-serif`;
    ctx.textAlign = "center";
    ctx.textBaseline = "top";
    const cell = names.length > 1 ? Math.abs(layout[3] - layout[0]) || w : w;
    names.forEach((name, i) => {
      ctx.fillStyle = stale[i] ? "rgba(230,230,235,0.45)" : "rgb(230,230,235)";
      ctx.fillText(fitText(ctx, name, 0.95 * cell), layout[i * 3],
        h - layout[i * 3 + 1] + layout[i * 3 + 2] + 3 * dpr);
    });
  }
}

// `text` cut to `width` pixels with an ellipsis.
function fitText(ctx, text, width) {
  if (ctx.measureText(text).width <= width) return text;
  const chars = [...text];
  let lo = 0, hi = chars.length;
  while (lo < hi) {
    const mid = (lo + hi + 1) >> 1;
    if (ctx.measureText(chars.slice(0, mid).join("") + "…").width <= width) lo = mid;
    else hi = mid - 1;
  }
  return chars.slice(0, lo).join("") + "…";
}

// Define the three elements (once; a second import of this module changes nothing).
