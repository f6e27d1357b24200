// The mood overview of the class grid, drawn as emolink/mood/overview.py and raster.py draw it:
// the emotion map (alerting regions tinted, density shading, region borders, a dot per
// participant, stale ones hollow, a label per region with its count), the room's mean point as
// a face (the page's face renderer), a sparkline of the mean and a line for alerts.
import { faceRecords } from "./geometry.js";
import { classify, DENSITY_BINS, pct } from "./mood.js";
import { makeRenderer } from "./renderer.js";

export const MAP_BG = [38, 41, 52];
export const PANEL = [24, 26, 33];
export const GRID = [78, 82, 96];
export const DENSITY = [255, 140, 60];
export const ALERT = [200, 40, 50];
export const DOT = [245, 245, 250];
export const STALE = [150, 152, 160];
export const LINE_X = [90, 170, 255];
export const LINE_Y = [255, 170, 80];
export const LABEL = "#fadc78";
export const DOT_RADIUS_PX = 4.0;
export const DENSITY_ALPHA = 0.75;
export const LABEL_PULL = 0.62;     // region labels sit this far from the centre toward their face

const rgb = (c) => `rgb(${c.join(",")})`;

// Pixel (column, row) of map point (x, y) on a size-pixel map, as raster.map_pixel.
export function mapPixel(x, y, size) {
  const clamp = (v) => Math.min(Math.max(Math.round(v), 0), size - 1);
  return [clamp((x + 1) * 0.5 * (size - 1)), clamp((1 - (y + 1) * 0.5) * (size - 1))];
}

// The region index of every pixel (size * size, row 0 at the top), a third axis at 0.
export function regionMap(regions, size) {
  const pts = new Float64Array(size * size * regions.dims);
  for (let row = 0; row < size; row++) {
    for (let col = 0; col < size; col++) {
      const i = (row * size + col) * regions.dims;
      pts[i] = (col + 0.5) / size * 2 - 1;
      pts[i + 1] = 1 - (row + 0.5) / size * 2;
    }
  }
  return classify(regions, pts, size * size, regions.dims);
}

// Linear interpolation from bin centres to pixel centres: [lo, hi, weight of hi] per pixel.
function interp(bins, size) {
  const out = [];
  for (let p = 0; p < size; p++) {
    const x = Math.min(Math.max((p + 0.5) / size * bins - 0.5, 0), bins - 1);
    const lo = Math.floor(x);
    out.push([lo, Math.min(lo + 1, bins - 1), x - lo]);
  }
  return out;
}

export class MoodView {
  // els: {panel, title, map, face, spark, status} elements of view.html.
  constructor(els, force2d = false) {
    this.els = els;
    this.ctx = els.map.getContext("2d");
    this.spark = els.spark.getContext("2d");
    this.renderer = makeRenderer(els.face, force2d);
    this.renderer.background = PANEL.map((v) => v / 255);
    this.size = 0;
    this.regionsPx = null;
    this.regions = null;
    this.rec = new Float32Array(16);
  }

  fit(canvas) {
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(canvas.clientWidth * dpr));
    const h = Math.max(1, Math.round(canvas.clientHeight * dpr));
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
    return [w, h, dpr];
  }

  // Draw summary s of tracker (points: n * pd map units, stale: n flags); model draws the mean.
  draw(tracker, s, points, stale, pd, model) {
    const { title, status } = this.els;
    title.textContent = `mood  |  ${s.nActive} active, ${s.nStale} stale  |  mean ` +
      s.mean.map((v) => `${v >= 0 ? "+" : ""}${v.toFixed(2)}`).join(", ");
    status.textContent = tracker.statusLine() || "no alerts";
    status.classList.toggle("bad", s.alerts.length > 0);
    this.drawMap(tracker, s, points, stale, pd);
    this.drawSpark(tracker.history);
    this.drawFace(s.mean, model);
  }

  drawMap(tracker, s, points, stale, pd) {
    const [w, h, dpr] = this.fit(this.els.map);
    const size = Math.min(w, h);
    if (size !== this.size || tracker.regions !== this.regions) {
      this.size = size;
      this.regions = tracker.regions;
      this.regionsPx = regionMap(tracker.regions, size);
    }
    const reg = this.regionsPx;
    const hl = new Set(s.alerts.map((a) => tracker.regions.labels.indexOf(a)));
    const img = this.ctx.createImageData(size, size);
    const px = img.data;
    const d = s.density;
    let dmax = 0;
    for (const v of d) dmax = Math.max(dmax, v);
    const ip = interp(DENSITY_BINS, size);
    for (let row = 0; row < size; row++) {
      const [y0, y1, wy] = ip[size - 1 - row];        // row 0 is the top: y = +1
      for (let col = 0; col < size; col++) {
        const i = row * size + col;
        let c = MAP_BG.slice();
        if (hl.has(reg[i])) c = c.map((v, k) => 0.55 * v + 0.45 * ALERT[k]);
        if (dmax > 0) {
          const [x0, x1, wx] = ip[col];
          const v = (1 - wy) * ((1 - wx) * d[y0 * DENSITY_BINS + x0] + wx * d[y0 * DENSITY_BINS + x1])
            + wy * ((1 - wx) * d[y1 * DENSITY_BINS + x0] + wx * d[y1 * DENSITY_BINS + x1]);
          const a = DENSITY_ALPHA * Math.sqrt(Math.max(v, 0) / dmax);
          c = c.map((u, k) => u * (1 - a) + DENSITY[k] * a);
        }
        const edge = (col > 0 && reg[i] !== reg[i - 1]) || (row > 0 && reg[i] !== reg[i - size]);
        const mid = size >> 1;
        if (edge || row === mid || col === mid || row === 0 || col === 0 ||
            row === size - 1 || col === size - 1) c = GRID;
        px[i * 4] = c[0]; px[i * 4 + 1] = c[1]; px[i * 4 + 2] = c[2]; px[i * 4 + 3] = 255;
      }
    }
    const ctx = this.ctx;
    ctx.fillStyle = rgb(PANEL);
    ctx.fillRect(0, 0, w, h);
    ctx.putImageData(img, 0, 0);
    const r = DOT_RADIUS_PX * dpr;
    for (let i = 0; i < stale.length; i++) {
      const [cx, cy] = mapPixel(points[i * pd], points[i * pd + 1], size);
      ctx.beginPath();
      if (stale[i]) {
        ctx.strokeStyle = rgb(STALE);
        ctx.lineWidth = 1.5 * dpr;
        ctx.arc(cx + 0.5, cy + 0.5, r - 0.75 * dpr, 0, 2 * Math.PI);
        ctx.stroke();
      } else {
        ctx.fillStyle = rgb(DOT);
        ctx.arc(cx + 0.5, cy + 0.5, r, 0, 2 * Math.PI);
        ctx.fill();
      }
    }
    ctx.font = `${12 * dpr}px system-ui, sans-serif`;
    ctx.textAlign = "center";
    ctx.textBaseline = "middle";
    ctx.fillStyle = LABEL;
    tracker.regions.centres.forEach((c, k) => {
      ctx.fillText(`${s.labels[k]} ${s.counts[k]} (${pct(s.shares[k])})`,
        (1 + LABEL_PULL * c[0]) * size / 2, (1 - LABEL_PULL * c[1]) * size / 2);
    });
  }

  // The mean's x (blue) and y (orange) over the history's span, newest at the right.
  drawSpark(history) {
    const [w, h] = this.fit(this.els.spark);
    const img = this.spark.createImageData(w, h);
    const px = img.data;
    const put = (row, col, c) => {
      const i = (row * w + col) * 4;
      px[i] = c[0]; px[i + 1] = c[1]; px[i + 2] = c[2]; px[i + 3] = 255;
    };
    for (let row = 0; row < h; row++) for (let col = 0; col < w; col++) put(row, col, MAP_BG);
    for (let col = 0; col < w; col++) put(h >> 1, col, GRID);
    const t = history.times;
    if (t.length >= 2) {
      const span = history.capacity * history.sampleS;
      for (const [axis, colour] of [[0, LINE_X], [1, LINE_Y]]) {
        let j = -1, prev = null;
        for (let col = 0; col < w; col++) {
          const ct = t[t.length - 1] - span + (col + 1) * (span / w);
          while (j + 1 < t.length && t[j + 1] <= ct) j += 1;
          if (j < 0) continue;
          const v = history.means[j][axis];
          const r = Math.min(Math.max(Math.round((1 - (v + 1) * 0.5) * (h - 1)), 0), h - 1);
          const p = prev === null ? r : prev;
          for (let row = Math.min(r, p); row <= Math.max(r, p); row++) put(row, col, colour);
          prev = r;
        }
      }
    }
    this.spark.putImageData(img, 0, 0);
  }

  drawFace(mean, model) {
    const [w, h] = this.fit(this.renderer.canvas);
    if (!model || model.dims > mean.length) { this.renderer.clear(w, h); return; }
    const at = Float32Array.from(mean.slice(0, model.dims));
    faceRecords(model.physical(at, 1), [w / 2, h / 2, 0.45 * Math.min(w, h)], [1], 1, this.rec);
    this.renderer.draw(this.rec, 1, w, h);
  }
}
