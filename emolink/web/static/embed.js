// The embed pages (/embed/map?room=R&name=N[&token=T]&parent=ORIGIN, /embed/grid?room=R...;
// also liveness, stall-after, reconnect-after as the components' attributes):
// one component filling an <iframe> on another site, and the messages it exchanges with the
// page that framed it. Which sites may frame these pages is the hub's --embed-origins (CSP
// frame-ancestors); `parent` names the one this page talks to: every message goes to that
// origin only (postMessage's targetOrigin), and only messages from that origin, from the
// framing window, are read. Without `parent` the page posts nothing and reads nothing.
//
// To the host, each {emolink: 1, type, ...}:
//   ready {kind: "map"|"grid"}      state {state, reason}      joined {participantId, resumed}
//   refused {reason}                stalled {reason}
//   point {point}                   (map: the point chosen, as the hub gets it)
//   room {participants, watchers}   (grid: counts only, when they change; a large room's
//                                   paged grid adds quiet and the page: offset, size)
// From the host, {emolink: 1, type, ...}:
//   set-point {point: [x, y]}       (map: as if the person had pointed there)
//   leave {}                        (close the link; the participant leaves the room)
// The page speaks the language i18n.js picks (?lang= in the frame's address, else the
// browser's languages), and so does its component, which inherits <html lang>.
import { localize } from "./i18n.js";
import "./components.js";

export const PROTOCOL = 1;

localize();
const params = new URLSearchParams(window.location.search);
const el = document.getElementById("embedded");
const kind = el.localName === "emolink-map" ? "map" : "grid";

// The host's origin, if `parent` is one (scheme://host[:port], nothing else).
function parentOrigin(text) {
  try {
    const origin = new URL(text).origin;
    return origin === text && origin !== "null" ? origin : null;
  } catch (e) {
    return null;
  }
}
const host = window.parent !== window ? parentOrigin(params.get("parent") || "") : null;

function post(type, detail = {}) {
  if (host) window.parent.postMessage({ emolink: PROTOCOL, type, ...detail }, host);
}

window.addEventListener("message", (ev) => {
  if (!host || ev.origin !== host || ev.source !== window.parent) return;
  const m = ev.data;
  if (typeof m !== "object" || m === null || m.emolink !== PROTOCOL) return;
  if (m.type === "set-point" && kind === "map" && Array.isArray(m.point) &&
      m.point.length >= 2 && m.point.length <= 3 && m.point.every(Number.isFinite)) {
    el.setPoint(m.point);
  } else if (m.type === "leave") {
    el.remove();
  }
});

el.addEventListener("emolink-state", (e) => post("state", e.detail));
el.addEventListener("emolink-joined", (e) => post("joined",
  { participantId: e.detail.participantId, resumed: e.detail.resumed }));
el.addEventListener("emolink-refused", (e) => post("refused", { reason: e.detail.reason }));
el.addEventListener("emolink-stalled", (e) => post("stalled", { reason: e.detail.reason }));
el.addEventListener("emolink-point", (e) => post("point", { point: e.detail.point }));

let counts = "";
function roomCounts() {
  const r = el.receiver;
  if (!r) return;
  const p = el.paging;
  const now = { participants: p.paged ? p.total : r.table.people.size, watchers: r.watchers };
  if (p.paged) Object.assign(now, { quiet: p.quiet, offset: p.offset, size: p.size });
  const key = JSON.stringify(now);
  if (key !== counts) { counts = key; post("room", now); }
}

for (const name of ["room", "name", "token", "liveness", "stall-after", "reconnect-after"]) {
  const v = params.get(name);
  if (v) el.setAttribute(name, v);
}
el.setAttribute("hub", window.location.origin);
if (kind === "grid" && el.receiver) {
  el.receiver.addEventListener("frame", roomCounts);
  el.addEventListener("emolink-page", roomCounts);    // a large room: the SUMMARY's counts
}
post("ready", { kind });
