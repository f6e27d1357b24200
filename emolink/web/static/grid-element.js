import { Receiver } from "./emolink.js";
import { ERROR, frameChanges, subscribe } from "./protocol.js";
import { EmolinkElement, FIRST_STEP_S, LINK_ATTRIBUTES, reducedMotion, STALE_BRIGHTNESS }
  from "./element.js";
import { faceRecords, gridLayout } from "./geometry.js";
import { isolate } from "./i18n.js";
import { PAGE_RADIUS_PX, pageLayout, pageShape, Pager, pickSlots, touches } from "./pager.js";
import { makeRenderer } from "./renderer.js";
import { Smoother } from "./smoothing.js";

export const PAGE_KEYS = ["PageUp", "PageDown", "Home", "End"];
export const PAGE_LINE_PX = 20;       // a paged grid's line at the top, CSS px

// The grid's Receiver: also passes on the lecture's messages (protocol.md, Subscriptions) as
// events, "summary" and "members" {msg}, and the hub's errors after WELCOME, "hub-error" {msg}.
class GridReceiver extends Receiver {
  message(msg) {
    if (msg.type === "summary" || msg.type === "members") this.emit(msg.type, { msg });
    else if (msg.type === "error" && this.client.welcome) this.emit("hub-error", { msg });
    super.message(msg);
  }

  subscribe(window) { return this.client.sendIfJoined(subscribe(window)); }
}

// <emolink-grid hub room [token]>: every participant as a face with the name under it, stale
// ones dimmed (all of them while the link is down). The `receiver` property is the Receiver.
// A large room (pager.js) is paged: the grid shows a page of the seat order, subscribes to it
// and a page either side, and PageUp/PageDown/Home/End (the element takes focus) or the wheel
// move it; a line at the top says "faces 31 to 60 of 10,000, 12 quiet" (the hub's SUMMARY) and
// a live region speaks the page when it moves. Event "emolink-page" {paged, offset, size,
// total, quiet} when any of these changes. Its words are in its language (element.js, `lang`):
// "10,000人中 31〜60人目、反応なし12人".
export class EmolinkGrid extends EmolinkElement {
  static observedAttributes = [...LINK_ATTRIBUTES, "lang"];

  constructor() {
    super();
    this.facesCanvas = document.createElement("canvas");
    this.facesCanvas.setAttribute("part", "faces");
    this.labelsCanvas = document.createElement("canvas");
    this.labelsCanvas.setAttribute("role", "img");
    this.statusEl = document.createElement("div");
    this.statusEl.className = "status";
    this.statusEl.setAttribute("role", "status");
    this.pageEl = document.createElement("div");
    this.pageEl.className = "status page";
    this.pageEl.setAttribute("aria-hidden", "true");    // the live region says it, on moves
    this.announceEl = document.createElement("div");
    this.announceEl.className = "sr-only";
    this.announceEl.setAttribute("aria-live", "polite");
    this.root.append(this.facesCanvas, this.labelsCanvas, this.statusEl, this.pageEl,
      this.announceEl);
    this.pager = new Pager();
    this.cellLayout = new Float32Array(0);
    this.shownNames = [];
    this.shownIds = new Set();
    this.subscribeTimer = null;
    this.pageKey = "";
    this.wheelRows = 0;
    this.addEventListener("keydown", (ev) => {
      if (!PAGE_KEYS.includes(ev.key) || ev.ctrlKey || ev.metaKey || ev.altKey) return;
      if (this.movePage(ev.key) || this.pager.paged) ev.preventDefault();
    });
    this.addEventListener("wheel", (ev) => {
      if (!this.pager.paged) return;
      ev.preventDefault();
      this.wheelRows += ev.deltaY / (ev.deltaMode === 1 ? 3 : 100);
      const rows = Math.trunc(this.wheelRows);
      if (rows) { this.wheelRows -= rows; this.movePage(null, rows); }
    }, { passive: false });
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
    if (!this.hasAttribute("tabindex")) this.tabIndex = 0;    // the page keys
    this.pager = new Pager();
    const receiver = new GridReceiver(opts);
    this.follow(receiver, this.statusEl);
    for (const t of ["model", "state", "watchers"]) {
      receiver.addEventListener(t, () => this.redraw());
    }
    receiver.addEventListener("joined", () => {
      this.pager.connected();
      this.syncSubscription();
      this.redraw();
    });
    receiver.addEventListener("frame", (e) => {    // a heartbeat changes nothing: no draw
      const frame = e.detail.frame;
      if (frame.full) this.pager.fullFrame();
      if (!this.pager.paged && this.pager.held.count === Infinity) {
        this.pagingChanged(this.pager.setTotal(receiver.table.people.size));
      }
      if (!frameChanges(frame)) return;             // a heartbeat
      if (!this.pager.paged || frame.full || frame.joins.length || frame.leaves.length ||
          touches(frame, this.shownIds, receiver.table.dims)) this.redraw();   // not margins'
    });
    receiver.addEventListener("summary", (e) => {
      const m = e.detail.msg;
      this.pagingChanged(this.pager.setTotal(m.participants, m.quiet, true));
      this.showPage();
    });
    receiver.addEventListener("hub-error", (e) => {
      if (e.detail.msg.code === ERROR.FULL) this.pagingChanged(this.pager.tooLarge());
      else if (e.detail.msg.code === ERROR.RATE) this.pager.refused();
    });
  }

  // -- a large room: paging ---------------------------------------------------------------------

  get paging() {
    const p = this.pager;
    return { paged: p.paged, offset: p.offset, size: p.size, total: p.total, quiet: p.quiet,
      held: { ...p.held }, words: this.pageWords() };
  }

  // "faces 31 to 60 of 10,000" (the page as seats, from 1) in the element's language.
  pageWords() {
    const p = this.pager;
    const { t } = this.words;
    if (!p.paged) return "";
    if (!p.total) return t("grid.page_empty");
    return t("grid.page", { a: p.offset + 1, b: Math.min(p.total, p.offset + p.size),
      total: p.total });
  }

  said() { this.pageKey = ""; this.showPage(); }

  pagingChanged(changed) {
    if (changed) { this.showPage(); this.redraw(); }
    this.syncSubscription();
  }

  // Send the SUBSCRIBE the page needs (pager.js decides when); look again while not settled.
  syncSubscription() {
    clearTimeout(this.subscribeTimer);
    this.subscribeTimer = null;
    const r = this.link;
    if (!r || !r.client.welcome) return;
    const now = performance.now() / 1000;
    const w = this.pager.due(now);
    if (w && r.subscribe(w)) this.pager.sent(w, now);
    if (!this.pager.settled()) {
      this.subscribeTimer = setTimeout(() => this.syncSubscription(),
        Math.max(50, this.pager.wait(now) * 1000));
    }
  }

  // A key's move, or `rows` rows; whether the page moved.
  movePage(key, rows = 0) {
    if (!this.pager.move(key, rows)) return false;
    this.syncSubscription();
    this.showPage();
    this.announceEl.textContent = this.pageWords();
    this.redraw();
    return true;
  }

  // The page line ("faces 31 to 60 of 10,000, 12 quiet") and the event, when they changed.
  showPage() {
    const p = this.pager;
    const { t } = this.words;
    const text = p.paged ? this.pageWords() + t("report.comma") + t("mood.n_quiet",
      { n: p.quiet }) : "";
    if (this.pageEl.textContent !== text) this.pageEl.textContent = text;
    const key = `${p.paged}:${p.offset}:${p.size}:${p.total}:${p.quiet}`;
    if (key === this.pageKey) return;
    this.pageKey = key;
    this.emit("page", { paged: p.paged, offset: p.offset, size: p.size, total: p.total,
      quiet: p.quiet });
  }

  stop() {
    clearTimeout(this.subscribeTimer);
    this.subscribeTimer = null;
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
    const p = this.pager;
    let labelPx, layout, rows;
    if (p.paged) {
      labelPx = 16 * dpr;
      const top = PAGE_LINE_PX * dpr;                  // the page line's band
      const [cols, nrows] = pageShape(w, h - top, PAGE_RADIUS_PX * dpr, labelPx);
      if (cols * nrows !== p.size || cols !== p.cols) {
        p.setSize(cols * nrows, cols);
        this.syncSubscription();
        this.showPage();
      }
      rows = p.page(r.table.rows(), r.table.dims, r.table.version);
      this.cellLayout = pageLayout(p.cols, Math.ceil(p.size / p.cols), w, h, labelPx, top);
      layout = pickSlots(this.cellLayout, rows.slots);
    } else {
      rows = r.table.rows();
      const k = rows.ids.length;
      labelPx = k && gridLayout(k, w, h)[2] > 14 * dpr ? 16 * dpr : 0;
      layout = this.cellLayout = gridLayout(k, w, h, labelPx);
    }
    const n = rows.ids.length;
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
    const { t, tn } = this.words;
    this.labelsCanvas.setAttribute("aria-label",     // each name isolated (FSI ... PDI)
      `${p.paged ? this.pageWords() : tn("map.participants", n)}: ` +
      `${rows.names.map(isolate).join(t("report.comma"))}`);
    this.shownNames = rows.names;
    this.shownIds = new Set(rows.ids);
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
    const cells = this.cellLayout;
    const cell = cells.length > 3 ? Math.abs(cells[3] - cells[0]) || w : w;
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
