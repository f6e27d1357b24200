// The emotion map's picture, drawn with canvas 2D as the desktop map draws it: the grid, the
// teaching faces as thumbnails (drawn once per size and model) with their keys and labels, the
// third axis's words, and your point (greyed while the map takes no input). Pure drawing.
import { faceRecords } from "./geometry.js";
import { DIR, has, t } from "./i18n.js";
import { Canvas2DRenderer } from "./renderer.js";

export const THUMB_PX = 34;          // teaching-face thumbnails on the map, CSS pixels
const MAP_BG = "#1c1f26", SQUARE = "#20232c", AXIS = "#787d8c", LINE = "#343844";
const LABEL = "#fadc78", NOTE = "#aaaab9";
// The built-in 3-axis set's axes (ekman3d.toml) in the catalogs; another set's as it names them.
const AXIS_KEYS = { pleasure: "axis.pleasure", arousal: "axis.arousal",
  dominance: "axis.dominance" };
const axisWord = (a) => (Object.hasOwn(AXIS_KEYS, a) && has(AXIS_KEYS[a]) ? t(AXIS_KEYS[a]) : a);

// The note under a 3-axis map: which axis is across, up, and on the slider, in the page's
// language ("x: pleasure  y: arousal  slider: dominance").
export function axesNote(axes) {
  const [x, y, z] = axes.map(axisWord);
  return t("map.axes_note", { x, y, z });
}

// Match a canvas's backing store to its CSS size; returns [width, height, dpr].
export function fitCanvas(canvas) {
  const dpr = window.devicePixelRatio || 1;
  const w = Math.max(1, Math.round(canvas.clientWidth * dpr));
  const h = Math.max(1, Math.round(canvas.clientHeight * dpr));
  if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
  return [w, h, dpr];
}

// A press on the map, and a drag from it, place the point (``place(x, y)`` says whether the
// press landed on the map); ``enabled()`` says whether the map takes presses now. The map page
// and the study page share it.
export function dragToPlace(canvas, enabled, place) {
  let dragging = null;
  canvas.addEventListener("pointerdown", (ev) => {
    if (enabled() && place(ev.clientX, ev.clientY)) {
      dragging = ev.pointerId;
      canvas.setPointerCapture(ev.pointerId);
      canvas.focus();
      ev.preventDefault();
    }
  });
  canvas.addEventListener("pointermove", (ev) => {
    if (dragging === ev.pointerId) place(ev.clientX, ev.clientY);
  });
  const release = (ev) => { if (dragging === ev.pointerId) dragging = null; };
  canvas.addEventListener("pointerup", release);
  canvas.addEventListener("pointercancel", release);
}

export class MapPicture {
  // canvas: the map; padPx: CSS pixels between the canvas edge and the map square.
  constructor(canvas, padPx) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.padPx = padPx;
    this.thumbs = null;              // {key, canvas}
    this.draws = 0;
    this.note = "";                  // the 3-axis note as drawn ("" on a 2-axis map)
  }

  // The teaching faces side by side on one canvas, or null before the model is known.
  thumbnails(teaching, model, dpr) {
    if (!model || model.dims !== teaching.faces[0][1].length) return null;
    const key = `${dpr}:${model.id}:${teaching.name}`;
    if (this.thumbs && this.thumbs.key === key) return this.thumbs.canvas;
    const px = Math.round(THUMB_PX * dpr), n = teaching.faces.length;
    const c = document.createElement("canvas");
    c.width = px * n; c.height = px;
    const r2d = new Canvas2DRenderer(c);
    r2d.background = [0.125, 0.137, 0.173];
    const pts = Float32Array.from(teaching.faces.flatMap(([, at]) => at));
    const layout = new Float32Array(n * 3);
    for (let i = 0; i < n; i++) layout.set([(i + 0.5) * px, px / 2, 0.45 * px], i * 3);
    r2d.draw(faceRecords(model.physical(pts, n), layout, new Float32Array(n).fill(1), n), n,
      c.width, c.height);
    this.thumbs = { key, canvas: c };
    return c;
  }

  // Draw the map for `point` (map units) on `teaching`'s faces; `enabled` false greys it.
  draw(teaching, model, point, enabled) {
    const ctx = this.ctx;
    const [cw, ch, dpr] = fitCanvas(this.canvas);
    const pad = this.padPx * dpr;
    const w = cw - 2 * pad, h = ch - 2 * pad;
    const px = (x) => pad + (x + 1) / 2 * w;
    const py = (y) => pad + (1 - y) / 2 * h;
    ctx.fillStyle = MAP_BG;
    ctx.fillRect(0, 0, cw, ch);
    ctx.fillStyle = SQUARE;
    ctx.fillRect(pad, pad, w, h);
    for (let i = 0; i <= 8; i++) {
      ctx.strokeStyle = i === 4 ? AXIS : LINE;
      ctx.lineWidth = dpr;
      const t = pad + Math.round(i / 8 * (w - 1)) + 0.5;
      ctx.beginPath(); ctx.moveTo(t, pad); ctx.lineTo(t, pad + h); ctx.stroke();
      const u = pad + Math.round(i / 8 * (h - 1)) + 0.5;
      ctx.beginPath(); ctx.moveTo(pad, u); ctx.lineTo(pad + w, u); ctx.stroke();
    }
    const thumbs = this.thumbnails(teaching, model, dpr);
    const tp = THUMB_PX * dpr;
    ctx.font = `${13 * dpr}px system-ui, sans-serif`;
    ctx.textAlign = "center";
    ctx.textBaseline = "middle";
    ctx.fillStyle = LABEL;
    teaching.faces.forEach(([label, at], i) => {
      const x = Math.min(Math.max(px(at[0]), pad + 40 * dpr), pad + w - 40 * dpr);
      const y = Math.min(Math.max(py(at[1]), pad + (thumbs ? tp + 10 * dpr : 12 * dpr)),
        pad + h - 12 * dpr);
      if (thumbs) ctx.drawImage(thumbs, i * tp, 0, tp, tp, x - tp / 2, y - tp - 8 * dpr, tp, tp);
      const z = at.length === 3 ? ` (z ${at[2] >= 0 ? "+" : ""}${at[2].toFixed(1)})` : "";
      ctx.fillText(i < 9 ? `${i + 1} ${label}${z}` : label, x, y);
    });
    this.note = point.length === 3 ? axesNote(teaching.axes) : "";
    if (this.note) {                   // at the line's start: the right, right to left
      ctx.direction = DIR;
      ctx.textAlign = "start";
      ctx.fillStyle = NOTE;
      ctx.fillText(this.note, DIR === "rtl" ? pad + w - 6 * dpr : pad + 6 * dpr,
        pad + h - 10 * dpr);
      ctx.direction = "ltr";
    }
    const [x, y] = [px(point[0]), py(point[1])];
    ctx.fillStyle = enabled ? "white" : "#777";
    ctx.beginPath(); ctx.arc(x, y, 9 * dpr, 0, 2 * Math.PI); ctx.fill();
    ctx.fillStyle = enabled ? "#eb503c" : "#555";
    ctx.beginPath(); ctx.arc(x, y, 5 * dpr, 0, 2 * Math.PI); ctx.fill();
    this.draws += 1;
  }
}
