// Small page helpers shared by the map and the grid: text that fits, writes that happen only
// on change, a throttled live region, byte lengths as the protocol counts them. Pure DOM.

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

// What a refusal or a lost connection means for the person at the page, and what to do.
export function advice(state, reason) {
  const r = (reason || "").toLowerCase();
  if (state === "refused") {
    if (r.includes("name is taken")) {
      return "Someone in this room already has that name: go back and type another " +
        "(add an initial, for example).";
    }
    if (r.includes("class link is full")) return "Every seat of this link is taken: ask your " +
      "teacher.";
    if (r.includes("opened somewhere else")) {
      return "It is open in another tab or device: use that one, or reload this page to " +
        "move here.";
    }
    // ("expired" alone is in the words of every AUTH refusal: the hub's text says which.)
    if (r.includes("token expired")) {
      return "Your link has expired: ask your teacher for a new one.";
    }
    if (r.includes("token") || r.includes("private") || r.includes("not allowed")) {
      return "This room needs your own link: ask your teacher for it.";
    }
    if (r.includes("version")) return "This page is older than the hub: reload it.";
    return "Check the room and your name, or ask your teacher for a link.";
  }
  if (state === "closed") {
    if (r === "the class has ended") return "Your teacher has ended the class: you can close this page.";
    return "You have left the class: open your link again to come back.";
  }
  if (state === "backoff") return "Trying again by itself; check your network if this stays.";
  return "";
}

// "1 participant", "2 participants".
export const plural = (n, word) => `${n} ${word}${n === 1 ? "" : "s"}`;
