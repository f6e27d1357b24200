// Paging a large room (protocol.md, Subscriptions): which seats a grid shows, what it asks the
// hub for (the page plus a margin), and which of its table's rows are the page's. Pure: no DOM,
// no socket; the grids (view.js, grid-element.js) call it and send what it says.
//
// A room of at most LARGE_ROOM participants is shown whole, as before (the page subscribes to
// nothing). Past it, or when the hub says the room is past its full-view limit (ERROR FULL, or a
// SUMMARY to a viewer that never subscribed), the grid pages: it shows `size` seats from
// `offset` of the room's seat order and subscribes to them and a page either side (so a step of
// a page shows at once), at most MAX_WINDOW seats. A room that shrinks under SMALL_ROOM is shown
// whole again (a window of MAX_WINDOW from the first seat holds it all).
//
// Which window the table holds: the whole room (in seat order) until a SUBSCRIBE takes effect;
// the hub answers each SUBSCRIBE with its group's FULL frame at the next tick, so the first FULL
// frame after a SUBSCRIBE (not the snapshot that follows WELCOME) starts the new window. One
// SUBSCRIBE is in flight at a time, at most one every RESUBSCRIBE_S (the hub takes 5 a second).
import { MAX_WINDOW } from "./protocol.js";

export const LARGE_ROOM = 300;        // past this many participants a grid pages
export const SMALL_ROOM = 240;        // and shows the whole room again under this many
export const RESUBSCRIBE_S = 0.25;    // at most 4 SUBSCRIBEs a second
export const RETRY_S = 2.0;           // a SUBSCRIBE unanswered this long is sent again
export const PAGE_RADIUS_PX = 28;     // a page's faces' radius, CSS pixels
const WHOLE = Object.freeze({ offset: 0, count: Infinity });

// Python's str.casefold, near enough for an order: upper then lower case folds "ß" to "ss"
// and "ﬁ" to "fi" as casefold does; the final sigma (which lower case keeps at a word's end)
// to sigma.
export const caseFold = (s) => s.toUpperCase().toLowerCase().replace(/\u03c2/g, "\u03c3");

// Strings compared by code point (as Python compares them), not by UTF-16 unit.
function codePointCompare(a, b) {
  if (a === b) return 0;
  const n = Math.min(a.length, b.length);
  for (let i = 0; i < n; i++) {
    let x = a.charCodeAt(i), y = b.charCodeAt(i);
    if (x === y) continue;
    // Surrogates (astral code points) sort after the rest of the BMP.
    x = x >= 0xe000 ? x - 0x800 : x >= 0xd800 ? x + 0x2000 : x;
    y = y >= 0xe000 ? y - 0x800 : y >= 0xd800 ? y + 0x2000 : y;
    return x - y;
  }
  return a.length - b.length;
}

// The hub's seat order: the name's case fold, then the name, then the id.
export function seatCompare([idA, nameA], [idB, nameB]) {
  return codePointCompare(caseFold(nameA), caseFold(nameB)) ||
    codePointCompare(nameA, nameB) || idA - idB;
}

// "1,234" in the page's language.
const count = (n) => n.toLocaleString();

export class Pager {
  constructor() {
    this.paged = false;
    this.offset = 0;        // the page's first seat
    this.size = 1;          // seats on a page (what fits the screen)
    this.cols = 1;          // seats in a row (a wheel step)
    this.total = 0;         // participants in the room (the table's, or the SUMMARY's)
    this.quiet = 0;
    this.held = WHOLE;      // the window the table holds
    this.pending = null;    // a SUBSCRIBE sent and not yet answered: {offset, count, at}
    this.lastSent = -Infinity;
    this.snapshotDue = true; // the FULL frame after WELCOME is the join's snapshot
    this.subscribed = false; // this connection has sent a SUBSCRIBE
    this.moves = 0;
    this.sorted = null;     // the window's seat order: {version, order}
  }

  // A new connection (WELCOME): it holds the whole room (or nothing, past the limit) until it
  // subscribes again.
  connected() {
    this.held = WHOLE;
    this.pending = null;
    this.snapshotDue = true;
    this.subscribed = false;
    this.lastSent = -Infinity;
    this.sorted = null;
  }

  // A FULL frame: the join's snapshot, or the answer to the SUBSCRIBE in flight.
  fullFrame() {
    if (this.snapshotDue) { this.snapshotDue = false; return; }
    if (this.pending) { this.held = this.pending; this.pending = null; }
  }

  // The room's size, from the table (whole) or a SUMMARY; whether the grid pages changed.
  setTotal(total, quiet = this.quiet, fromSummary = false) {
    this.total = total;
    this.quiet = quiet;
    const was = this.paged;
    if (!this.paged && total > LARGE_ROOM) this.paged = true;
    else if (this.paged && fromSummary && total < SMALL_ROOM) this.paged = false;
    if (this.paged) this.clamp();
    else this.offset = 0;
    return was !== this.paged;
  }

  // The hub said the room is past its full-view limit.
  tooLarge() {
    const was = this.paged;
    this.paged = true;
    return !was;
  }

  // The screen's page: `size` seats, `cols` a row.
  setSize(size, cols) {
    this.size = Math.max(1, Math.min(size, MAX_WINDOW));
    this.cols = Math.max(1, Math.min(cols, this.size));
    this.clamp();
  }

  lastOffset() { return Math.max(0, this.total - this.size); }

  clamp() { this.offset = Math.max(0, Math.min(this.offset, this.lastOffset())); }

  // A key's move (PageDown, PageUp, Home, End), or `rows` rows down (negative: up); whether the
  // page moved.
  move(key, rows = 0) {
    if (!this.paged) return false;
    const before = this.offset;
    if (key === "PageDown") this.offset += this.size;
    else if (key === "PageUp") this.offset -= this.size;
    else if (key === "Home") this.offset = 0;
    else if (key === "End") this.offset = this.lastOffset();
    else this.offset += rows * this.cols;
    this.clamp();
    if (this.offset !== before) this.moves += 1;
    return this.offset !== before;
  }

  // What to subscribe to: the page and a page either side, at most MAX_WINDOW seats; a small
  // room that was paged: MAX_WINDOW seats from the first (the whole room).
  want() {
    if (!this.paged) return { offset: 0, count: MAX_WINDOW };
    const margin = Math.max(0, Math.min(this.size, Math.floor((MAX_WINDOW - this.size) / 2)));
    const offset = Math.max(0, this.offset - margin);
    return { offset, count: Math.min(MAX_WINDOW, this.size + 2 * margin) };
  }

  // The SUBSCRIBE to send now, or null: none needed (a small room never paged, or the hub has
  // or is getting it), one in flight, or too soon after the last (then `wait()` says when).
  due(now) {
    if (!this.paged && !this.subscribed) return null;
    const w = this.want();
    const target = this.pending || this.held;
    if (target.offset === w.offset && target.count === w.count) return null;
    if (this.pending && now - this.pending.at < RETRY_S) return null;
    if (now - this.lastSent < RESUBSCRIBE_S) return null;
    return w;
  }

  wait(now) { return Math.max(0, this.lastSent + RESUBSCRIBE_S - now); }

  // `w` (from due) went to the hub.
  sent(w, now) {
    this.pending = { ...w, at: now };
    this.lastSent = now;
    this.subscribed = true;
  }

  // The hub refused the SUBSCRIBE (ERROR RATE): it was not applied; try again later.
  refused() { this.pending = null; }

  // The page's rows of `rows` ({ids, names, stale, points}, pd axes): those of the table (in
  // seat order) whose seats are on the page, and `slots`, each one's cell on the page.
  // Whole (not paged): every row, in the table's order. `version` (the table's, which changes
  // with every join, leave or name) keeps the seat order between calls: points alone do not
  // sort the window again.
  page(rows, pd, version = null) {
    const n = rows.ids.length;
    if (!this.paged) return { ...rows, slots: [...rows.ids.keys()], cells: n };
    if (version === null || !this.sorted || this.sorted.version !== version ||
        this.sorted.order.length !== n) {
      const folded = rows.names.map(caseFold);
      const order = [...rows.ids.keys()].sort((a, b) =>
        codePointCompare(folded[a], folded[b]) || codePointCompare(rows.names[a], rows.names[b]) ||
        rows.ids[a] - rows.ids[b]);
      this.sorted = { version, order };
    }
    const order = this.sorted.order;
    const out = { ids: [], names: [], stale: [], slots: [], cells: this.size };
    const pts = [];
    order.forEach((row, k) => {
      const slot = this.held.offset + k - this.offset;
      if (slot < 0 || slot >= this.size) return;
      out.ids.push(rows.ids[row]);
      out.names.push(rows.names[row]);
      out.stale.push(rows.stale[row]);
      out.slots.push(slot);
      for (let a = 0; a < pd; a++) pts.push(rows.points[row * pd + a]);
    });
    out.points = Float32Array.from(pts);
    return out;
  }

  // Whether the hub has (or is getting) what the page wants: nothing more to send.
  settled() {
    if (!this.paged && !this.subscribed) return true;
    const w = this.want();
    const target = this.pending || this.held;
    return target.offset === w.offset && target.count === w.count;
  }

  // "faces 31 to 60 of 10,000" (the page as seats, from 1).
  words() {
    if (!this.paged) return "";
    if (!this.total) return "no faces yet";
    const last = Math.min(this.total, this.offset + this.size);
    return `faces ${count(this.offset + 1)} to ${count(last)} of ${count(this.total)}`;
  }
}

// The page's cells for a screen of w x h pixels: `cols` x `rows` of faces of at least
// `radius` pixels with `labelPx` under each for the name.
export function pageShape(w, h, radius, labelPx) {
  const cols = Math.max(1, Math.floor(w * 0.45 / radius));
  const rows = Math.max(1, Math.floor(h / (radius / 0.45 + labelPx)));
  return [cols, rows];
}

// Centres and radii (cols * rows * 3, as geometry.js's gridLayout: pixels, origin bottom
// left, y up) of the page's cells, row-major from the top left; topPx a band kept free at the
// top (a page line).
export function pageLayout(cols, rows, w, h, labelPx, topPx = 0) {
  const out = new Float32Array(cols * rows * 3);
  const availH = Math.max(h - topPx, 1);
  const cellW = w / cols, cellH = availH / rows;
  const radius = Math.max(0.45 * Math.min(cellW, cellH - labelPx), 1);
  for (let i = 0; i < cols * rows; i++) {
    out[i * 3] = ((i % cols) + 0.5) * cellW;
    out[i * 3 + 1] = availH - Math.floor(i / cols) * cellH - (cellH - labelPx) / 2;
    out[i * 3 + 2] = radius;
  }
  return out;
}

// The cells `slots` of `layout` (n * 3 each): where the page's rows sit.
export function pickSlots(layout, slots) {
  const out = new Float32Array(slots.length * 3);
  slots.forEach((s, i) => { out.set(layout.subarray(s * 3, s * 3 + 3), i * 3); });
  return out;
}

// Whether FRAME `msg`'s points or stale marks (records of 2 + dims bytes) touch one of `ids`
// (a Set: the faces on the page); the margins' changes do not need a draw.
export function touches(msg, ids, dims) {
  const size = 2 + dims;
  for (let i = 0; i + size <= msg.points.length; i += size) {
    if (ids.has((msg.points[i] << 8) | msg.points[i + 1])) return true;
  }
  return msg.stale.some((id) => ids.has(id));
}
