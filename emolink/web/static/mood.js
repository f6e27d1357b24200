// Mood statistics, as emolink/mood/ (regions.py, stats.py, history.py, alerts.py, tracker.py):
// where the room sits on the emotion map, computed in the page from the participant table.
// Pure: no DOM. Points are flat arrays of n * d map units, stale flags an array of n booleans.
// tests/test_web_browser.py checks regions, counts, shares, mean and density against Python.
import { label, percent, t as tx, time } from "./i18n.js";   // the status line's words (no DOM)

export const NEUTRAL_RADIUS = 0.3;      // map units: the centre disc of the quadrant cut
export const DENSITY_BINS = 24;         // density grid cells per axis over [-1, 1]
export const DENSITY_SIGMA = 1.2;       // Gaussian blur of the density, in cells
export const DEFAULT_SHARE = 0.2;
export const DEFAULT_HOLD_S = 30.0;
export const HISTORY_S = 300.0;         // the sparkline spans the last 5 minutes
export const SAMPLE_S = 1.0;            // one sample a second
export const MIN_ACTIVE = 1;            // an empty room raises no alert

// Regions of a teaching set ({faces: [[label, point], ...]}): "quadrants" for a 2-axis set with
// a face in each corner (the paper's map; a disc of `neutralRadius` named by the face at the
// centre), else "nearest" teaching face. `mode` "auto" picks quadrants where they fit.
export function regionsFromTeaching(teaching, mode = "auto", neutralRadius = NEUTRAL_RADIUS) {
  const labels = teaching.faces.map(([label]) => label);
  const pts = teaching.faces.map(([, p]) => p.map(Number));
  const dims = pts[0].length;
  const corner = pts.map((p) => p.every((v) => Math.abs(Math.abs(v) - 1) < 1e-9));
  const centre = pts.findIndex((p) => p.every((v) => Math.abs(v) < 1e-9));
  const signs = new Set(pts.filter((_, i) => corner[i]).map((p) => p.map(Math.sign).join(",")));
  const fits = dims === 2 && corner.filter(Boolean).length === 4 && signs.size === 4;
  if (!["auto", "nearest", "quadrants"].includes(mode)) {
    throw new Error(`region mode must be auto, nearest or quadrants, not ${mode}`);
  }
  if (mode === "quadrants" && !fits) throw new Error("the teaching set has no face in each corner");
  if (mode === "nearest" || !fits) {
    return { labels, centres: pts, dims, mode: "nearest", neutralRadius, centreIndex: -1 };
  }
  const keep = corner.map((c, i) => (c ? i : -1)).filter((i) => i >= 0);
  if (centre >= 0) keep.push(centre);
  return { labels: keep.map((i) => labels[i]), centres: keep.map((i) => pts[i]), dims,
    mode: "quadrants", neutralRadius, centreIndex: centre >= 0 ? keep.length - 1 : -1 };
}

// Region index (Int32Array n) of each of n points of pd axes (extra or missing axes ignored).
export function classify(regions, points, n, pd) {
  const out = new Int32Array(n);
  const c = regions.centres;
  if (regions.mode === "nearest") {
    const d = Math.min(regions.dims, pd);
    for (let i = 0; i < n; i++) {
      let best = 0, bestD = Infinity;
      for (let r = 0; r < c.length; r++) {
        let s = 0;
        for (let k = 0; k < d; k++) { const t = points[i * pd + k] - c[r][k]; s += t * t; }
        if (s < bestD) { bestD = s; best = r; }       // the first of equals, as np.argmin
      }
      out[i] = best;
    }
    return out;
  }
  // Quadrants: the corner face with the signs of (x, y); x == 0 or y == 0 go right and up.
  const corners = regions.centreIndex >= 0 ? c.slice(0, 4) : c;
  for (let i = 0; i < n; i++) {
    const x = points[i * pd], y = points[i * pd + 1];
    const sx = x >= 0 ? 1 : -1, sy = y >= 0 ? 1 : -1;
    const k = corners.findIndex((p) => p[0] === sx && p[1] === sy);
    out[i] = k < 0 ? 0 : k;
    if (regions.centreIndex >= 0 && Math.hypot(x, y) < regions.neutralRadius) {
      out[i] = regions.centreIndex;
    }
  }
  return out;
}

function blurKernel(sigma) {
  const r = Math.max(1, Math.ceil(3 * sigma));
  const k = [];
  for (let i = -r; i <= r; i++) k.push(Math.exp(-0.5 * (i / sigma) ** 2));
  const sum = k.reduce((a, b) => a + b, 0);
  return k.map((v) => v / sum);
}

// Blurred 2-D histogram (Float64Array bins * bins, row = y from -1, column = x) of n points of
// pd >= 2 axes over [-1, 1]^2, summing to 1 (all zeros for no points); the border is zero-padded.
export function densityGrid(points, n, pd, bins = DENSITY_BINS, sigma = DENSITY_SIGMA) {
  let h = new Float64Array(bins * bins);
  if (n === 0) return h;
  const cell = (v) => Math.min(Math.max(Math.trunc((v + 1) * 0.5 * bins), 0), bins - 1);
  for (let i = 0; i < n; i++) h[cell(points[i * pd + 1]) * bins + cell(points[i * pd])] += 1;
  if (sigma > 0) {
    const k = blurKernel(sigma), r = (k.length - 1) / 2;
    const at = (y, x) => (y < 0 || y >= bins || x < 0 || x >= bins ? 0 : h[y * bins + x]);
    const rows = new Float64Array((bins + 2 * r) * bins);       // blurred along x, padded in y
    for (let y = -r; y < bins + r; y++) {
      for (let x = 0; x < bins; x++) {
        let s = 0;
        for (let i = 0; i < k.length; i++) s += k[i] * at(y, x + i - r);
        rows[(y + r) * bins + x] = s;
      }
    }
    const out = new Float64Array(bins * bins);
    for (let y = 0; y < bins; y++) {
      for (let x = 0; x < bins; x++) {
        let s = 0;
        for (let i = 0; i < k.length; i++) s += k[i] * rows[(y + i) * bins + x];
        out[y * bins + x] = s;
      }
    }
    h = out;
  }
  const total = h.reduce((a, b) => a + b, 0);
  if (total > 0) for (let i = 0; i < h.length; i++) h[i] /= total;
  return h;
}

// The summary of a table at time t (s): over the active (not stale) participants, counts and
// shares per region, the mean point (zeros for an empty room) and the density grid.
export function summarise(points, stale, n, pd, regions, t = 0, bins = DENSITY_BINS) {
  const active = [];
  for (let i = 0; i < n; i++) if (!stale[i]) active.push(i);
  const k = active.length;
  const act = new Float64Array(k * pd);
  active.forEach((i, j) => { for (let a = 0; a < pd; a++) act[j * pd + a] = points[i * pd + a]; });
  const counts = new Array(regions.labels.length).fill(0);
  for (const r of classify(regions, act, k, pd)) counts[r] += 1;
  const shares = counts.map((c) => (k ? c / k : 0));
  const mean = new Array(pd).fill(0);
  for (let j = 0; j < k; j++) for (let a = 0; a < pd; a++) mean[a] += act[j * pd + a];
  if (k) for (let a = 0; a < pd; a++) mean[a] /= k;
  return { t, labels: regions.labels, n, nActive: k, nStale: n - k, counts, shares, mean,
    density: densityGrid(act, k, pd, bins), alerts: [] };
}

// The summary of a large room from the hub's SUMMARY (protocol.js's parse): the same fields as
// summarise's, counts in `regions`' order (matched by label), the 8 x 8 grid as the density
// (rows y from -1, as densityGrid's), and the hub's spread per axis. No participant is looked at.
export function fromHubSummary(hub, regions, t = 0) {
  const k = hub.participants - hub.quiet;
  const counts = regions.labels.map((label) => {
    const i = hub.labels.indexOf(label);
    return i >= 0 ? hub.counts[i] : 0;
  });
  const grid = Float64Array.from(hub.grid);
  const sum = grid.reduce((a, b) => a + b, 0);
  if (sum > 0) for (let i = 0; i < grid.length; i++) grid[i] /= sum;
  return { t, labels: regions.labels, n: hub.participants, nActive: k, nStale: hub.quiet,
    counts, shares: counts.map((c) => (k ? c / k : 0)), mean: k ? hub.mean.slice() :
      new Array(hub.mean.length).fill(0), density: grid, alerts: [], spread: hub.spread.slice(),
    hub: true, hubLabels: hub.labels };
}

// "share or more of the active room in region for hold seconds", from REGION[:SHARE[:SECONDS]].
export function parseRule(text) {
  const parts = String(text).split(":");
  if (!parts[0] || parts.length > 3) {
    throw new Error(`alert must look like REGION[:SHARE[:SECONDS]], got ${text}`);
  }
  const num = (s, dflt) => {
    if (s === undefined) return dflt;
    const v = Number(s);
    if (s.trim() === "" || !Number.isFinite(v)) {
      throw new Error(`alert share and seconds must be numbers, got ${text}`);
    }
    return v;
  };
  const rule = { region: parts[0], share: num(parts[1], DEFAULT_SHARE),
    hold: num(parts[2], DEFAULT_HOLD_S) };
  if (!(rule.share > 0 && rule.share <= 1)) {
    throw new Error(`alert share must be in (0, 1], got ${rule.share}`);
  }
  if (!(rule.hold >= 0)) throw new Error(`alert hold must be >= 0 s, got ${rule.hold}`);
  return rule;
}

export const pct = (v) => `${Math.round(v * 100)}%`;

export function describeRule(rule) {
  return `${pct(rule.share)} or more in ${rule.region} for ${rule.hold} s`;
}

// Rules against a stream of summaries: a rule fires once when its condition has held for
// `hold` s and stays active until the condition breaks; `events` lists every firing.
export class AlertMonitor {
  constructor(rules = []) {
    this.rules = rules;
    this.since = rules.map(() => null);
    this.isActive = rules.map(() => false);
    this.events = [];
  }

  get active() { return this.rules.filter((_, i) => this.isActive[i]); }

  // `heldSince(rule, r)`, when given: the time from which region r has held the rule's share,
  // from when each member entered it (EntryClock): "since" is that, not when this page began
  // watching, so it survives a reload of the page.
  update(summary, heldSince = null) {
    const fired = [];
    this.rules.forEach((rule, i) => {
      const r = summary.labels.indexOf(rule.region);
      const share = r >= 0 ? summary.shares[r] : 0;
      if (!(summary.nActive >= MIN_ACTIVE && share >= rule.share - 1e-12)) {
        this.since[i] = null;
        this.isActive[i] = false;
        return;
      }
      if (this.since[i] === null) this.since[i] = summary.t;
      const held = heldSince ? heldSince(rule, r) : null;
      if (held !== null && held < this.since[i]) this.since[i] = held;
      if (!this.isActive[i] && summary.t - this.since[i] >= rule.hold - 1e-9) {
        this.isActive[i] = true;
        fired.push({ t: summary.t, since: this.since[i], rule, share });
      }
    });
    this.events.push(...fired);
    return fired;
  }
}

// The mean point, at most one sample per `sampleS`, for the last `spanS` seconds.
export class MeanHistory {
  constructor(dims = 2, spanS = HISTORY_S, sampleS = SAMPLE_S) {
    this.dims = dims;
    this.spanS = spanS;
    this.sampleS = sampleS;
    this.capacity = Math.max(2, Math.round(spanS / sampleS));
    this.times = [];
    this.means = [];
    this.last = -Infinity;
  }

  add(t, mean) {
    if (t - this.last < this.sampleS * 0.999) return false;
    this.times.push(t);
    this.means.push(mean.slice(0, this.dims));
    if (this.times.length > this.capacity) { this.times.shift(); this.means.shift(); }
    this.last = t;
    return true;
  }
}

// When each participant entered the region it is in (seconds on the tracker's clock): seeded
// by the hub's ENTERED (a page that starts late, or reloads: protocol.md), then kept from the
// points this page sees. `heldSince` is the time region r has held k of its active members
// from: the k-th earliest entry among them.
export class EntryClock {
  constructor() {
    this.region = new Map();
    this.since = new Map();
    this.seeds = new Map();
  }

  seed(entries, t) {
    for (const [id, age] of entries) this.seeds.set(id, t - age);
  }

  update(ids, reg, t) {
    const here = new Set(ids);
    for (const id of [...this.region.keys()]) {
      if (!here.has(id)) { this.region.delete(id); this.since.delete(id); }
    }
    for (let i = 0; i < ids.length; i++) {
      const id = ids[i];
      const seed = this.seeds.get(id);
      if (this.region.get(id) !== reg[i]) {
        const first = !this.region.has(id);
        this.region.set(id, reg[i]);
        this.since.set(id, first && seed !== undefined ? Math.min(seed, t) : t);
      } else if (seed !== undefined) {
        this.since.set(id, Math.min(this.since.get(id), seed));   // (a seed after the first look)
      }
      if (seed !== undefined) this.seeds.delete(id);
    }
  }

  heldSince(ids, reg, stale, r, k) {
    if (k < 1) return null;
    const times = [];
    for (let i = 0; i < ids.length; i++) {
      if (reg[i] === r && !stale[i] && this.since.has(ids[i])) times.push(this.since.get(ids[i]));
    }
    if (times.length < k) return null;
    times.sort((a, b) => a - b);
    return times[k - 1];
  }
}

// Regions, summary, history and alerts for one room (as tracker.py's MoodTracker).
export class MoodTracker {
  constructor(regions, rules = []) {
    for (const rule of rules) {
      if (!regions.labels.includes(rule.region)) {
        throw new Error(`no region ${rule.region}; regions are ${regions.labels.join(", ")}`);
      }
    }
    this.regions = regions;
    this.monitor = new AlertMonitor(rules);
    this.history = new MeanHistory(regions.dims);
    this.latest = null;
    this.fired = [];
    this.entries = new EntryClock();
  }

  // `ids` (the rows' participant ids), when given, keep the entry times an alert's "since"
  // is read from.
  update(points, stale, n, pd, t, ids = null) {
    const s = summarise(points, stale, n, pd, this.regions, t);
    if (!ids) return this.updateFrom(s);
    const reg = classify(this.regions, points, n, pd);
    this.entries.update(ids, reg, t);
    return this.updateFrom(s, (rule, r) => this.entries.heldSince(ids, reg, stale, r,
      Math.ceil(rule.share * s.nActive - 1e-9)));
  }

  // A summary made elsewhere (fromHubSummary: a large room's) through the alerts and history.
  updateFrom(s, heldSince = null) {
    this.fired = this.monitor.update(s, heldSince);
    s.alerts = this.monitor.active.map((r) => r.region);
    if (s.nActive) this.history.add(s.t, s.mean);
    this.latest = s;
    return s;
  }

  // One line for a status bar: the active alerts with since when, or "" when all is calm.
  // (`t` of the summaries is performance.now() in seconds, as the grid's are.)
  statusLine() {
    const s = this.latest;
    if (!s || !this.monitor.active.length) return "";
    const m = this.monitor;
    return m.rules.map((r, i) => {
      if (!m.isActive[i]) return "";
      const since = m.since[i] !== null && typeof performance !== "undefined"
        ? tx("mood.since", { time: time(new Date(m.since[i] * 1000 + performance.timeOrigin),
          true) }) : "";
      // (The region in the page's language: the built-in sets' words, which they share.)
      return tx("mood.alert_rule", { region: label("paper", label("ekman3d", r.region)),
        share: percent(s.shares[s.labels.indexOf(r.region)]), limit: percent(r.share),
        s: r.hold }) + since;
    }).filter(Boolean).join("  |  ");
  }
}
