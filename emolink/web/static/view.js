// The class grid (/view?room=R[&token=T][&mood=1][&alert=REGION:SHARE:SECONDS][&list=1]
// [&text=1.5]): every participant as a face, re-flowing on joins, leaves and resizes; names
// under the faces, cut with "…" to their cell (the full name on hover or tap); stale faces (and
// all while disconnected) dimmed. Key M or the button shows the mood overview beside the grid
// (moodview.js), key L the list of everyone with their region, key T larger names. Alerts show
// in the status line whether the overview is shown or not. The grid draws only when something
// changed (a frame with news, a face still gliding, a resize, the connection's state); the mood
// statistics are computed when the table changes (at most 5 times a second) and once a second
// so that alerts fire in a still room. All computed here from the table: nothing new travels.
// A large room (pager.js) is paged: the grid shows a page of the seat order and subscribes to
// it (and a page either side), keys PageUp/PageDown/Home/End, the wheel and the page buttons
// move through it, and the overview draws from the hub's SUMMARY; a click on a region asks the
// hub for its members (MEMBERS), a page at a time.
import { HubClient, hubUrl, RoomTable, tokenClaims } from "./emolink.js";
import { faceRecords, gridLayout } from "./geometry.js";
import { EmotionModel } from "./model.js";
import { ERROR, MAX_NOTICE_BYTES, membersAsk, ROLE_VIEW, subscribe } from "./protocol.js";
import { classify, fromHubSummary, MoodTracker, parseRule, regionsFromTeaching } from "./mood.js";
import { EMPTY_TEXT, MoodView, word } from "./moodview.js";
import { makeOffscreenRenderer } from "./offscreen.js";
import { PAGE_RADIUS_PX, pageLayout, pageShape, Pager, pickSlots, touches } from "./pager.js";
import { Smoother } from "./smoothing.js";
import { TEACHING } from "./teach.js";
import { LANG, languageSwitch, localize, t as tx, tn } from "./i18n.js";
import { advice, Announcer, cssSize, fitText, setText, stateWords, utf8Bytes } from "./ui.js";
import { ClassControls } from "./classcontrols.js";

export const STALE_BRIGHTNESS = 0.4;
export const MIN_LABEL_RADIUS_PX = 14;
export const LABEL_PX = 18;
export const MOOD_UPDATE_S = 0.2;    // recompute the mood statistics at most 5 times a second
export const MOOD_TICK_S = 1.0;      // and at least once a second (alerts hold in still rooms)
export const SETTLED = 1e-3;         // a face this close to its point has stopped gliding
// Gliding faces draw at most this often: a fifth above the 30 a second a class's grid should
// keep, so that a display frame missed now and then (a busy page) does not take it below 30.
export const MAX_DRAW_HZ = 36;
export const BIG_ROOM = 150;         // past this many faces (small ones: a frame's work grows
export const BIG_ROOM_DRAW_HZ = 20;  // with each face), at most this often
export const TEXT_SIZES = [1, 1.5, 2];
// The default alert: twice chance (one region of R holds 1/R of a random room) for 60 s.
export const DEFAULT_CHANCE_FACTOR = 2;
export const DEFAULT_ALERT_HOLD_S = 60;
export const MEMBERS_PAGE = 50;      // names of a region listed at a time (a large room)

const params = new URLSearchParams(window.location.search);
const token = params.get("token");
const claims = token ? tokenClaims(token) : null;
const room = params.get("room") || (claims && claims.room) || "";
const statusEl = document.getElementById("status");
const bannerEl = document.getElementById("banner");
const summaryEl = document.getElementById("summary");
const announcer = new Announcer(document.getElementById("announce"));
const labelsCanvas = document.getElementById("labels");
const renderer = makeOffscreenRenderer(document.getElementById("faces"),
  params.get("render") === "2d");
const labels = labelsCanvas.getContext("2d");
const tip = document.getElementById("tip");
const emptyEl = document.getElementById("empty");
localize();
languageSwitch(document.getElementById("lang"));

const view = {
  room, modelId: null, faces: 0, frames: 0, hubFrames: 0,
  layoutKey: "", state: "connecting", reason: "", dimmed: 0, labels: [], cellWidth: 0,
  textSize: Number(params.get("text")) || 1, listShown: false, announced: 0, namesHidden: false,
  mood: { shown: false, summary: null, alert: "", rule: null, error: "", fired: 0, draws: 0,
    updates: 0 },
  hub: { summary: null, summaries: 0, members: null, subscribes: 0 },   // a large room's
};
// Frames the renderer drew (a worker's may be fewer than the frames asked for: it draws the
// latest of those that came while it was busy).
Object.defineProperties(view, {
  drawn: { get: () => renderer.drawCalls, enumerable: true },
  renderer: { get: () => renderer.kind, enumerable: true },          // "webgl" or "2d"
  offscreen: { get: () => Boolean(renderer.offscreen), enumerable: true },  // in a worker
});
window.emolinkView = view;
// The overview's drawing state (its dots, label boxes, time axis), for checks and tests.
Object.defineProperty(view, "moodPanel", { get: () => moodView });
renderer.onFail = () => requestDraw();        // the main thread's fresh canvas: draw it now

let table = new RoomTable(2);
let smoother = new Smoother(2);
let model = null;
let layout = new Float32Array(0);
let records = new Float32Array(0);
let labelKey = "";
let last = performance.now();
let client = null;
let tracker = null;
let moodView = null;
let moodAt = -Infinity;
let moodTimer = null;
let drawPending = false;
let drawDue = -Infinity;          // the next draw's time (ms): MAX_DRAW_HZ on average
let rows = { ids: [], names: [], stale: [], points: new Float32Array(0), slots: [], cells: 0 };
let rowsVersion = -1;
let rowsShape = "";     // the rows' seats, not their points: the layout's and the names' key
let cellLayout = new Float32Array(0);   // every cell of the grid (a page's: empty ones too)
const pager = new Pager();
// "faces 31 to 60 of 10,000" (pager.words()) in the page's language.
function pageWords() {
  if (!pager.paged) return "";
  if (!pager.total) return tx("grid.page_empty");
  return tx("grid.page", { a: pager.offset + 1, b: Math.min(pager.total, pager.offset + pager.size),
    total: pager.total });
}
// The paging state, for checks and tests: the page, the window the table holds, the words.
Object.defineProperty(view, "paging", { enumerable: true, get: () => ({ paged: pager.paged,
  offset: pager.offset, size: pager.size, total: pager.total, quiet: pager.quiet,
  held: { ...pager.held }, words: pageWords(), moves: pager.moves }) });

// The alert rule: &alert=REGION[:SHARE[:SECONDS]], or twice chance in sadness for 60 s.
function makeTracker(dims) {
  const regions = regionsFromTeaching(TEACHING[dims] || TEACHING[2]);
  const text = params.get("alert");
  let rules = [];
  view.mood.error = "";
  try {
    if (text) rules = [parseRule(text)];
    else if (regions.labels.includes("sadness")) {
      const share = Math.min(1, DEFAULT_CHANCE_FACTOR / regions.labels.length);
      rules = [{ region: "sadness", share, hold: DEFAULT_ALERT_HOLD_S }];
    }
    tracker = new MoodTracker(regions, rules);
  } catch (e) {
    view.mood.error = `alert rule not used: ${e.message}`;
    tracker = new MoodTracker(regions, []);
  }
  view.mood.rule = tracker.monitor.rules[0] || null;
  if (moodView) moodView.reset();
}
makeTracker(2);

const moodEl = document.getElementById("mood");
const moodButton = document.getElementById("mood-toggle");
function showMood(on) {
  view.mood.shown = on;
  moodEl.hidden = !on;
  document.body.classList.toggle("mood-on", on);
  moodButton.setAttribute("aria-pressed", String(on));
  if (on && !moodView) {
    moodView = new MoodView({ panel: moodEl, title: document.getElementById("mood-title"),
      map: document.getElementById("mood-map"), face: document.getElementById("mood-face"),
      spark: document.getElementById("mood-spark"), region: document.getElementById("mood-region"),
      attention: document.getElementById("mood-attention"),
      status: document.getElementById("mood-status"),
      members: document.getElementById("mood-members"),
      membersPrev: document.getElementById("members-prev"),
      membersNext: document.getElementById("members-next") }, params.get("render") === "2d");
    moodView.onRegion = askMembers;
  }
  moodAt = -Infinity;
  if (on) updateMood();
  requestDraw();
}

const listEl = document.getElementById("list");
const listButton = document.getElementById("list-toggle");
function showList(on) {
  view.listShown = on;
  listEl.hidden = !on;
  document.body.classList.toggle("list-on", on);
  listButton.setAttribute("aria-pressed", String(on));
  if (on) fillList();
  status();
  requestDraw();
}

const sizeButton = document.getElementById("text-size");
function setTextSize(v) {
  view.textSize = TEXT_SIZES.includes(v) ? v : 1;
  sizeButton.textContent = tx("grid.names", { x: view.textSize });
  view.layoutKey = "";
  requestDraw();
}

moodButton.addEventListener("click", () => showMood(!view.mood.shown));
listButton.addEventListener("click", () => showList(!view.listShown));
sizeButton.addEventListener("click", () => setTextSize(
  TEXT_SIZES[(TEXT_SIZES.indexOf(view.textSize) + 1) % TEXT_SIZES.length]));
export const PAGE_KEYS = ["PageUp", "PageDown", "Home", "End"];
document.addEventListener("keydown", (ev) => {
  if (ev.ctrlKey || ev.metaKey || ev.altKey) return;
  const typing = ev.target instanceof HTMLInputElement;
  if (PAGE_KEYS.includes(ev.key) && pager.paged && !typing) {
    movePage(ev.key);
    ev.preventDefault();
    return;
  }
  const k = ev.key.toLowerCase();
  if (k === "m") showMood(!view.mood.shown);
  else if (k === "l") showList(!view.listShown);
  else if (k === "t") sizeButton.click();
  else return;
  ev.preventDefault();
});

// The hub paces a slow link (protocol.md RATE): say so, in words.
function slowWords(hz) {
  return hz >= 1 ? tn("grid.slow_hz", hz) : tx("grid.slow_every", { s: Math.round(1 / hz) });
}

function status() {
  const s = client ? client.state : "no room";
  const words = stateWords(s);
  // The hub's own words for the teacher in English; in another language the banner says it.
  const why = client && client.reason && s !== "joined" && LANG === "en" ? `: ${client.reason}`
    : "";
  const alert = view.mood.alert || view.mood.error;
  const hidden = view.namesHidden && !view.listShown ? `  |  ${tx("grid.names_small")}` : "";
  const hz = client && s === "joined" && client.welcome ? client.framesPerS : null;
  const slow = hz && hz < client.welcome.tickHz ? `  |  ${slowWords(hz)}` : "";
  const people = pager.paged
    ? `${tn("report.people", pager.total)}, ${tx("mood.n_quiet", { n: pager.quiet })}  |  ` +
      pageWords()
    : tn("report.people", table.people.size);
  setText(statusEl, `${room || tx("grid.no_room")}  |  ${words}${why}  |  ` +
    `${people}  |  ${tn("map.watching", table.watchers)}` + slow + hidden +
    (alert ? `  |  ${alert}` : ""));
  statusEl.classList.toggle("bad", s === "refused" || s === "backoff");
  statusEl.classList.toggle("alert", view.mood.alert !== "");
  const help = s === "refused" || s === "closed" ? advice(s, client.reason) : "";
  if (s === "closed") document.getElementById("end-class").disabled = true;
  bannerEl.hidden = !help;
  setText(bannerEl, help);
  if (s !== view.state) requestDraw();          // connected or not: the faces dim
  view.state = s;
  view.reason = client ? client.reason : "";
}

function onMessage(msg) {
  controls.message(msg);       // the removed, who records, the link's expiry (classcontrols.js)
  // When each participant entered its region (the hub's ENTERED): an alert's "since".
  if (msg.type === "entered") tracker.entries.seed(msg.entries, performance.now() / 1000);
  if (msg.type === "welcome") {
    if (msg.dims !== table.dims) {
      table = new RoomTable(msg.dims);
      smoother = new Smoother(msg.dims);
      makeTracker(msg.dims);
    }
    pager.connected();
    syncSubscription();
  } else if (onLectureMessage(msg)) {
    return;
  } else if (msg.type === "model") {
    try {
      model = new EmotionModel(msg.weights, msg.modelId);
      view.modelId = model.id;
      client.modelId = model.id;      // a reconnect names it, so the hub need not resend it
      requestDraw();
    } catch (e) {
      client.reason = `the hub's model is unusable (${e.message})`;
    }
  } else if (msg.type === "frame") {
    const before = [table.version, table.staleVersion, table.updates, table.watchers];
    if (msg.full) pager.fullFrame();
    table.apply(msg);
    if (!pager.paged && pager.held.count === Infinity && pagingChanged(pager.setTotal(table.people.size))) {
      return;
    }
    view.hubFrames += 1;
    if (before[0] !== table.version || before[1] !== table.staleVersion ||
        before[2] !== table.updates) {
      if (!pager.paged) {
        requestDraw();
        scheduleMood();
      } else if (before[0] !== table.version || touchesPage(msg)) {
        requestDraw();          // (a large room's mood is the SUMMARY's: it comes with it)
      }
    }
    // The status line shows the counts, not the points: a frame of points alone (20 a second
    // in a moving room) leaves it as it is.
    if (before[0] === table.version && before[3] === table.watchers) return;
  }
  status();
}

// -- a large room: paging, the hub's SUMMARY and MEMBERS --------------------------------------

// The lecture's messages (SUMMARY, MEMBERS, and the errors that concern paging); whether
// `msg` was one of them.
function onLectureMessage(msg) {
  if (msg.type === "summary") {
    view.hub.summary = msg;
    view.hub.summaries += 1;
    pagingChanged(pager.setTotal(msg.participants, msg.quiet, true));
    if (pager.paged) { scheduleMood(); requestDraw(); }
    status();
    return true;
  }
  if (msg.type === "members") {
    view.hub.members = msg;
    if (moodView) moodView.showMembers(msg);
    return true;
  }
  if (msg.type === "error" && client.welcome) {
    if (msg.code === ERROR.FULL) {      // past the hub's full-view limit: page
      client.reason = "";
      pagingChanged(pager.tooLarge());
      return true;
    }
    if (msg.code === ERROR.RATE) pager.refused();
  }
  return false;
}

// Whether a FRAME of points and stale marks moves a face on the page: the margins' do not
// (a page either side is held, so two thirds of a large room's points are off the screen).
// The page's ids are kept while its seats are the same (a frame of points does not re-page).
let pageIds = { shape: null, ids: new Set() };
function touchesPage(msg) {
  if (pageIds.shape !== seatsShape()) {
    pageIds = { shape: seatsShape(), ids: new Set(currentRows().ids) };
  }
  return touches(msg, pageIds.ids, table.dims);
}

// After the pager's mode may have changed: re-lay the grid, re-subscribe; returns `changed`.
function pagingChanged(changed) {
  if (changed) {
    view.layoutKey = "";
    rowsVersion = -1;
    document.body.classList.toggle("paged", pager.paged);
    for (const b of pageButtons) b.hidden = !pager.paged;
    if (moodView) moodView.reset();
    scheduleMood();
    requestDraw();
    status();
  }
  syncSubscription();
  return changed;
}

let subscribeTimer = null;
// Send the SUBSCRIBE the page needs now (pager.js decides when), and look again soon while the
// hub does not have it yet.
function syncSubscription() {
  clearTimeout(subscribeTimer);
  subscribeTimer = null;
  if (!client || !client.welcome) return;
  const now = performance.now() / 1000;
  const w = pager.due(now);
  if (w && client.sendIfJoined(subscribe(w))) {
    pager.sent(w, now);
    view.hub.subscribes += 1;
  }
  if (!pager.settled()) {
    subscribeTimer = setTimeout(syncSubscription, Math.max(50, pager.wait(now) * 1000));
  }
}

const pageAnnounce = document.getElementById("page-announce");
// Move the page (a key, a button, the wheel): draw it, subscribe to it, say where it is.
function movePage(key, rows = 0) {
  if (!pager.move(key, rows)) return false;
  rowsVersion = -1;
  view.layoutKey = "";
  requestDraw();
  syncSubscription();
  setText(pageAnnounce, pageWords());
  status();
  return true;
}

const pageButtons = [document.getElementById("page-prev"), document.getElementById("page-next")];
pageButtons[0].addEventListener("click", () => movePage("PageUp"));
pageButtons[1].addEventListener("click", () => movePage("PageDown"));
let wheelRows = 0;
document.getElementById("stage").addEventListener("wheel", (ev) => {
  if (!pager.paged) return;
  ev.preventDefault();
  wheelRows += ev.deltaY / (ev.deltaMode === 1 ? 3 : 100);      // lines or pixels -> rows
  const rows = Math.trunc(wheelRows);
  if (rows) { wheelRows -= rows; movePage(null, rows); }
}, { passive: false });

// The page for a w x h grid (faces of PAGE_RADIUS_PX): its cells, re-subscribed when changed.
function fitPage(w, h, dpr, labelPx) {
  const [cols, nrows] = pageShape(w, h, PAGE_RADIUS_PX * dpr, labelPx);
  if (cols * nrows === pager.size && cols === pager.cols) return;
  pager.setSize(cols * nrows, cols);
  rowsVersion = -1;
  syncSubscription();
  status();
}

// A click on a region of a large room's overview: the first page of its members.
function askMembers(region, offset = 0) {
  if (client) client.sendIfJoined(membersAsk(region, offset, MEMBERS_PAGE));
}

// A host's link (the token's role): the grid may end the class (protocol.md NOTICE "end").
export const IS_HOST = Boolean(claims && claims.role === "host");
const endButton = document.getElementById("end-class");
endButton.hidden = !IS_HOST;
const noticeForm = document.getElementById("notice-form");
noticeForm.hidden = !IS_HOST;
document.body.classList.toggle("host", IS_HOST);
noticeForm.addEventListener("submit", (ev) => {
  ev.preventDefault();
  const input = document.getElementById("notice-text");
  const text = input.value.trim();
  if (!client || !text || utf8Bytes(text) > MAX_NOTICE_BYTES) return;
  if (client.notice("notice", text)) input.value = "";
});
endButton.addEventListener("click", () => {
  if (!client || !window.confirm(tx("grid.confirm_end"))) {
    return;
  }
  if (!client.notice("end")) {
    client.reason = tx("grid.not_ended");
    status();
  }
});

if (room) {
  client = new HubClient({ url: hubUrl(), room, name: "web viewer", roles: ROLE_VIEW, token,
    onMessage, onState: status });
  client.start();
}

// The rows the grid shows: the whole table, or a large room's page (pager.js: `slots` says
// each one's cell of `cells`); which seats they are (not their points: the layout's key).
function seatsShape() {
  return `${table.version}:${table.dims}:${pager.paged}:${pager.offset}:${pager.size}:` +
    `${pager.held.offset}`;
}

function currentRows() {
  const shape = seatsShape();
  const v = `${shape}:${table.staleVersion}:${table.updates}`;
  if (v !== rowsVersion) {
    rowsVersion = v;
    rowsShape = shape;
    rows = pager.page(table.rows(), table.dims, table.version);
  }
  return rows;
}

function fit() {
  const dpr = window.devicePixelRatio || 1;
  const [cw, ch] = cssSize(labelsCanvas);             // the faces' layer has the same box
  const w = Math.max(1, Math.round(cw * dpr));
  const h = Math.max(1, Math.round(ch * dpr));
  for (const c of renderer.offscreen ? [labelsCanvas] : [renderer.canvas, labelsCanvas]) {
    if (c.width !== w || c.height !== h) { c.width = w; c.height = h; }
  }
  return [w, h, dpr];
}

// The width of one grid cell: the distance between neighbours in a row, or the whole width.
function cellWidth(n, w) {
  if (n > 1 && cellLayout[4] === cellLayout[1]) return cellLayout[3] - cellLayout[0];
  return w;
}

const fitCache = new Map();
function drawLabels(names, stale, w, h, dpr, labelPx) {
  labels.clearRect(0, 0, w, h);
  view.labels = [];
  if (!labelPx) return;
  const size = Math.min(14 * dpr * view.textSize, Math.max(8 * dpr, labelPx * 0.78));
  const font = `${Math.round(size)}px system-ui, sans-serif`;
  if (labels.font !== font) fitCache.clear();
  labels.font = font;
  labels.textAlign = "center";
  labels.textBaseline = "top";
  const maxW = Math.max(1, cellWidth(cellLayout.length / 3, w) - 6 * dpr);
  view.cellWidth = maxW;
  if (fitCache.size > 5000) fitCache.clear();
  names.forEach((name, i) => {
    const text = fitText(labels, name, maxW, fitCache);
    view.labels.push(text);
    labels.fillStyle = stale[i] ? "rgba(230,230,235,0.6)" : "rgb(230,230,235)";
    labels.fillText(text, layout[i * 3], h - layout[i * 3 + 1] + layout[i * 3 + 2] + 4 * dpr);
  });
}

// Draw at the next animation frame (once however many things asked for it).
function requestDraw() {
  if (drawPending) return;
  drawPending = true;
  last = performance.now();
  nextFrame();
}

// The next draw: a display frame, or when the faces are a worker's (OffscreenCanvas) a task
// of its own, as a display frame asked for costs a slow CPU the page's whole lifecycle
// (style, layout, paint, commit) every time; the names' canvas is drawn as seldom as they
// change.
// A hidden tab draws nothing (as a display frame would not come): the draw waits for the tab to
// be shown again.
function nextFrame() {
  if (!renderer.offscreen) requestAnimationFrame(frame);
  else if (document.hidden) hiddenDraw = true;
  else setTimeout(() => frame(performance.now()), 0);
}
let hiddenDraw = false;
document.addEventListener("visibilitychange", () => {
  if (document.hidden || !hiddenDraw) return;
  hiddenDraw = false;
  nextFrame();
});

// Wait for the worker to finish a frame (or a second), or until the display frame before
// the next draw is due: a rAF callback every display frame only to wait costs a slow CPU a
// main-thread frame each time.
function waitToDraw(now) {
  drawPending = true;
  let woken = false;
  const wake = () => {
    if (woken) return;
    woken = true;
    renderer.onDone = null;
    nextFrame();
  };
  if (renderer.behind && renderer.behind()) {
    renderer.onDone = wake;
    setTimeout(wake, 1000);
  } else {
    setTimeout(wake, Math.max(0, drawDue - now - (renderer.offscreen ? 0 : 12)));
  }
}

function frame(now) {
  drawPending = false;
  if (now < drawDue - 4 || (renderer.behind && renderer.behind())) {
    waitToDraw(now);
    return;
  }
  // Due one period after the last due time, not after now: a frame that came a display frame
  // late is made up by the next (a 30 Hz cadence on a 60 Hz display otherwise drops to 20 Hz
  // at the first late frame and stays there); at most one period of lateness is made up.
  const period = 1000 / (table.people.size > BIG_ROOM ? BIG_ROOM_DRAW_HZ : MAX_DRAW_HZ);
  drawDue = Math.max(drawDue, now - period) + period;
  const dt = Math.min((now - last) / 1000, 0.25);
  last = now;
  const [w, h, dpr] = fit();
  if (pager.paged) fitPage(w, h, dpr, LABEL_PX * dpr * view.textSize);
  const { ids, names, stale, points, slots, cells } = currentRows();
  const n = ids.length;
  // Not on the points: a frame of moving faces neither lays out the grid nor redraws the names.
  const key = `${table.version}:${w}x${h}:${n}:${view.textSize}:${rowsShape}`;
  let labelPx = 0;
  if (pager.paged) labelPx = LABEL_PX * dpr * view.textSize;
  else if (n && gridLayout(n, w, h)[2] > MIN_LABEL_RADIUS_PX * dpr) {
    labelPx = LABEL_PX * dpr * view.textSize;
  }
  if (key !== view.layoutKey) {
    view.layoutKey = key;
    cellLayout = pager.paged ? pageLayout(pager.cols, Math.ceil(cells / pager.cols), w, h,
      labelPx) : gridLayout(n, w, h, labelPx);
    layout = pager.paged ? pickSlots(cellLayout, slots) : cellLayout;
    records = new Float32Array(n * 16);
    if (view.namesHidden !== (n > 0 && !labelPx)) {
      view.namesHidden = n > 0 && !labelPx;          // a big room: the list has the names
      status();
    }
  }
  const connected = client !== null && client.state === "joined";
  // A connected room with nobody in it says so where the faces would be (disconnected: the
  // status line says why).
  emptyEl.hidden = !(connected && n === 0 && (!pager.paged || pager.total === 0));
  // The names are the key's (its table version); the quiet marks the page's own (a large
  // room's margins go quiet and back all the time).
  const lkey = `${key}:${stale.map(Number).join("")}`;
  if (lkey !== labelKey) { labelKey = lkey; drawLabels(names, stale, w, h, dpr, labelPx); }
  const shown = smoother.update(ids, points, dt);
  let moving = false;
  for (let i = 0; i < shown.length; i++) {
    if (Math.abs(shown[i] - points[i]) > SETTLED) { moving = true; break; }
  }
  if (model && n && model.dims === table.dims) {
    const faces = model.physical(shown, n);
    const dim = stale.map((s) => (s || !connected ? STALE_BRIGHTNESS : 1));
    faceRecords(faces, layout, dim, n, records);
    renderer.draw(records, n, w, h);
    view.faces = n;
    view.names = names;             // the faces' whole names, in cell order
    view.dimmed = dim.filter((d) => d !== 1).length;
  } else {
    renderer.clear(w, h);
    view.faces = 0;
  }
  view.frames += 1;
  if (moving) requestDraw();
}

// The mood statistics after a change, at most every MOOD_UPDATE_S.
function scheduleMood() {
  if (moodTimer !== null) return;
  const wait = Math.max(0, moodAt + MOOD_UPDATE_S * 1000 - performance.now());
  moodTimer = setTimeout(() => { moodTimer = null; updateMood(); }, wait);
}

// The room's mood from the table's points (not the smoothed ones): alerts always, the
// overview, the list and the spoken summary when they changed.
function updateMood() {
  const now = performance.now();
  moodAt = now;
  if (pager.paged) { updateHubMood(now); return; }
  const { ids, names, stale, points } = currentRows();
  const n = ids.length;
  const s = tracker.update(points, stale, n, table.dims, now / 1000, ids);
  moodSaid(s, () => moodView.draw(tracker, s, { ids, names, stale, points }, table.dims, model));
}

// What a mood update tells the teacher: the counters, the alert on the status line, the room in
// words (shown and spoken), and the overview drawn by ``draw`` when it is shown.
function moodSaid(s, draw) {
  view.mood.summary = s;
  view.mood.updates += 1;
  view.mood.fired += tracker.fired.length;
  const alert = tracker.statusLine();
  if (alert !== view.mood.alert) { view.mood.alert = alert; status(); }
  const words = roomWords(s);
  setText(summaryEl, words);
  announcer.say(alert ? `${alert}. ${words}` : words);
  view.announced = announcer.spoken;
  if (view.mood.shown && draw()) view.mood.draws += 1;
  if (view.listShown) fillList();
}
setInterval(updateMood, MOOD_TICK_S * 1000);

// A large room's mood: from the hub's SUMMARY alone (counts, mean, spread, density), so the
// overview of 10,000 costs what a room of 30 does; the region's names come from MEMBERS.
function updateHubMood(now) {
  const hub = view.hub.summary;
  if (!hub) return;
  const s = tracker.updateFrom(fromHubSummary(hub, tracker.regions, now / 1000));
  moodSaid(s, () => moodView.drawHub(tracker, s, table.dims, model));
}

// The room in one sentence: how many, and where they are.
function roomWords(s) {
  if (!s.n) return tx("grid.nobody");
  const parts = s.labels.map((lb, k) => [lb, s.counts[k]]).filter(([, c]) => c > 0)
    .sort((a, b) => b[1] - a[1]).map(([lb, c]) => tx("grid.count_in", { n: c, region: word(lb) }));
  return tx("grid.summary", { people: tn("report.people", s.n),
    quiet: tx("mood.n_quiet", { n: s.nStale }),
    parts: parts.length ? tx("grid.parts", { list: parts.join(tx("report.comma")) }) : "" });
}

// The list view: everyone with their region, in name order.
function fillList() {
  const { ids, names, stale, points } = currentRows();
  const n = names.length;
  const reg = classify(tracker.regions, points, n, table.dims);
  const order = [...names.keys()].sort((a, b) => names[a].localeCompare(names[b]));
  const body = document.getElementById("list-body");
  const html = n ? order.map((i) => [names[i], word(tracker.regions.labels[reg[i]]),
    tx(stale[i] ? "grid.state_quiet" : "grid.state_active")]) : [[EMPTY_TEXT]];
  const key = JSON.stringify(html) + (IS_HOST ? ids.join(",") : "");
  if (body.dataset.key === key) return;
  body.dataset.key = key;
  body.replaceChildren(...html.map((cells, j) => {
    const tr = document.createElement("tr");
    for (const c of cells) {
      const td = document.createElement("td");
      td.textContent = c;
      if (c === cells[0] && cells.length > 1) td.dir = "auto";   // the name, isolated
      if (cells.length === 1) td.colSpan = 3;        // an empty room: one line across
      tr.append(td);
    }
    // A host's keyboard way to remove someone: a button beside the name (classcontrols.js).
    if (IS_HOST && n) tr.firstChild.append(controls.removeButton(ids[order[j]], names[order[j]]));
    return tr;
  }));
}

// The index of the face (with its name) under a pointer event, or -1.
function faceAt(ev) {
  const r = labelsCanvas.getBoundingClientRect();
  const dpr = window.devicePixelRatio || 1;
  const x = (ev.clientX - r.left) * dpr, y = (r.bottom - ev.clientY) * dpr;
  const { names } = currentRows();
  for (let i = 0; i < names.length; i++) {
    const dx = x - layout[i * 3], dy = y - layout[i * 3 + 1], rad = layout[i * 3 + 2];
    if (Math.abs(dx) <= rad * 1.1 && dy <= rad && dy >= -rad - LABEL_PX * dpr * view.textSize) {
      return i;
    }
  }
  return -1;
}

// The full name of the face under the pointer (hover with a mouse, a tap on a touch screen).
function showTip(ev) {
  const r = labelsCanvas.getBoundingClientRect();
  const { names } = currentRows();
  const found = faceAt(ev);
  tip.hidden = found < 0;
  if (found < 0) return;
  setText(tip, names[found]);
  tip.style.left = `${Math.min(ev.clientX - r.left + 12, r.width - 160)}px`;
  tip.style.top = `${ev.clientY - r.top + 12}px`;
}
const stage = document.getElementById("stage");
stage.addEventListener("pointermove", showTip);
stage.addEventListener("pointerdown", showTip);
stage.addEventListener("pointerleave", () => { tip.hidden = true; });
// A host's click on a face: its menu, "Remove from the class" (classcontrols.js).
const controls = new ClassControls({ header: document.querySelector("header.top"), stage,
  host: IS_HOST, client: () => client, faceAt: (ev) => {
    const i = faceAt(ev);
    const { ids, names } = currentRows();
    return i < 0 ? null : { id: ids[i], name: names[i] };
  } });
Object.defineProperty(view, "controls", { get: () => controls });

window.addEventListener("resize", requestDraw);
new ResizeObserver(requestDraw).observe(labelsCanvas);
setTextSize(view.textSize);
status();
if (!room) statusEl.textContent = tx("grid.open_room");
showMood(params.get("mood") === "1");
showList(params.get("list") === "1");
requestDraw();
