import { Sender, TEACHING } from "./emolink.js";
import { EmolinkElement, LINK_ATTRIBUTES } from "./element.js";
import { dequantise, quantise } from "./protocol.js";

export const MAP_PAD_PX = 12;        // CSS pixels between the map canvas's edge and the square
export const NUDGE = 0.05;

// <emolink-map hub room name [token]>: the emotion map of the room's teaching faces; a press,
// a drag, digits 1-9 (the teaching faces), arrows (nudge) or 0 (neutral) set the point, which
// the Sender sends (at most 10 a second, the final one always). It starts at neutral, sent at
// once, so a student who never touches it is not marked stale. Its words (the faces' labels,
// the status line, what a screen reader hears) are in its language (element.js, `lang`).
export class EmolinkMap extends EmolinkElement {
  static observedAttributes = [...LINK_ATTRIBUTES, "name", "lang"];

  constructor() {
    super();
    this.canvas = document.createElement("canvas");
    this.canvas.setAttribute("part", "map");
    this.canvas.tabIndex = 0;
    this.statusEl = document.createElement("div");
    this.statusEl.className = "status";
    this.statusEl.setAttribute("role", "status");
    this.root.append(this.canvas, this.statusEl);
    this.pointValue = [0, 0];
    this.dims = 2;
    this.listen();
    this.said();
  }

  get teaching() { return TEACHING[this.dims] || TEACHING[2]; }

  said() {
    this.canvas.setAttribute("aria-label", this.words.t("embed.map_label",
      { n: Math.min(9, this.teaching.faces.length) }));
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
        this.said();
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
    const faces = this.teaching.faces;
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
    const teaching = this.teaching;
    this.labelsShown = teaching.faces.map(([label]) => this.words.label(teaching.name, label));
    teaching.faces.forEach(([, at], i) => {      // in the element's language
      const x = Math.min(Math.max(px(at[0]), pad + 30 * dpr), pad + w - 30 * dpr);
      const y = Math.min(Math.max(py(at[1]), pad + 10 * dpr), pad + h - 10 * dpr);
      ctx.fillText(this.labelsShown[i], x, y);
    });
    const [x, y] = [px(this.pointValue[0]), py(this.pointValue[1])];
    ctx.fillStyle = "white";
    ctx.beginPath(); ctx.arc(x, y, 8 * dpr, 0, 2 * Math.PI); ctx.fill();
    ctx.fillStyle = "#eb503c";
    ctx.beginPath(); ctx.arc(x, y, 4.5 * dpr, 0, 2 * Math.PI); ctx.fill();
  }
}

