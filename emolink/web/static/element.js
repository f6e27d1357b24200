// What the emolink elements share (components.js defines them): a shadow root with a constructed
// style sheet, their box's size in device pixels, one pending draw at a time, the link
// (Sender or Receiver) whose events they pass on as "emolink-*" events, and their language:
// every word a person reads or hears from them is in it (emolink/locale's catalogs, i18n.js).

import { known, LANG, PAGE, wordsFor } from "./i18n.js";
import { refusalKey } from "./ui.js";

export const STALE_BRIGHTNESS = 0.4;
export const FIRST_STEP_S = 1 / 60;  // the first step of a glide from rest: one frame
export const LINK_ATTRIBUTES = ["hub", "room", "token", "liveness", "stall-after",
  "reconnect-after"];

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
.status.page { top: 0; bottom: auto; }
.sr-only { position: absolute; width: 1px; height: 1px; overflow: hidden; clip: rect(0 0 0 0);
  white-space: nowrap; }
:host(:focus-visible) { outline: 2px solid #8ab4ff; outline-offset: -2px; }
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

export const reducedMotion = () =>
  typeof matchMedia === "function" && matchMedia("(prefers-reduced-motion: reduce)").matches;

// Each link state's words (the catalogs' state.*); joined: the status line is empty.
const STATE_KEYS = { connecting: "state.connecting", stalled: "state.stalled",
  backoff: "state.backoff", refused: "state.refused", failed: "state.failed",
  closed: "state.closed" };

// The connected elements, told when a lang attribute changes anywhere in the document (a host
// page's own language switch on <html> or on a section holding them): one observer for all.
const speaking = new Set();
let langWatch = null;
function watchLang(el, on) {
  if (on) speaking.add(el); else speaking.delete(el);
  if (on && !langWatch && typeof MutationObserver === "function") {
    langWatch = new MutationObserver(() => {
      for (const e of speaking) if (e.language !== e.wanted) e.localize();
    });
    langWatch.observe(document.documentElement, { attributes: true, attributeFilter: ["lang"],
      subtree: true });
  }
}

// What the three elements share: a shadow root, the size of their box in device pixels, one
// pending draw at a time, and a link (Sender or Receiver) whose events they pass on.
export class EmolinkElement extends HTMLElement {
  constructor() {
    super();
    this.root = this.attachShadow({ mode: "open" });
    style(this.root);
    this.words = PAGE;                  // the page's language until the element's is known
    this.wanted = null;                 // the language asked for last
    this.startError = null;
    this.link = null;
    this.pending = 0;
    this.resizer = new ResizeObserver(() => this.redraw());
  }

  connectedCallback() {
    this.started = true;
    this.resizer.observe(this);
    watchLang(this, true);
    this.localize();
    this.begin();
  }

  // The element's language: its lang attribute, else the nearest ancestor's (as HTML inherits
  // it, up to the document's <html lang>), when a catalog has it; else the page's (i18n.js:
  // the link's ?lang=, the remembered switch, the browser's languages). Read again whenever a
  // lang attribute of the document changes.
  get language() {
    const el = this.closest("[lang]");
    return known(el && el.getAttribute("lang")) || LANG;
  }

  // Load the element's language (once per language) and say everything again in it; its
  // shadow's parts get lang and dir (the map's axes are drawn as they are, never mirrored).
  async localize() {
    const lang = this.wanted = this.language;
    let words;
    try {
      words = await wordsFor(lang);
    } catch (e) {
      return;                           // its catalog did not load: the page's words stay
    }
    if (lang !== this.language || !this.isConnected) return;    // changed meanwhile
    this.words = words;
    for (const el of this.root.children) {
      el.setAttribute("lang", lang);
      el.setAttribute("dir", words.dir);
    }
    this.said();
    if (this.startError !== null) this.notStarted();
    else if (this.showState) this.showState();
    this.redraw();
  }

  // Set the texts that do not change with the link (aria labels): the subclasses'.
  said() {}

  disconnectedCallback() {
    this.started = false;
    this.resizer.disconnect();
    watchLang(this, false);
    if (this.pending) cancelAnimationFrame(this.pending);
    this.pending = 0;
    this.stop();
  }

  attributeChangedCallback(name) {
    if (!this.started) return;          // connectedCallback starts it
    if (name === "lang") { this.localize(); return; }
    this.stop();
    this.begin();
  }

  // Start, or say in the status line why not (a bad attribute: the message names it).
  begin() {
    this.startError = null;
    try {
      this.start();
    } catch (e) {
      // The person reads that it did not start, in words; the page's author gets the reason
      // in the event and the console.
      this.startError = e.message;
      this.notStarted();
      console.warn(`emolink: <${this.localName}> not started: ${e.message}`);
      this.emit("error", { reason: e.message });       // ours, not the hub's: not "refused"
    }
    this.redraw();
  }

  notStarted() {
    if (!this.statusEl) return;
    this.statusEl.textContent = this.words.t("embed.not_started");
    this.statusEl.classList.add("bad");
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

  // Pass the link's events on as the element's, and show its state in the status line, in
  // the element's language: a refusal or a lost link as the pages say it, one plain sentence
  // with its advice (ui.js refusalKey); the hub's own words stay in the events.
  follow(link, statusEl) {
    this.link = link;
    const show = this.showState = () => {
      if (this.link !== link) return;
      const { t } = this.words;
      const key = STATE_KEYS[link.state];
      const why = ["refused", "backoff"].includes(link.state) ? refusalKey(link.state,
        link.reason) : null;
      statusEl.textContent = key ? t(key) + (why ? `: ${t(why)}` : "") : "";
      statusEl.classList.toggle("bad", ["refused", "backoff", "stalled"].includes(link.state));
    };
    link.addEventListener("state", (e) => { show(); this.emit("state", e.detail); });
    link.addEventListener("joined", (e) => this.emit("joined", e.detail));
    link.addEventListener("refused", (e) => this.emit("refused", e.detail));
    link.addEventListener("stalled", (e) => this.emit("stalled", e.detail));
    show();
  }

  // The link's options from the attributes: hub (one address, or several separated by
  // spaces), room, token, and liveness, stall-after, reconnect-after (seconds) as the module's.
  linkOptions() {
    const hub = this.getAttribute("hub");
    const room = this.getAttribute("room");
    if (!hub || !room) return null;
    const opts = { hub: hub.split(/\s+/).filter(Boolean), room,
      token: this.getAttribute("token") };
    const liveness = this.getAttribute("liveness");
    if (liveness) opts.liveness = liveness;
    const seconds = [["stall-after", "stallAfter"], ["reconnect-after", "reconnectAfter"]];
    for (const [attr, key] of seconds) {
      const v = this.getAttribute(attr);
      if (v !== null && v !== "") opts[key] = Number(v);
    }
    return opts;
  }
}

export function parsePoint(text) {
  if (!text) return null;
  const v = text.split(",").map(Number);
  return v.length >= 2 && v.length <= 3 && v.every(Number.isFinite) ? v : null;
}

