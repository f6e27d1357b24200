// The join page and the emotion map (/?room=R&name=N[&token=T]): point with mouse, touch or
// keys (1-N teaching faces, arrows nudge, 0 or space neutral, the wheel or the slider for a
// third axis), or pick a face from the radio group; the preview is your face as the receivers
// draw it; the point goes to the hub at most 10 times a second, the last one always, and the
// starting point (neutral) as soon as the page joins. The map and the preview draw only when
// something changed.
import { HubClient, hubUrl, tokenClaims } from "./emolink.js";
import { faceRecords } from "./geometry.js";
import { EmotionModel } from "./model.js";
import { NAME_EMPTY, NAME_INVISIBLE, nameProblem } from "./names.js";
import { ROLE_SEND } from "./protocol.js";
import { dragToPlace, fitCanvas, MapPicture } from "./mapdraw.js";
import { makeRenderer } from "./renderer.js";
import { Smoother } from "./smoothing.js";
import { TEACHING } from "./teach.js";
import { isolate, label, labelNote, LANG, languageSwitch, localize, num, t, tn } from "./i18n.js";
import { advice, setIsolated, setText, stateWords, utf8Bytes } from "./ui.js";
import { ClassNotices, removedAdvice } from "./classnotices.js";

export const NUDGE = 0.05;
export const WHEEL_STEP = 0.1;
export const EDGE_SLACK = 1.05;      // presses this far past the map's edge still count
export const PAD_PX = 12;            // CSS pixels between the canvas edge and the map square,
                                     // so the pointer shows whole at the corners
export const MAX_NAME_BYTES = 64;    // protocol.md: a name is at most 64 bytes of UTF-8
export const SETTLED = 1e-3;         // the preview stops drawing once this close to its target

const params = new URLSearchParams(window.location.search);
const token = params.get("token");
const claims = token ? tokenClaims(token) : null;
const room = params.get("room") || (claims && claims.room) || "";
const name = (claims && claims.name) || params.get("name") || "";
const statusEl = document.getElementById("status");

const bannerEl = document.getElementById("banner");
// Who records the class, a link about to expire (protocol.md NOTICE): lines in the header.
const classNotices = new ClassNotices(document.querySelector("header.top"));
localize();
languageSwitch(document.getElementById("lang"));
const SEP = "  |  ";

const state = { room, name, point: [0, 0], dims: 2, sent: 0, modelId: null, state: "",
  reason: "", renderer: "", pointsSent: 0, pad: PAD_PX, mapDraws: 0, previewDraws: 0,
  showing: "neutral", enabled: true };
window.emolinkMap = state;

// Why the hub would refuse a name (names.js), as a sentence in the page's language; "" for a
// good name. (Too long is said with its byte count, by the caller.)
function nameRefusal(value) {
  const problem = nameProblem(value);
  if (!problem) return "";
  if (problem === NAME_EMPTY) return t("name.empty");
  if (problem === NAME_INVISIBLE) return t("name.invisible");
  return t("name.control");
}

// The name field applies the hub's rules (bytes counted as the hub counts them, no invisible or
// direction-changing characters), so a name the hub would refuse never leaves.
function checkName(input) {
  const bytes = utf8Bytes(input.value.normalize("NFC"));
  input.setCustomValidity(bytes > MAX_NAME_BYTES ? t("name.too_long_field", { bytes,
    max: MAX_NAME_BYTES, cjk: Math.floor(MAX_NAME_BYTES / 3) }) : nameRefusal(input.value));
}

if (!room || !name) {
  const form = document.getElementById("join");
  form.hidden = false;
  document.getElementById("room").value = room;
  const nameInput = document.getElementById("name");
  nameInput.value = name;
  nameInput.addEventListener("input", () => checkName(nameInput));
  form.addEventListener("submit", (ev) => {
    checkName(nameInput);
    if (!form.reportValidity()) ev.preventDefault();
  });
  if (token) {
    const t = document.getElementById("token");
    t.value = token;
    t.disabled = false;
  }
  const langInput = document.getElementById("join-lang");   // the map opens in this language
  langInput.value = LANG;
  langInput.disabled = false;
  if (claims && claims.role === "class" && room) {     // a class link: only the name to type
    document.getElementById("room").readOnly = true;
    nameInput.focus();
    setIsolated(statusEl, t("join.class_status", { room: isolate(room) }));
  } else {
    statusEl.textContent = t("join.open_status");
  }
} else if (utf8Bytes(name.normalize("NFC")) > MAX_NAME_BYTES) {
  bannerEl.hidden = false;
  bannerEl.textContent = t("name.too_long_banner", { bytes: utf8Bytes(name.normalize("NFC")),
    max: MAX_NAME_BYTES });
  setIsolated(statusEl, t("name.too_long_status", { room: isolate(room) }));
} else if (nameProblem(name)) {
  bannerEl.hidden = false;
  bannerEl.textContent = t("name.go_back", { problem: nameRefusal(name) });
  setIsolated(statusEl, t("name.bad_status", { room: isolate(room),
    problem: nameRefusal(name) }));
} else {
  startMap();
}

// The nearest teaching face to point p (the first of equals).
function nearestFace(teaching, p) {
  let best = 0, bestD = Infinity;
  teaching.faces.forEach(([, at], i) => {
    let d = 0;
    for (let k = 0; k < at.length; k++) d += (at[k] - (p[k] || 0)) ** 2;
    if (d < bestD) { bestD = d; best = i; }
  });
  return teaching.faces[best][0];
}

// A teaching face's word in the page's language (its set's [labels]), else its own label.
function word(teaching, key) {
  return label(teaching.name, key);
}

function startMap() {
  document.getElementById("mapper").hidden = false;
  const mapCanvas = document.getElementById("map");
  const picture = new MapPicture(mapCanvas, PAD_PX);
  const renderer = makeRenderer(document.getElementById("preview"),
    params.get("render") === "2d");
  const previewCanvas = renderer.canvas;
  const zInput = document.getElementById("z");
  const showingEl = document.getElementById("showing");
  const facesEl = document.getElementById("faces");
  state.renderer = renderer.kind;
  let model = null;
  let teaching = TEACHING[2];
  let smoother = null;
  let last = performance.now();
  let client = null;
  let previewPending = false;
  let modelFailed = false;

  const clamp = (v) => Math.min(1, Math.max(-1, v));

  function setPoint(p) {
    if (!state.enabled) return;
    state.point = p.map(clamp);
    if (state.dims === 3) zInput.value = String(state.point[2]);
    if (client) client.setPoint(state.point);
    state.sent += 1;
    showing();
    drawMap();
    wakePreview();
  }

  // "you are showing: happy" in words, the slider's value text and the radio group's choice.
  function showing() {
    const face = nearestFace(teaching, state.point);
    state.showing = face;
    const emotion = word(teaching, face);
    setText(showingEl, t("map.showing", { emotion }));
    const [x, y] = state.point;
    mapCanvas.setAttribute("aria-valuetext", t("map.valuetext", { emotion, x: num(x, 2),
      y: num(y, 2) }));
    mapCanvas.setAttribute("aria-valuenow", x.toFixed(2));
    for (const r of facesEl.querySelectorAll("input")) {
      const at = teaching.faces[Number(r.value)][1];
      r.checked = at.every((v, k) => Math.abs(v - state.point[k]) < 1e-6);
    }
  }

  // One radio button per teaching face (a 44 px tap target each) and the keys hint.
  function buildFaces() {
    facesEl.querySelectorAll("label").forEach((el) => el.remove());
    teaching.faces.forEach(([face], i) => {
      const l = document.createElement("label");
      const r = document.createElement("input");
      r.type = "radio";
      r.name = "face";
      r.value = String(i);
      r.addEventListener("change", () => { if (r.checked) setPoint([...teaching.faces[i][1]]); });
      l.append(r, ` ${word(teaching, face)}`);
      facesEl.append(l);
    });
    const n = Math.min(teaching.faces.length, 9);
    // A set without this language's words shows its own, and says so once, here.
    const note = labelNote(teaching.name);
    setText(document.getElementById("keys"), t("map.keys", { n }) + (note ? ` ${note}` : ""));
    showing();
  }

  function status() {
    const s = client ? client.state : "connecting";
    const w = client && client.welcome;
    const words = w && s === "joined" ? t("map.status_as", { name: isolate(name) }) : stateWords(s);
    const counts = client && client.counts ? [tn("map.watching", client.counts.watchers),
      tn("map.participants", client.counts.participants)] : [];
    setIsolated(statusEl, [isolate(room), words, ...counts].join(SEP));
    statusEl.classList.toggle("bad", s === "refused" || s === "backoff");
    // The cause and what to do, one plain sentence, where a phone shows it: a banner that
    // wraps. (The hub's own words stay in window.emolinkMap.reason, for whoever debugs.)
    const why = client ? client.reason : "";
    const help = modelFailed ? t("map.model_failed") : removedAdvice(s, why) || advice(s, why);
    bannerEl.hidden = !help;
    setText(bannerEl, help);
    const enabled = s !== "refused" && s !== "closed";
    document.getElementById("leave").disabled = !enabled;
    if (enabled !== state.enabled) {
      state.enabled = enabled;
      document.getElementById("mapper").classList.toggle("off", !enabled);
      mapCanvas.setAttribute("aria-disabled", String(!enabled));
      for (const r of facesEl.querySelectorAll("input")) r.disabled = !enabled;
      drawMap();
    }
    state.state = s;
    state.reason = client ? client.reason : "";
  }

  async function loadModel(id) {
    if (model && model.id === id) return;
    try {
      const r = await fetch("/model", { cache: "no-cache" });
      model = new EmotionModel(new Uint8Array(await r.arrayBuffer()), id);
      state.modelId = model.id;
      drawMap();
      wakePreview();
    } catch (e) {
      client.reason = `cannot load the room's model (${e.message})`;
      modelFailed = true;
      status();
    }
  }

  function onMessage(msg) {
    classNotices.message(msg);
    if (msg.type === "welcome") {
      if (msg.dims !== state.dims) {
        state.dims = msg.dims;
        teaching = TEACHING[msg.dims] || teaching;
        zInput.hidden = msg.dims !== 3;
        buildFaces();
        setPoint([...state.point, 0, 0].slice(0, msg.dims));
      }
      loadModel(msg.modelId);
    } else if (msg.type === "status") {
      client.counts = msg;
    } else if (msg.type === "notice" && msg.kind === "notice") {
      const el = document.getElementById("notice");     // the teacher's one line, until the next
      el.hidden = false;
      setIsolated(el, t("map.from_teacher", { text: isolate(msg.text) }));
      state.notice = msg.text;
    }
    status();
  }

  client = new HubClient({ url: hubUrl(), room, name, roles: ROLE_SEND, token, onMessage,
    onState: status });
  // Leave: a clean leave (close 1000): the seat and its secret go, and the page stops.
  const leaveButton = document.getElementById("leave");
  leaveButton.addEventListener("click", () => client.close());
  // The starting point goes out on join (never stale): neutral, or after a reload inside the
  // grace the point the page showed before it.
  if (client.restoredPoint) state.point = client.restoredPoint.map(clamp);
  client.setPoint(state.point);
  showing();
  client.start();
  Object.defineProperty(state, "pointsSent", { get: () => client.pointsSent });
  Object.defineProperty(state, "connects", { get: () => client.connects });
  Object.defineProperty(state, "restarts", { get: () => client.restarts });
  Object.defineProperty(state, "resumes", { get: () => client.resumes });
  Object.defineProperty(state, "participantId",
    { get: () => (client.welcome ? client.welcome.participantId : null) });

  function drawMap() {
    // The faces labelled in the page's language (the set's name and points as they are).
    const shown = { ...teaching, faces: teaching.faces.map(([f, at]) => [word(teaching, f), at]) };
    picture.draw(shown, model, state.point, state.enabled);
    state.mapDraws = picture.draws;
    state.mapNote = picture.note;        // the 3-axis note as drawn
  }

  // A press or drag at client pixel (cx, cy); returns whether it was on the map.
  function fromPointer(cx, cy) {
    const r = mapCanvas.getBoundingClientRect();
    const x = (cx - r.left - PAD_PX) / (r.width - 2 * PAD_PX) * 2 - 1;
    const y = 1 - (cy - r.top - PAD_PX) / (r.height - 2 * PAD_PX) * 2;
    if (Math.abs(x) > EDGE_SLACK || Math.abs(y) > EDGE_SLACK) return false;
    setPoint([x, y, ...state.point.slice(2)]);
    return true;
  }

  dragToPlace(mapCanvas, () => state.enabled, fromPointer);
  mapCanvas.addEventListener("wheel", (ev) => {
    if (state.dims !== 3) return;
    ev.preventDefault();
    setPoint([state.point[0], state.point[1], state.point[2] - Math.sign(ev.deltaY) * WHEEL_STEP]);
  }, { passive: false });
  zInput.addEventListener("input", () => {
    setPoint([state.point[0], state.point[1], Number(zInput.value)]);
  });

  document.addEventListener("keydown", (ev) => {
    if (ev.target instanceof HTMLInputElement || ev.ctrlKey || ev.metaKey || ev.altKey) return;
    const moves = { ArrowLeft: [-NUDGE, 0], ArrowRight: [NUDGE, 0], ArrowUp: [0, NUDGE],
      ArrowDown: [0, -NUDGE] };
    if (/^[0-9]$/.test(ev.key)) {
      const digit = Number(ev.key);
      if (digit === 0) setPoint(new Array(state.dims).fill(0));
      else if (digit - 1 < teaching.faces.length) setPoint([...teaching.faces[digit - 1][1]]);
      else return;
    } else if (ev.key === " ") {
      setPoint(new Array(state.dims).fill(0));
    } else if (moves[ev.key]) {
      const [dx, dy] = moves[ev.key];
      setPoint([state.point[0] + dx, state.point[1] + dy, ...state.point.slice(2)]);
    } else {
      return;
    }
    ev.preventDefault();
  });

  // The preview draws while the face glides toward the point, then stops until it moves.
  function wakePreview() {
    if (previewPending) return;
    previewPending = true;
    last = performance.now();
    requestAnimationFrame(frame);
  }

  const rec = new Float32Array(16);
  function frame(now) {
    previewPending = false;
    const dt = Math.min((now - last) / 1000, 1);
    last = now;
    const [w, h] = fitCanvas(previewCanvas);
    let moving = false;
    if (model) {
      const target = Float32Array.from([...state.point, 0, 0].slice(0, model.dims));
      if (!smoother || smoother.dims !== model.dims) smoother = new Smoother(model.dims);
      const shown = smoother.update([1], target, dt);
      moving = shown.some((v, k) => Math.abs(v - target[k]) > SETTLED);
      const r = 0.45 * Math.min(w, h);
      faceRecords(model.physical(shown, 1), [w / 2, h / 2, r], [1], 1, rec);
      renderer.draw(rec, 1, w, h);
    } else {
      renderer.clear(w, h);
    }
    state.previewDraws += 1;
    if (moving) wakePreview();
  }
  window.addEventListener("resize", () => { drawMap(); wakePreview(); });
  buildFaces();
  drawMap();
  status();
  wakePreview();
}
