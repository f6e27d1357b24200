// Small page helpers shared by the map and the grid: text that fits, writes that happen only
// on change, a throttled live region, byte lengths as the protocol counts them, refusals in
// words. Pure DOM.
import { t } from "./i18n.js";

export const ANNOUNCE_MIN_S = 5.0;   // a screen reader hears the room at most this often
const ELLIPSIS = "\u2026";

// Bytes of `text` in UTF-8: the protocol's limits (64 for a name) are bytes, not characters.
export function utf8Bytes(text) {
  return new TextEncoder().encode(text).length;
}

// `text` cut with "…" so that it measures at most `maxWidth` in ctx's current font (cut on
// code points, never inside a surrogate pair). `cache` (a Map) keeps the answers of one font.
export function fitText(ctx, text, maxWidth, cache = null) {
  const key = `${maxWidth}\u0000${text}`;
  if (cache && cache.has(key)) return cache.get(key);
  let out = text;
  if (ctx.measureText(text).width > maxWidth) {
    const chars = Array.from(text);
    let lo = 0, hi = chars.length;           // the longest prefix that fits with the ellipsis
    while (lo < hi) {
      const mid = (lo + hi + 1) >> 1;
      if (ctx.measureText(chars.slice(0, mid).join("") + ELLIPSIS).width <= maxWidth) lo = mid;
      else hi = mid - 1;
    }
    out = lo > 0 ? chars.slice(0, lo).join("").trimEnd() + ELLIPSIS : "";
  }
  if (cache) cache.set(key, out);
  return out;
}

// Set an element's text only when it differs: a rewrite with the same words still makes
// a screen reader speak and the browser lay out again.
export function setText(el, text) {
  if (el.textContent !== text) { el.textContent = text; return true; }
  return false;
}

// Set text in which names are marked as isolates (FSI..PDI, i18n.js isolate): each marked run
// becomes a <bdi>, so a right-to-left name cannot reorder the words around it, and the text a
// reader gets has no marks. Written only when it differs, as setText.
const ISOLATED = /\u2068([^\u2068\u2069]*)\u2069/g;
const written = new WeakMap();
export function setIsolated(el, text) {
  if (written.get(el) === text && el.childNodes.length) return false;
  written.set(el, text);
  const parts = [];
  let at = 0;
  for (const m of text.matchAll(ISOLATED)) {
    if (m.index > at) parts.push(text.slice(at, m.index));
    const bdi = document.createElement("bdi");
    bdi.textContent = m[1];
    parts.push(bdi);
    at = m.index + m[0].length;
  }
  if (at < text.length) parts.push(text.slice(at));
  el.replaceChildren(...parts);
  return true;
}

// An element's CSS content size, kept up to date by a ResizeObserver: reading clientWidth in a
// frame forces a style and layout pass whenever the page changed since the last one (a status
// line rewritten, a list grown), which on a slow CPU costs a big grid its frame rate.
const sizes = new WeakMap();
const sizeObserver = typeof ResizeObserver === "undefined" ? null : new ResizeObserver(
  (entries) => {
    for (const e of entries) sizes.set(e.target, [e.contentRect.width, e.contentRect.height]);
  });
export function cssSize(el) {
  const known = sizes.get(el);
  if (known && known[0] && known[1]) return known;
  // The first look, or hidden when last seen (its box may be back before the observer says so,
  // shown in this very frame): read it.
  const size = [el.clientWidth, el.clientHeight];
  if (!sizeObserver) return size;              // no observer: read every time
  if (!known) sizeObserver.observe(el);
  sizes.set(el, size);
  return size;
}

// A polite live region that speaks at most every `minS` seconds, and only new words: the
// latest text waits for its turn, earlier ones are dropped.
export class Announcer {
  constructor(el, minS = ANNOUNCE_MIN_S) {
    this.el = el;
    this.minS = minS;
    this.lastAt = -Infinity;
    this.pending = null;
    this.timer = null;
    this.spoken = 0;
  }

  say(text) {
    if (text === this.el.textContent) { this.pending = null; return; }
    this.pending = text;
    const wait = this.lastAt + this.minS * 1000 - performance.now();
    if (wait <= 0) this.flush();
    else if (this.timer === null) this.timer = setTimeout(() => this.flush(), wait);
  }

  flush() {
    this.timer = null;
    if (this.pending === null) return;
    this.el.textContent = this.pending;
    this.pending = null;
    this.lastAt = performance.now();
    this.spoken += 1;
  }
}

// What a refusal or a lost connection means for the person at the page: the key of one plain
// sentence with its own advice (the catalogs' refusal.*, closed.*, backoff.*), or null. The
// client's `reason` holds the hub's words; students read only the sentence, never those words
// (no hub, token or role in what they read). emolink.i18n.refusal_key has the same rules.
export function refusalKey(state, reason) {
  const r = (reason || "").toLowerCase();
  if (state === "refused") {
    if (r.includes("removed by the host")) return "refusal.removed";
    if (r.includes("name is taken")) return "refusal.name_taken";
    if (r.includes("class link is full")) return "refusal.class_full";
    if (r.includes("opened somewhere else")) return "refusal.elsewhere";
    if (r.includes("replaced by a newer connection")) return "refusal.elsewhere";
    if (r.includes("class has ended")) return "refusal.ended";
    // ("expired" alone is in the words of every AUTH refusal: the hub's text says which.)
    if (r.includes("token expired")) return "refusal.expired";
    if (r.includes("needs a token")) return "refusal.needs_link";
    if (r.includes("invalid token") || r.includes("another room") ||
        r.includes("not allowed by the token")) return "refusal.wrong_link";
    if (r.includes("not allowed")) return "refusal.needs_link";
    if (r.includes("version")) return "refusal.version";
    if (r.includes("refused a field")) return "refusal.bad_field";
    return "refusal.other";
  }
  if (state === "closed") {
    return { "the class has ended": "refusal.ended", "removed by the host": "refusal.removed" }[r] ||
      "closed.left";
  }
  if (state === "backoff") return r.includes("full") ? "backoff.full" : "backoff.lost";
  return null;
}

// That sentence in the page's language ("" when there is nothing to say).
export function advice(state, reason) {
  const key = refusalKey(state, reason);
  return key ? t(key) : "";
}

// Each client state in words, in the page's language.
const STATE_KEYS = { connecting: "state.connecting", joined: "state.joined",
  stalled: "state.stalled", backoff: "state.backoff", refused: "state.refused",
  failed: "state.failed", closed: "state.closed" };
export const stateWords = (s) => (STATE_KEYS[s] ? t(STATE_KEYS[s]) : s);
