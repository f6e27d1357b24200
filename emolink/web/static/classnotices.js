// What the hub tells a class's pages (protocol.md, NOTICE hub -> client), in plain words: the
// class is recorded and by whom ("recorded" / "unrecorded"), this page's link expires soon
// ("expiring"), and, for a page a host removed (close 1008 "removed by the host", or a barred
// HELLO refused in those words), what happened and what to do. Shared by the map and the grid;
// the lines are made here and put at the top of the page's header, in the page's language
// (i18n.js catalogs).
import { t, tn } from "./i18n.js";

export const REMOVED_REASON = "removed by the host";
const MARK = "\u0000";                 // where the name goes in a sentence made of parts

export const WORDS = {
  // [before, name, after]: the name goes in a <bdi> of its own.
  recorded: (name) => {
    const [before, after] = t("notice.recorded", { name: MARK }).split(MARK);
    return [before, name, after];
  },
  // The hub says "your link expires in N minutes": said again in the page's language.
  expiring: (text) => {
    const m = /(\d+) minute/.exec(text);
    return m ? tn("notice.expiring", Number(m[1]))
      : `${text.charAt(0).toUpperCase()}${text.slice(1)}.`;
  },
  get removed() { return t("refusal.removed"); },
};

// The sentence for a page a host removed, or "" for any other state and reason.
export function removedAdvice(state, reason) {
  return (state === "closed" || state === "refused") &&
    String(reason || "").includes(REMOVED_REASON) ? WORDS.removed : "";
}

// A name as a page shows it: isolated, so a right-to-left name keeps the sentence's order.
export function bdi(text) {
  const el = document.createElement("bdi");
  el.textContent = text;
  return el;
}

// The "recorded" line and the "expiring" banner of a page, made in `header` (first in it).
export class ClassNotices {
  constructor(header) {
    this.recordedEl = document.createElement("div");
    this.recordedEl.id = "recorded";
    this.recordedEl.className = "banner recorded";
    this.recordedEl.setAttribute("role", "status");
    this.recordedEl.hidden = true;
    this.expiringEl = document.createElement("div");
    this.expiringEl.id = "expiring";
    this.expiringEl.className = "banner expiring";
    this.expiringEl.setAttribute("role", "alert");
    this.expiringEl.hidden = true;
    header.append(this.recordedEl, this.expiringEl);
    this.recordedBy = null;          // the recorder's name while the class is recorded
    this.expiring = "";              // the hub's words, while this page's link expires soon
  }

  // Take a hub message; whether it was one of these notices.
  message(msg) {
    if (msg.type === "welcome") {           // a new connection: the hub says it all again
      this.message({ type: "notice", kind: "unrecorded", text: "" });
      this.expiring = "";
      this.expiringEl.hidden = true;
      return false;
    }
    if (msg.type !== "notice") return false;
    if (msg.kind === "recorded") {
      this.recordedBy = msg.text;
      this.recordedEl.replaceChildren(...WORDS.recorded(msg.text).map(
        (part, i) => (i === 1 ? bdi(part) : part)));
      this.recordedEl.hidden = false;
    } else if (msg.kind === "unrecorded") {
      this.recordedBy = null;
      this.recordedEl.hidden = true;
      this.recordedEl.replaceChildren();
    } else if (msg.kind === "expiring") {
      this.expiring = msg.text;
      this.expiringEl.textContent = WORDS.expiring(msg.text);
      this.expiringEl.hidden = false;
    } else {
      return false;
    }
    return true;
  }

  // The connection ended for good: the expiry warning has said its part.
  ended() {
    this.expiringEl.hidden = true;
  }
}
