// The mood overview of the class grid, as emolink/receiver/moodpanel.py draws it: the emotion map
// (alerting regions tinted, density shading, region borders, a dot per participant, stale ones
// hollow, a label per region with its count and share), the room's mean point as a face with
// the spread beside it (neither while nobody is active: an empty room says "no one has joined
// yet"), a sparkline of the mean, the alerts with since when and who, and who needs attention.
// A click on a region lists who is in it. A large room's overview (drawHub) draws from the
// hub's SUMMARY: counts, the 8 x 8 density, the mean with its spread as a ring; a click on a
// region asks the hub for its members (onRegion), listed a page at a time (showMembers).
//
// Cost: the region picture (background, tint, borders) is made once per size and alert set;
// the density is a DENSITY_BINS x DENSITY_BINS image the browser scales (bilinear); dots and
// labels are a few canvas calls. Nothing is drawn when nothing changed.
import { faceRecords } from "./geometry.js";
import { DIR, label as setWord, LANG, list, percent, t as tx, time, tn } from "./i18n.js";
import { classify, DENSITY_BINS } from "./mood.js";
import { makeOffscreenRenderer } from "./offscreen.js";
import { cssSize, setText } from "./ui.js";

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
export const SPLIT_SPREAD = 0.6;    // a spread (RMS distance from the mean) above this is "split"
export const MAX_NAMES = 12;        // names listed in an alert or a region before "and N more"

const rgb = (c) => `rgb(${c.join(",")})`;

// The map's inset in canvas pixels: a dot at the edge of the map shows whole.
export function mapInset(dpr = 1) {
  return Math.ceil((DOT_RADIUS_PX + 1) * dpr);
}

// Pixel (column, row) of map point (x, y) on a size-pixel canvas whose map is inset by m.
export function mapPixel(x, y, size, m = 0) {
  const span = size - 1 - 2 * m;
  const clamp = (v) => Math.min(Math.max(Math.round(v), m), size - 1 - m);
  return [clamp(m + (x + 1) * 0.5 * span), clamp(m + (1 - (y + 1) * 0.5) * span)];
}

// Map point of canvas pixel (col, row), the inverse of mapPixel.
export function pixelPoint(col, row, size, m = 0) {
  const span = Math.max(size - 1 - 2 * m, 1);
  return [(col - m) / span * 2 - 1, 1 - (row - m) / span * 2];
}

// The region index of every cell of a side x side grid (row 0 at the top), a third axis at 0.
export function regionMap(regions, side) {
  const pts = new Float64Array(side * side * regions.dims);
  for (let row = 0; row < side; row++) {
    for (let col = 0; col < side; col++) {
      const i = (row * side + col) * regions.dims;
      pts[i] = (col + 0.5) / side * 2 - 1;
      pts[i + 1] = 1 - (row + 0.5) / side * 2;
    }
  }
  return classify(regions, pts, side * side, regions.dims);
}

// The region picture: background, alerting regions tinted, region borders, the axes.
function regionPicture(regions, side, alerting) {
  const c = document.createElement("canvas");
  c.width = c.height = side;
  const ctx = c.getContext("2d");
  const img = ctx.createImageData(side, side);
  const px = img.data;
  const reg = regionMap(regions, side);
  const mid = side >> 1;
  for (let row = 0; row < side; row++) {
    for (let col = 0; col < side; col++) {
      const i = row * side + col;
      let v = MAP_BG;
      if (alerting.has(reg[i])) v = MAP_BG.map((u, k) => 0.55 * u + 0.45 * ALERT[k]);
      const edge = (col > 0 && reg[i] !== reg[i - 1]) || (row > 0 && reg[i] !== reg[i - side]);
      if (edge || row === mid || col === mid || row === 0 || col === 0 || row === side - 1 ||
          col === side - 1) v = GRID;
      px[i * 4] = v[0]; px[i * 4 + 1] = v[1]; px[i * 4 + 2] = v[2]; px[i * 4 + 3] = 255;
    }
  }
  ctx.putImageData(img, 0, 0);
  return c;
}

// The spread of the active points: the RMS distance from their mean (0 when all agree).
export function spread(points, stale, n, pd, mean) {
  let s = 0, k = 0;
  for (let i = 0; i < n; i++) {
    if (stale[i]) continue;
    for (let a = 0; a < Math.min(pd, 2); a++) s += (points[i * pd + a] - mean[a]) ** 2;
    k += 1;
  }
  return k ? Math.sqrt(s / k) : 0;
}

// Each map axis in words from the regions' faces (never a fixed pleasure/arousal): the paper's
// x runs from "surprise, sadness" (-1) to "happy, anger" (+1).
export function axisWords(regions) {
  const comma = tx("report.comma");
  return ["x", "y", "z"].slice(0, regions.dims).map((axis, j) => {
    const neg = regions.labels.filter((_, k) => regions.centres[k][j] <= -0.3).map(word);
    const pos = regions.labels.filter((_, k) => regions.centres[k][j] >= 0.3).map(word);
    return tx("report.axis", { axis, low: neg.join(comma) || tx("report.low"),
      high: pos.join(comma) || tx("report.high") });
  }).join(tx("mood.semicolon"));
}

export const EMPTY_TEXT = tx("grid.empty");   // the room before the class arrives

// A region's label in the page's language (the teaching set's words: the paper's sets share
// theirs), else the label itself.
export const word = (lb) => setWord("paper", setWord("ekman3d", lb));

// A region's label as a word about people: "sadness" -> "sad".
const ADJECTIVES = { happy: "happy", surprise: "surprised", anger: "angry", sadness: "sad",
  neutral: "neutral", fear: "afraid", disgust: "disgusted", contempt: "contemptuous" };
// (In English an adjective; in another language the region's word, as its catalog says.)
export const feeling = (label) => (LANG === "en" ? ADJECTIVES[label] || label : word(label));
const NUMBERS = tx("mood.count_words").split(",");
export const GROUP_SHARE = 0.25;    // a region holding this share of the active is a group

// The room in words, for a teacher: where most are, and whether the room is split into groups
// (the mean of a split room is no one's mood). The numbers are in numberWords (a tooltip).
export function moodWords(s, sp) {
  const order = s.labels.map((_, k) => k).sort((a, b) => s.shares[b] - s.shares[a]);
  const top = order[0];
  const share = s.shares[top];
  const f = feeling(s.labels[top]);
  const most = share >= 0.8 ? tx("mood.almost_all", { feeling: f })
    : share >= 0.5 ? tx("mood.most", { feeling: f })
      : tx("mood.largest", { feeling: f, share: percent(share) });
  const groups = order.filter((k) => s.shares[k] >= GROUP_SHARE);
  if (sp > SPLIT_SPREAD && groups.length >= 2) {
    const words = groups.map((k) => feeling(s.labels[k]));
    return tn("mood.split", groups.length, { most, n: NUMBERS[groups.length] || groups.length,
      groups: list(words) });
  }
  return sp < 0.25 && share >= 0.5 ? tx("mood.close", { most }) : most;
}

// The statistics behind moodWords, as numbers: the overview's tooltip.
export function numberWords(s, sp) {
  if (!s.nActive) return "";
  return tx("mood.numbers", { mean: s.mean.map((v) => `${v >= 0 ? "+" : ""}${v.toFixed(2)}`)
    .join(", "), spread: sp.toFixed(2), limit: SPLIT_SPREAD });
}

// The overview's title: who is counted and the room in words, or why there are no words (an
// empty room's mean is not neutral, and an all-quiet one's is old news).
export function titleWords(s, sp) {
  const mood = tx("mood.label");
  if (!s.n) return `${mood}  |  ${EMPTY_TEXT}`;
  const counts = `${mood}  |  ${tx("mood.counts", { active: s.nActive, stale: s.nStale })}`;
  if (!s.nActive) return `${counts}  |  ${tx("mood.no_active")}`;
  return `${counts}  |  ${moodWords(s, sp)}`;
}

// Dots at one point (within `near` pixels of a group's first) are one dot with a count: three
// students at one point are "3", not one dot. Returns [{cx, cy, n, stale}] (stale only if
// every one there is).
export function dotGroups(points, stale, n, pd, size, m, near = 0) {
  const groups = [];
  const at = new Map();
  for (let i = 0; i < n; i++) {
    const [cx, cy] = mapPixel(points[i * pd], points[i * pd + 1], size, m);
    let g = at.get(`${cx},${cy}`);
    if (!g && near > 0) {
      g = groups.find((o) => (o.cx - cx) ** 2 + (o.cy - cy) ** 2 <= near * near);
    }
    if (g) { g.n += 1; g.stale = g.stale && !!stale[i]; continue; }
    g = { cx, cy, n: 1, stale: !!stale[i] };
    groups.push(g);
    at.set(`${cx},${cy}`, g);
  }
  return groups;
}

// Each name isolated (FSI ... PDI): a right-to-left name, or two in a row, cannot reorder the
// text around it (the list's commas, "and 3 more", the region and the percentage before it).
const isolate = (name) => `\u2068${name}\u2069`;

export function listNames(names) {
  const comma = tx("report.comma");
  if (names.length <= MAX_NAMES) return names.map(isolate).join(comma);
  return tx("report.and_more", { names: names.slice(0, MAX_NAMES).map(isolate).join(comma),
    n: names.length - MAX_NAMES });
}

const clock = (ms) => time(new Date(ms), true);     // 24-hour in every language

export class MoodView {
  // els: {panel, title, map, region, face, spark, status, attention} elements of view.html.
  constructor(els, force2d = false) {
    this.els = els;
    this.ctx = els.map.getContext("2d");
    this.spark = els.spark.getContext("2d");
    this.renderer = makeOffscreenRenderer(els.face, force2d);
    this.renderer.background = PANEL.map((v) => v / 255);
    this.renderer.onFail = () => { this.faceKey = ""; };   // drawn again at the next update
    this.density = document.createElement("canvas");
    this.density.width = this.density.height = DENSITY_BINS;
    this.densityCtx = this.density.getContext("2d");
    this.picture = null;
    this.pictureKey = "";
    this.mapKey = "";
    this.sparkKey = "";
    this.faceKey = "";
    this.chosen = -1;             // the region clicked, or -1
    this.rows = null;
    this.tracker = null;
    this.summary = null;
    this.hub = null;              // a large room: {mean, spread} of the hub's SUMMARY
    this.members = null;          // the last MEMBERS page shown
    this.onRegion = null;         // (hub region index, offset) -> ask the hub for a page
    els.map.addEventListener("click", (ev) => this.choose(ev));
    if (els.membersPrev) {
      els.membersPrev.addEventListener("click", () => this.membersPage(-1));
      els.membersNext.addEventListener("click", () => this.membersPage(1));
    }
  }

  reset() { this.pictureKey = this.mapKey = this.sparkKey = this.faceKey = ""; }

  // The canvas's size in device pixels, set on it unless a worker draws it (offscreen.js).
  fit(canvas, offscreen = false) {
    const dpr = window.devicePixelRatio || 1;
    const [cw, ch] = cssSize(canvas);
    const w = Math.max(1, Math.round(cw * dpr));
    const h = Math.max(1, Math.round(ch * dpr));
    if (!offscreen && (canvas.width !== w || canvas.height !== h)) {
      canvas.width = w; canvas.height = h;
    }
    return [w, h, dpr];
  }

  // Draw summary s of tracker for rows {ids, names, stale, points} (pd axes); model draws the
  // mean. Returns whether anything was drawn.
  draw(tracker, s, rows, pd, model) {
    this.tracker = tracker; this.summary = s; this.rows = rows; this.pd = pd;
    if (this.hub) { this.hub = null; this.chosen = -1; this.members = null; this.reset(); }
    this.showMemberButtons();
    const { points, stale, names } = rows;
    const n = names.length;
    const sp = spread(points, stale, n, pd, s.mean);
    setText(this.els.title, titleWords(s, sp));
    this.els.title.title = numberWords(s, sp);
    const reg = classify(tracker.regions, points, n, pd);
    setText(this.els.status, this.alertWords(tracker, reg, names, stale) || tx("mood.no_alerts"));
    this.els.status.classList.toggle("bad", s.alerts.length > 0);
    const quiet = names.filter((_, i) => stale[i]);
    const inAlert = names.filter((_, i) => !stale[i] &&
      s.alerts.includes(tracker.regions.labels[reg[i]]));
    setText(this.els.attention, inAlert.length + quiet.length ? tx("mood.attention", { what:
      [inAlert.length ? tx("mood.in_alert", { regions: s.alerts.map(word).join(tx("report.comma")),
        names: listNames(inAlert) }) : "",
      quiet.length ? tx("mood.quiet", { names: listNames(quiet) }) : ""].filter(Boolean)
        .join(tx("mood.semicolon")) }) : "");
    this.showRegion(reg, names, stale);
    let drew = this.drawMap(tracker, s, points, stale, pd);
    drew = this.drawSpark(tracker.history) || drew;
    return this.drawFace(s.nActive ? s.mean : null, model) || drew;
  }

  // "ALERT sadness 60% since 10:42:05: Aiko, Ben, ..." for each active alert.
  alertWords(tracker, reg, names, stale) {
    const m = tracker.monitor, s = tracker.latest;
    if (!s) return "";
    return m.rules.map((rule, i) => {
      if (!m.isActive[i]) return "";
      const r = tracker.regions.labels.indexOf(rule.region);
      const who = names.filter((_, j) => !stale[j] && reg[j] === r);
      const at = m.since[i] !== null ? m.since[i] * 1000 + performance.timeOrigin : null;
      const since = at !== null ? tx("mood.since", { time: clock(at) }) : "";
      return tx("mood.alert", { region: word(rule.region), share: percent(s.shares[r]), since,
        names: listNames(who) });
    }).filter(Boolean).join("  |  ");
  }

  // A large room's overview from summary s (fromHubSummary: counts, mean, spread, density);
  // no dots, no names but the region's members asked for. Returns whether anything was drawn.
  drawHub(tracker, s, pd, model) {
    this.tracker = tracker; this.summary = s; this.pd = pd;
    this.rows = { ids: [], names: [], stale: [], points: new Float32Array(0) };
    this.hub = { mean: s.mean, spread: s.spread };
    const sp = s.nActive ? Math.hypot(s.spread[0], s.spread[1]) : 0;
    setText(this.els.title, titleWords(s, sp));
    this.els.title.title = numberWords(s, sp);
    const alerts = s.alerts.map((a) => {
      const k = tracker.regions.labels.indexOf(a);
      return tx("mood.alert_hub", { region: word(a), share: percent(s.shares[k]), n: s.counts[k] });
    });
    setText(this.els.status, alerts.join("  |  ") || tx("mood.no_alerts"));
    this.els.status.classList.toggle("bad", s.alerts.length > 0);
    const inAlert = s.alerts.map((a) => tx("mood.n_in", {
      n: s.counts[tracker.regions.labels.indexOf(a)], region: word(a) }));
    setText(this.els.attention, inAlert.length + s.nStale ? tx("mood.attention", { what:
      [...inAlert, s.nStale ? tx("mood.n_quiet", { n: s.nStale }) : ""].filter(Boolean)
        .join(tx("mood.semicolon")) }) : "");
    if (this.chosen < 0) this.showRegion([], [], []);
    let drew = this.drawMap(tracker, s, this.rows.points, [], pd);
    drew = this.drawSpark(tracker.history) || drew;
    return this.drawFace(s.nActive ? s.mean : null, model) || drew;
  }

  // The hub's index of region k (the page's): SUMMARY's labels are the hub's order.
  hubRegion(k) {
    const labels = this.summary && this.summary.hubLabels;
    return labels ? labels.indexOf(this.tracker.regions.labels[k]) : k;
  }

  // A MEMBERS page from the hub: the chosen region's names, from `offset`, of `total`.
  showMembers(m) {
    if (!this.hub || this.chosen < 0 || m.region !== this.hubRegion(this.chosen)) return;
    this.members = m;
    const label = word(this.tracker.regions.labels[this.chosen]);
    const names = m.members.map(([, name]) => `\u2068${name}\u2069`);
    const span = m.members.length ? tx("mood.range", { a: m.offset + 1,
      b: m.offset + m.members.length, total: m.total }) : "";
    setText(this.els.region, tx("mood.region", { region: label, names: m.total
      ? names.join(tx("report.comma")) || tx("mood.no_more") : tx("mood.nobody") }) + span);
    this.showMemberButtons();
  }

  showMemberButtons() {
    if (!this.els.members) return;
    const m = this.members;
    const on = Boolean(this.hub && this.chosen >= 0 && m);
    this.els.members.hidden = !on;
    if (!on) return;
    this.els.membersPrev.disabled = m.offset === 0;
    this.els.membersNext.disabled = m.offset + m.members.length >= m.total;
  }

  // The next (+1) or previous (-1) page of the chosen region's members.
  membersPage(step) {
    const m = this.members;
    if (!m || !this.onRegion) return;
    const size = Math.max(m.members.length, this.pageSize || 1);
    this.pageSize = size;
    this.onRegion(m.region, Math.max(0, m.offset + step * size));
  }

  // A click on the map picks the region under it (again: none) and lists who is in it.
  choose(ev) {
    if (!this.tracker) return;
    const r = this.els.map.getBoundingClientRect();
    const size = this.els.map.width, dpr = window.devicePixelRatio || 1;
    const [x, y] = pixelPoint((ev.clientX - r.left) * dpr, (ev.clientY - r.top) * dpr, size,
      mapInset(dpr));
    const pt = new Float64Array(this.tracker.regions.dims);
    pt[0] = x; pt[1] = y;
    const k = classify(this.tracker.regions, pt, 1, pt.length)[0];
    this.chosen = this.chosen === k ? -1 : k;
    this.members = null;
    this.pageSize = 0;
    if (this.hub) {                        // a large room: the hub says who is there
      const label = word(this.tracker.regions.labels[k]);
      if (this.chosen >= 0 && this.onRegion) {
        setText(this.els.region, tx("mood.asking", { region: label }));
        this.onRegion(this.hubRegion(k), 0);
      } else {
        this.showRegion([], [], []);
      }
      this.showMemberButtons();
      this.mapKey = "";
      this.drawMap(this.tracker, this.summary, this.rows.points, [], this.pd);
      return;
    }
    const { points, names, stale } = this.rows;
    this.showRegion(classify(this.tracker.regions, points, names.length, this.pd), names, stale);
    this.mapKey = "";
    this.drawMap(this.tracker, this.summary, points, stale, this.pd);
  }

  showRegion(reg, names, stale) {
    if (!this.tracker) return;
    if (this.chosen < 0) {
      setText(this.els.region, tx("mood.hint", { axes: axisWords(this.tracker.regions) }));
      return;
    }
    const label = word(this.tracker.regions.labels[this.chosen]);
    const who = names.filter((_, i) => reg[i] === this.chosen).sort((a, b) => a.localeCompare(b));
    const quiet = names.filter((_, i) => reg[i] === this.chosen && stale[i]).length;
    setText(this.els.region, tx("mood.region", { region: label, names: who.length
      ? listNames(who) : tx("mood.nobody") }) + (quiet ? ` (${tx("mood.n_quiet", { n: quiet })})`
      : ""));
  }

  drawMap(tracker, s, points, stale, pd) {
    const [w, h, dpr] = this.fit(this.els.map);
    const size = Math.min(w, h);
    const m = mapInset(dpr);
    const alerting = new Set(s.alerts.map((a) => tracker.regions.labels.indexOf(a)));
    const pkey = `${size}:${m}:${[...alerting].join(",")}:${tracker.regions.labels.join(",")}`;
    const hubKey = this.hub ? `${this.hub.mean.join(",")}:${this.hub.spread.join(",")}:` +
      `${Array.from(s.density).join(",")}` : "";
    const key = `${pkey}:${this.chosen}:${Array.from(points).join(",")}:${stale.join(",")}:` +
      `${s.counts.join(",")}:${hubKey}`;
    if (key === this.mapKey) return false;
    this.mapKey = key;
    if (pkey !== this.pictureKey) {
      this.pictureKey = pkey;
      this.picture = regionPicture(tracker.regions, size - 2 * m, alerting);
    }
    const ctx = this.ctx;
    ctx.fillStyle = rgb(PANEL);
    ctx.fillRect(0, 0, w, h);
    ctx.drawImage(this.picture, m, m);
    this.drawDensity(s.density, m, size - 2 * m);
    if (this.hub && s.nActive) this.drawMean(this.hub, size, m, dpr);   // under the labels
    const r = DOT_RADIUS_PX * dpr;
    const groups = dotGroups(points, stale, stale.length, pd, size, m, r);
    // Labels first, each moved off the dots (up or down a line at a time) when one is under
    // it: the neutral label sits where neutral students' dots are.
    ctx.font = `${12 * dpr}px system-ui, sans-serif`;
    ctx.textAlign = "center";
    ctx.textBaseline = "middle";
    this.labelRects = [];
    tracker.regions.centres.forEach((c, k) => {
      const x = (1 + LABEL_PULL * c[0]) * size / 2;
      const text = `${word(s.labels[k])} ${s.counts[k]} (${percent(s.shares[k])})`;
      const tw = ctx.measureText(text).width;
      const lh = 16 * dpr;
      const hits = (y) => groups.some((g) => g.cx + r + 2 * dpr > x - tw / 2 - 3 * dpr &&
        g.cx - r - 2 * dpr < x + tw / 2 + 3 * dpr && g.cy + r + 2 * dpr > y - lh / 2 &&
        g.cy - r - 2 * dpr < y + lh / 2);
      const y0 = (1 - LABEL_PULL * c[1]) * size / 2;
      let y = y0;
      for (const step of [0, 1, -1, 2, -2, 3, -3]) {
        const yy = y0 + step * lh;
        if (yy - lh / 2 < m || yy + lh / 2 > size - m) continue;
        if (!hits(yy)) { y = yy; break; }
      }
      this.labelRects.push([x - tw / 2 - 3 * dpr, y - lh / 2, tw + 6 * dpr, lh]);
      ctx.fillStyle = "rgba(24,26,33,0.75)";          // a backing so the label stays readable
      ctx.fillRect(x - tw / 2 - 3 * dpr, y - 8 * dpr, tw + 6 * dpr, 16 * dpr);
      ctx.fillStyle = LABEL;
      ctx.fillText(text, x, y);
      if (k === this.chosen) {
        ctx.strokeStyle = LABEL;
        ctx.lineWidth = dpr;
        ctx.strokeRect(x - tw / 2 - 3 * dpr, y - 8 * dpr, tw + 6 * dpr, 16 * dpr);
      }
    });
    this.dots = [];
    ctx.font = `bold ${10 * dpr}px system-ui, sans-serif`;
    for (const g of groups) {
      // More than one at a point: a larger dot with the count on it, kept inside the map.
      const rad = g.n > 1 ? Math.min(r * (1.6 + 0.2 * Math.min(g.n, 5)), m + r) : r;
      // Clamped inside the map: a group at a corner shows whole, on the map, not half off it.
      const lo = g.n > 1 ? m + rad : rad, hi = size - 1 - lo;
      const cx = Math.min(Math.max(g.cx, lo), hi), cy = Math.min(Math.max(g.cy, lo), hi);
      ctx.beginPath();
      if (g.stale) {
        ctx.strokeStyle = rgb(STALE);
        ctx.lineWidth = 1.5 * dpr;
        ctx.arc(cx + 0.5, cy + 0.5, rad - 0.75 * dpr, 0, 2 * Math.PI);
        ctx.stroke();
      } else {
        ctx.fillStyle = rgb(DOT);
        ctx.arc(cx + 0.5, cy + 0.5, rad, 0, 2 * Math.PI);
        ctx.fill();
      }
      if (g.n > 1) {
        ctx.fillStyle = g.stale ? rgb(STALE) : rgb(PANEL);
        ctx.fillText(String(g.n), cx + 0.5, cy + 0.5 + 0.5 * dpr);
      }
      this.dots.push({ cx, cy, r: rad, n: g.n, stale: g.stale });
    }
    this.mapSize = size;
    return true;
  }

  // A large room's mean point on the map, with an ellipse one spread (sd per axis) around it.
  drawMean({ mean, spread }, size, m, dpr) {
    const ctx = this.ctx;
    const [cx, cy] = mapPixel(mean[0], mean[1], size, m);
    const span = (size - 1 - 2 * m) / 2;
    ctx.strokeStyle = rgb(DOT);
    ctx.lineWidth = 1.5 * dpr;
    ctx.setLineDash([4 * dpr, 3 * dpr]);
    ctx.beginPath();
    ctx.ellipse(cx, cy, Math.max(spread[0] * span, dpr), Math.max(spread[1] * span, dpr), 0, 0,
      2 * Math.PI);
    ctx.stroke();
    ctx.setLineDash([]);
    ctx.beginPath();
    ctx.fillStyle = rgb(DOT);
    ctx.arc(cx, cy, DOT_RADIUS_PX * dpr, 0, 2 * Math.PI);
    ctx.fill();
    this.meanAt = [cx, cy];
  }

  // The density as a coarse image, scaled by the browser with bilinear filtering.
  drawDensity(d, at, side) {
    let dmax = 0;
    for (const v of d) dmax = Math.max(dmax, v);
    if (!(dmax > 0)) return;
    const b = Math.round(Math.sqrt(d.length)) || DENSITY_BINS;    // 24 (the page's), 8 (hub's)
    if (this.density.width !== b) this.density.width = this.density.height = b;
    const img = this.densityCtx.createImageData(b, b);
    for (let row = 0; row < b; row++) {
      for (let col = 0; col < b; col++) {
        const v = d[(b - 1 - row) * b + col];              // row 0 of the image is y = +1
        const i = (row * b + col) * 4;
        img.data[i] = DENSITY[0]; img.data[i + 1] = DENSITY[1]; img.data[i + 2] = DENSITY[2];
        img.data[i + 3] = Math.round(255 * DENSITY_ALPHA * Math.sqrt(Math.max(v, 0) / dmax));
      }
    }
    this.densityCtx.putImageData(img, 0, 0);
    this.ctx.imageSmoothingEnabled = true;
    this.ctx.drawImage(this.density, at, at, side, side);
  }

  // The mean's x (blue) and y (orange) over the history's span, newest at the right, over a
  // time axis: a tick a minute, "5 min ago" at the left and "now" at the right. Right to left
  // (an Arabic page) time runs the other way: "now" and the newest at the left.
  drawSpark(history) {
    const [w, h, dpr] = this.fit(this.els.spark);
    const t = history.times;
    const key = `${w}x${h}:${t.length}:${t[t.length - 1]}`;
    if (key === this.sparkKey) return false;
    this.sparkKey = key;
    const c = this.spark;
    const span = history.capacity * history.sampleS;
    const axisH = Math.round(12 * dpr);               // the time axis under the lines
    const ph = Math.max(1, h - axisH);
    c.fillStyle = rgb(MAP_BG);
    c.fillRect(0, 0, w, ph);
    c.fillStyle = rgb(PANEL);
    c.fillRect(0, ph, w, h - ph);
    c.fillStyle = rgb(GRID);
    c.fillRect(0, ph >> 1, w, Math.max(1, Math.round(dpr)));
    const rtl = DIR === "rtl";
    const at = (age) => (rtl ? age / span : 1 - age / span) * (w - 1);   // x of an age, s
    const minutes = Math.round(span / 60);
    const ticks = [];
    for (let k = 0; k <= minutes; k++) {
      const x = Math.round(at(k * 60));
      c.fillRect(Math.min(x, w - Math.max(1, Math.round(dpr))), ph, Math.max(1, Math.round(dpr)),
        Math.round(3 * dpr));
      ticks.push(k);
    }
    c.font = `${9 * dpr}px system-ui, sans-serif`;
    c.fillStyle = "#b4b6c0";
    c.textBaseline = "bottom";
    c.direction = DIR;
    const ago = minutes >= 1 ? tx("mood.min_ago", { n: minutes })
      : tx("mood.s_ago", { n: Math.round(span) });
    const now = tx("mood.now");
    c.textAlign = rtl ? "right" : "left";
    c.fillText(ago, rtl ? w : 0, h);
    c.textAlign = rtl ? "left" : "right";
    c.fillText(now, rtl ? 0 : w, h);
    this.sparkAxis = [ago, now, ticks.length];
    this.sparkNewest = rtl ? "left" : "right";          // the side "now" is on
    if (t.length >= 2) {
      const t1 = t[t.length - 1];
      for (const [axis, colour] of [[0, LINE_X], [1, LINE_Y]]) {
        c.strokeStyle = rgb(colour);
        c.lineWidth = 1.5 * dpr;
        c.beginPath();
        t.forEach((ti, j) => {
          const x = at(t1 - ti);
          const y = (1 - (history.means[j][axis] + 1) * 0.5) * (ph - 1);
          if (j === 0) c.moveTo(x, y); else c.lineTo(x, y);
        });
        c.stroke();
      }
    }
    return true;
  }

  // The mean point as a face; none (mean null) while nobody is active.
  drawFace(mean, model) {
    const [w, h] = this.fit(this.renderer.canvas, this.renderer.offscreen);
    const key = `${w}x${h}:${model ? model.id : ""}:${mean ? mean.join(",") : "none"}`;
    if (key === this.faceKey) return false;
    this.faceKey = key;
    if (!model || !mean || model.dims > mean.length) { this.renderer.clear(w, h); return true; }
    const at = Float32Array.from(mean.slice(0, model.dims));
    const rec = faceRecords(model.physical(at, 1), [w / 2, h / 2, 0.45 * Math.min(w, h)], [1], 1);
    this.renderer.draw(rec, 1, w, h);
    return true;
  }
}
