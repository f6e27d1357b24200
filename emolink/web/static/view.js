// The class grid (/view?room=R[&token=T][&mood=1][&alert=REGION:SHARE:SECONDS]): every
// participant as a face, re-flowing on joins, leaves and resizes; names under the faces; stale
// faces (and all while disconnected) dimmed. Key M or the button shows the mood overview beside
// the grid (moodview.js); alerts (default: 20% or more in sadness for 30 s) show in the status
// line whether it is shown or not. All computed here from the table: nothing new on the wire.
import { HubClient, hubUrl, RoomTable, tokenClaims } from "./emolink.js";
import { faceRecords, gridLayout } from "./geometry.js";
import { EmotionModel } from "./model.js";
import { ROLE_VIEW } from "./protocol.js";
import { DEFAULT_HOLD_S, DEFAULT_SHARE, MoodTracker, parseRule, regionsFromTeaching }
  from "./mood.js";
import { MoodView } from "./moodview.js";
import { makeRenderer } from "./renderer.js";
import { Smoother } from "./smoothing.js";
import { TEACHING } from "./teach.js";

export const STALE_BRIGHTNESS = 0.4;
export const MIN_LABEL_RADIUS_PX = 14;
export const LABEL_PX = 18;
export const MOOD_UPDATE_S = 0.1;    // recompute the mood statistics at most 10 times a second

const params = new URLSearchParams(window.location.search);
const token = params.get("token");
const claims = token ? tokenClaims(token) : null;
const room = params.get("room") || (claims && claims.room) || "";
const statusEl = document.getElementById("status");
const labelsCanvas = document.getElementById("labels");
const renderer = makeRenderer(document.getElementById("faces"), params.get("render") === "2d");
const facesCanvas = renderer.canvas;
const labels = labelsCanvas.getContext("2d");

const view = {
  room, renderer: renderer.kind, modelId: null, faces: 0, frames: 0, hubFrames: 0,
  layoutKey: "", state: "connecting", reason: "", dimmed: 0,
  mood: { shown: false, summary: null, alert: "", rule: null, error: "", fired: 0, draws: 0 },
};
window.emolinkView = view;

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

// The alert rule: &alert=REGION[:SHARE[:SECONDS]], or the default where there is a sadness region.
function makeTracker(dims) {
  const regions = regionsFromTeaching(TEACHING[dims] || TEACHING[2]);
  const text = params.get("alert");
  let rules = [];
  view.mood.error = "";
  try {
    if (text) rules = [parseRule(text)];
    else if (regions.labels.includes("sadness")) {
      rules = [{ region: "sadness", share: DEFAULT_SHARE, hold: DEFAULT_HOLD_S }];
    }
    tracker = new MoodTracker(regions, rules);
  } catch (e) {
    view.mood.error = `alert rule not used: ${e.message}`;
    tracker = new MoodTracker(regions, []);
  }
  view.mood.rule = tracker.monitor.rules[0] || null;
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
      spark: document.getElementById("mood-spark"),
      status: document.getElementById("mood-status") }, params.get("render") === "2d");
  }
  moodAt = -Infinity;
}
moodButton.addEventListener("click", () => showMood(!view.mood.shown));
document.addEventListener("keydown", (ev) => {
  if (ev.ctrlKey || ev.metaKey || ev.altKey || ev.key.toLowerCase() !== "m") return;
  showMood(!view.mood.shown);
  ev.preventDefault();
});
showMood(params.get("mood") === "1");

function status() {
  const s = client ? client.state : "no room";
  const words = { connecting: "connecting...", connected: "connected", stalled: "link stalled",
    waiting: "reconnecting", refused: "refused", closed: "closed" }[s] || s;
  const why = client && client.reason && s !== "connected" ? `: ${client.reason}` : "";
  const alert = view.mood.alert || view.mood.error;
  statusEl.textContent = `${room || "(no room)"}  |  ${words}${why}  |  ` +
    `${table.people.size} participants  |  ${table.watchers} watching` +
    (alert ? `  |  ${alert}` : "");
  statusEl.classList.toggle("bad", s === "refused" || s === "waiting");
  statusEl.classList.toggle("alert", view.mood.alert !== "");
  view.state = s;
  view.reason = client ? client.reason : "";
}

function onMessage(msg) {
  if (msg.type === "welcome") {
    if (msg.dims !== table.dims) {
      table = new RoomTable(msg.dims);
      smoother = new Smoother(msg.dims);
      makeTracker(msg.dims);
    }
  } else if (msg.type === "model") {
    try {
      model = new EmotionModel(msg.weights, msg.modelId);
      view.modelId = model.id;
      client.modelId = model.id;      // a reconnect names it, so the hub need not resend it
    } catch (e) {
      client.reason = `the hub's model is unusable (${e.message})`;
    }
  } else if (msg.type === "frame") {
    table.apply(msg);
    view.hubFrames += 1;
  }
  status();
}

if (room) {
  client = new HubClient({ url: hubUrl(), room, name: "web viewer", roles: ROLE_VIEW, token,
    onMessage, onState: status });
  client.start();
}

function fit() {
  const dpr = window.devicePixelRatio || 1;
  const w = Math.max(1, Math.round(facesCanvas.clientWidth * dpr));
  const h = Math.max(1, Math.round(facesCanvas.clientHeight * dpr));
  for (const c of [facesCanvas, labelsCanvas]) {
    if (c.width !== w || c.height !== h) { c.width = w; c.height = h; }
  }
  return [w, h, dpr];
}

function drawLabels(names, stale, w, h, dpr, labelPx) {
  labels.clearRect(0, 0, w, h);
  if (!labelPx) return;
  const size = Math.min(14 * dpr, Math.max(8 * dpr, layout[2] * 0.22));
  labels.font = `${size}px system-ui, sans-serif`;
  labels.textAlign = "center";
  labels.textBaseline = "top";
  names.forEach((name, i) => {
    labels.fillStyle = stale[i] ? "rgba(230,230,235,0.43)" : "rgb(230,230,235)";
    labels.fillText(name, layout[i * 3], h - layout[i * 3 + 1] + layout[i * 3 + 2] + 4 * dpr);
  });
}

function frame(now) {
  const dt = Math.min((now - last) / 1000, 1);
  last = now;
  const [w, h, dpr] = fit();
  const { ids, names, stale, points } = table.rows();
  const n = ids.length;
  const key = `${table.version}:${w}x${h}:${n}`;
  let labelPx = 0;
  if (n && gridLayout(n, w, h)[2] > MIN_LABEL_RADIUS_PX * dpr) labelPx = LABEL_PX * dpr;
  if (key !== view.layoutKey) {
    view.layoutKey = key;
    layout = gridLayout(n, w, h, labelPx);
    records = new Float32Array(n * 16);
  }
  const connected = client !== null && client.state === "connected";
  const lkey = `${key}:${table.staleVersion}:${names.join("\u0000")}`;
  if (lkey !== labelKey) { labelKey = lkey; drawLabels(names, stale, w, h, dpr, labelPx); }
  const shown = smoother.update(ids, points, dt);
  if (model && n && model.dims === table.dims) {
    const faces = model.physical(shown, n);
    const dim = stale.map((s) => (s || !connected ? STALE_BRIGHTNESS : 1));
    faceRecords(faces, layout, dim, n, records);
    renderer.draw(records, n, w, h);
    view.faces = n;
    view.dimmed = dim.filter((d) => d !== 1).length;
  } else {
    renderer.clear(w, h);
    view.faces = 0;
  }
  if (now - moodAt >= MOOD_UPDATE_S * 1000) {
    moodAt = now;
    mood(now / 1000, points, stale, n);
  }
  view.frames += 1;
  requestAnimationFrame(frame);
}

// The room's mood from the table's points (not the smoothed ones): alerts always, the overview
// when shown.
function mood(t, points, stale, n) {
  const s = tracker.update(points, stale, n, table.dims, t);
  view.mood.summary = s;
  view.mood.fired += tracker.fired.length;
  const alert = tracker.statusLine();
  if (alert !== view.mood.alert) { view.mood.alert = alert; status(); }
  if (view.mood.shown) {
    moodView.draw(tracker, s, points, stale, table.dims, model);
    view.mood.draws += 1;
  }
}

status();
if (!room) statusEl.textContent = "no room: open /view?room=NAME";
requestAnimationFrame(frame);
