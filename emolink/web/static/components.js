// Web components on the emolink module, for another site's page, one tag each:
//   <emolink-face point="0.5,-0.2">             one face, no network (the built-in model, or
//                                                the `model` property: a room's EmotionModel)
//   <emolink-map hub=URL room=R name=N token=T>  the emotion map; a click or drag sends the point
//   <emolink-grid hub=URL room=R token=T>        the room's faces with their names
// Each sizes to its box (give it a width and height), follows prefers-reduced-motion (no
// gliding), draws only when something changed, and on removal closes its socket and gives back
// its GL context. Events on the element (bubbling, composed): "emolink-state" {state, reason},
// "emolink-joined" {participantId}, "emolink-refused" / "emolink-stalled" {reason}, and from the
// map "emolink-point" {point}.
import { defaultModel, drawFace, Receiver, releaseFace, Sender, TEACHING } from "./emolink.js";
import { faceRecords, gridLayout } from "./geometry.js";
import { quantise, dequantise } from "./protocol.js";
import { makeRenderer } from "./renderer.js";
import { Smoother } from "./smoothing.js";

export const MAP_PAD_PX = 12;        // CSS pixels between the map canvas's edge and the square
export const NUDGE = 0.05;
export const STALE_BRIGHTNESS = 0.4;
const FIRST_STEP_S = 1 / 60;        // the first step of a glide from rest: one frame

const SHEET_TEXT = `
:host { display: block; position: relative; overflow: hidden; contain: content;
  background: #1c1f26; color: #e6e6eb; font: 13px/1.3 system-ui, sans-serif; }
:host([hidden]) { display: none; }
canvas { position: absolute; inset: 0; width: 100%; height: 100%; display: block; }
.status { position: absolute; left: 0; right: 0; bottom: 0; padding: 2px 6px;
  background: rgba(20, 22, 27, 0.85); white-space: nowrap; overflow: hidden;
  text-overflow: ellipsis; }
.status.bad { color: #ffb4a8; }
.status:empty { display: none; }
`;
let sheet = null;

function style(root) {
  // A constructed sheet: no <style> element, so a host page's strict CSP (style-src 'self')
  // lets it through.
  if (sheet === null) {
    sheet = new CSSStyleSheet();
    sheet.replaceSync(SHEET_TEXT);
  }
  root.adoptedStyleSheets = [sheet];
}

const reducedMotion = () =>
  typeof matchMedia === "function" && matchMedia("(prefers-reduced-motion: reduce)").matches;

const STATE_WORDS = { connecting: "connecting...", connected: "", stalled: "link stalled",
  waiting: "reconnecting", refused: "refused", closed: "closed" };

// What the three elements share: a shadow root, the size of their box in device pixels, one
// pending draw at a time, and a link (Sender or Receiver) whose events they pass on.
class EmolinkElement extends HTMLElement {
  constructor() {
    super();
    this.root = this.attachShadow({ mode: "open" });
    style(this.root);
    this.link = null;
    this.pending = 0;
    this.resizer = new ResizeObserver(() => this.redraw());
  }

  connectedCallback() {
    this.started = true;
    this.resizer.observe(this);
    this.start();
    this.redraw();
  }

  disconnectedCallback() {
    this.started = false;
    this.resizer.disconnect();
    if (this.pending) cancelAnimationFrame(this.pending);
    this.pending = 0;
    this.stop();
  }

  attributeChangedCallback() {
    if (!this.started) return;          // connectedCallback starts it
    this.stop();
    this.start();
    this.redraw();
  }

  start() {}
  stop() {
    if (this.link) this.link.close();
    this.link = null;
  }

  // Draw at the next animation frame (once, however many changes come before it).
  redraw() {
    if (!this.pending && this.isConnected) {
      this.pending = requestAnimationFrame((now) => { this.pending = 0; this.draw(now); });
    }
  }

  // The canvas at the element's size in device pixels; returns [w, h, dpr].
  fit(canvas) {
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(this.clientWidth * dpr));
    const h = Math.max(1, Math.round(this.clientHeight * dpr));
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
    return [w, h, dpr];
  }

  emit(type, detail) {
    this.dispatchEvent(new CustomEvent(`emolink-${type}`, { detail, bubbles: true,
      composed: true }));
  }

  // Pass the link's events on as the element's, and show its state in the status line.
  follow(link, statusEl) {
    this.link = link;
    const show = () => {
      const words = STATE_WORDS[link.state] ?? link.state;
      const why = link.reason && link.state !== "connected" ? `: ${link.reason}` : "";
      statusEl.textContent = words ? words + why : "";
      statusEl.classList.toggle("bad", ["refused", "waiting", "stalled"].includes(link.state));
    };
    link.addEventListener("state", (e) => { show(); this.emit("state", e.detail); });
    link.addEventListener("joined", (e) => this.emit("joined", e.detail));
    link.addEventListener("refused", (e) => this.emit("refused", e.detail));
    link.addEventListener("stalled", (e) => this.emit("stalled", e.detail));
    show();
  }

  linkOptions() {
    const hub = this.getAttribute("hub");
    const room = this.getAttribute("room");
    if (!hub || !room) return null;
    return { hub: hub.split(/\s+/).filter(Boolean), room, token: this.getAttribute("token") };
  }
}

function parsePoint(text) {
  if (!text) return null;
  const v = text.split(",").map(Number);
  return v.length >= 2 && v.length <= 3 && v.every(Number.isFinite) ? v : null;
}

// <emolink-face point="x,y" [stale]>: the `point` property takes an array too; `model` a room's
// EmotionModel (default: the built-in one). The face glides to a new point unless the user
// asked for reduced motion.
export class EmolinkFace extends EmolinkElement {
  static observedAttributes = ["point", "stale"];

  constructor() {
    super();
    this.canvas = document.createElement("canvas");
    this.canvas.setAttribute("part", "face");
    this.root.append(this.canvas);
    this.target = [0, 0];
    this.shown = null;
    this.modelValue = null;
    this.last = 0;
  }

  attributeChangedCallback(name) {
    if (name === "point") {
      const p = parsePoint(this.getAttribute("point"));
      if (p) this.target = p;
    }
    this.redraw();
  }

  get point() { return this.target.slice(); }
  set point(p) {
    this.target = Array.from(p, Number);
    this.redraw();
  }

  get model() { return this.modelValue || defaultModel(); }
  set model(m) {
    this.modelValue = m;
    this.shown = null;
    this.redraw();
  }

  start() {}
  stop() { releaseFace(this.canvas); }

  draw(now) {
    this.fit(this.canvas);
    const model = this.model;
    const target = [...this.target, 0, 0].slice(0, model.dims).map((v) =>
      Math.min(1, Math.max(-1, v)));
    const dt = this.last ? Math.min((now - this.last) / 1000, 1) : FIRST_STEP_S;
    this.last = now;
    if (this.shown === null || this.shown.length !== target.length || reducedMotion()) {
      this.shown = target.slice();
    } else {
      const alpha = 1 - Math.exp(-dt / 0.08);
      this.shown = this.shown.map((v, i) => v + (target[i] - v) * alpha);
    }
    drawFace(this.canvas, this.shown, { model,
      brightness: this.hasAttribute("stale") ? STALE_BRIGHTNESS : 1 });
    const moving = this.shown.some((v, i) => Math.abs(v - target[i]) > 1e-3);
    if (moving) this.redraw();
    else this.last = 0;
  }
}

// <emolink-map hub room name [token]>: the emotion map of the room's teaching faces; a press,
// a drag, digits 1-9 (the teaching faces), arrows (nudge) or 0 (neutral) set the point, which
// the Sender sends (at most 10 a second, the final one always). It starts at neutral, sent at
// once, so a student who never touches it is not marked stale.
export class EmolinkMap extends EmolinkElement {
  static observedAttributes = ["hub", "room", "name", "token"];

  constructor() {
    super();
    this.canvas = document.createElement("canvas");
    this.canvas.setAttribute("part", "map");
    this.canvas.tabIndex = 0;
    this.canvas.setAttribute("aria-label", "emotion map: press or drag to show how you feel; " +
      "keys 1-9 for the faces, arrows to nudge, 0 for neutral");
    this.statusEl = document.createElement("div");
    this.statusEl.className = "status";
    this.statusEl.setAttribute("role", "status");
    this.root.append(this.canvas, this.statusEl);
    this.pointValue = [0, 0];
    this.dims = 2;
    this.listen();
  }

  get point() { return this.pointValue.slice(); }
  get sender() { return this.link; }
  get pad() { return MAP_PAD_PX; }

  start() {
    const opts = this.linkOptions();
    const name = this.getAttribute("name");
    if (!opts || !name) return;
    const sender = new Sender({ ...opts, name });
    this.follow(sender, this.statusEl);
    sender.addEventListener("joined", (e) => {
      if (e.detail.dims !== this.dims) {
        this.dims = e.detail.dims;
        this.setPoint([...this.pointValue, 0, 0].slice(0, this.dims));
      }
    });
    sender.setPoint([...this.pointValue, 0, 0].slice(0, this.dims));
  }

  // A point per axis in [-1, 1] (clamped): drawn, sent, and announced as "emolink-point"
  // with the coordinates the hub will get (quantised).
  setPoint(p) {
    this.pointValue = Array.from(p, (v) => Math.min(1, Math.max(-1, v)));
    if (this.link) this.link.setPoint(this.pointValue);
    this.emit("point", { point: this.pointValue.map((v) => dequantise(quantise(v))) });
    this.redraw();
  }

  listen() {
    const c = this.canvas;
    const at = (ev) => {
      const r = c.getBoundingClientRect();
      const x = (ev.clientX - r.left - MAP_PAD_PX) / (r.width - 2 * MAP_PAD_PX) * 2 - 1;
      const y = 1 - (ev.clientY - r.top - MAP_PAD_PX) / (r.height - 2 * MAP_PAD_PX) * 2;
      if (Math.abs(x) > 1.05 || Math.abs(y) > 1.05) return false;
      this.setPoint([x, y, ...this.pointValue.slice(2)]);
      return true;
    };
    let dragging = null;
    c.addEventListener("pointerdown", (ev) => {
      if (!at(ev)) return;
      dragging = ev.pointerId;
      c.setPointerCapture(ev.pointerId);
      c.focus();
      ev.preventDefault();
    });
    c.addEventListener("pointermove", (ev) => { if (dragging === ev.pointerId) at(ev); });
    const release = (ev) => { if (dragging === ev.pointerId) dragging = null; };
    c.addEventListener("pointerup", release);
    c.addEventListener("pointercancel", release);
    c.addEventListener("keydown", (ev) => this.key(ev));
  }

  key(ev) {
    const faces = (TEACHING[this.dims] || TEACHING[2]).faces;
    const moves = { ArrowLeft: [-NUDGE, 0], ArrowRight: [NUDGE, 0], ArrowUp: [0, NUDGE],
      ArrowDown: [0, -NUDGE] };
    const p = this.pointValue;
    if (/^[0-9]$/.test(ev.key)) {
      const digit = Number(ev.key);
      if (digit === 0) this.setPoint(new Array(this.dims).fill(0));
      else if (digit <= faces.length) this.setPoint([...faces[digit - 1][1]]);
      else return;
    } else if (moves[ev.key]) {
      this.setPoint([p[0] + moves[ev.key][0], p[1] + moves[ev.key][1], ...p.slice(2)]);
    } else {
      return;
    }
    ev.preventDefault();
  }

  draw() {
    const [cw, ch, dpr] = this.fit(this.canvas);
    const ctx = this.canvas.getContext("2d");
    const pad = MAP_PAD_PX * dpr;
    const w = cw - 2 * pad, h = ch - 2 * pad;
    const px = (x) => pad + (x + 1) / 2 * w;
    const py = (y) => pad + (1 - y) / 2 * h;
    ctx.fillStyle = "#1c1f26";
    ctx.fillRect(0, 0, cw, ch);
    ctx.fillStyle = "#20232c";
    ctx.fillRect(pad, pad, w, h);
    ctx.lineWidth = dpr;
    for (let i = 0; i <= 8; i++) {
      ctx.strokeStyle = i === 4 ? "#787d8c" : "#343844";
      const t = pad + Math.round(i / 8 * (w - 1)) + 0.5;
      const u = pad + Math.round(i / 8 * (h - 1)) + 0.5;
      ctx.beginPath(); ctx.moveTo(t, pad); ctx.lineTo(t, pad + h); ctx.stroke();
      ctx.beginPath(); ctx.moveTo(pad, u); ctx.lineTo(pad + w, u); ctx.stroke();
    }
    ctx.font = `${Math.max(9, Math.min(13, w / dpr / 22)) * dpr}px system-ui, sans-serif`;
    ctx.textAlign = "center";
    ctx.textBaseline = "middle";
    ctx.fillStyle = "#fadc78";
    for (const [label, at] of (TEACHING[this.dims] || TEACHING[2]).faces) {
      const x = Math.min(Math.max(px(at[0]), pad + 30 * dpr), pad + w - 30 * dpr);
      const y = Math.min(Math.max(py(at[1]), pad + 10 * dpr), pad + h - 10 * dpr);
      ctx.fillText(label, x, y);
    }
    const [x, y] = [px(this.pointValue[0]), py(this.pointValue[1])];
    ctx.fillStyle = "white";
    ctx.beginPath(); ctx.arc(x, y, 8 * dpr, 0, 2 * Math.PI); ctx.fill();
    ctx.fillStyle = "#eb503c";
    ctx.beginPath(); ctx.arc(x, y, 4.5 * dpr, 0, 2 * Math.PI); ctx.fill();
  }
}

// <emolink-grid hub room [token]>: every participant as a face with the name under it, stale
// ones dimmed (all of them while the link is down). The `receiver` property is the Receiver.
export class EmolinkGrid extends EmolinkElement {
  static observedAttributes = ["hub", "room", "token"];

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
    for (const t of ["frame", "model", "state", "joined"]) {
      receiver.addEventListener(t, () => this.redraw());
    }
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
      const down = r.state !== "connected";
      const dim = rows.stale.map((s) => (s || down ? STALE_BRIGHTNESS : 1));
      this.renderer.draw(faceRecords(model.physical(shown, n), layout, dim, n), n, w, h);
    } else {
      this.renderer.clear(w, h);
    }
    this.labels(rows, layout, w, h, dpr, labelPx);
    this.labelsCanvas.setAttribute("aria-label", `${n} in the room: ${rows.names.join(", ")}`);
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
export function defineElements(registry = customElements) {
  for (const [tag, cls] of [["emolink-face", EmolinkFace], ["emolink-map", EmolinkMap],
    ["emolink-grid", EmolinkGrid]]) {
    if (!registry.get(tag)) registry.define(tag, cls);
  }
}

defineElements();
