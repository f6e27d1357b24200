// The join page and the emotion map (/?room=R&name=N[&token=T]): point with mouse, touch or
// keys (1-9 teaching faces, arrows nudge, 0 or space neutral, the wheel or the slider for a
// third axis); the preview is your face as the receivers draw it; the point goes to the hub at
// most 10 times a second, the last one always.
import { HubClient, hubUrl, tokenClaims } from "./emolink.js";
import { faceRecords } from "./geometry.js";
import { EmotionModel } from "./model.js";
import { ROLE_SEND } from "./protocol.js";
import { makeRenderer } from "./renderer.js";
import { Smoother } from "./smoothing.js";
import { TEACHING } from "./teach.js";

export const NUDGE = 0.05;
export const WHEEL_STEP = 0.1;
export const EDGE_SLACK = 1.05;      // presses this far past the map's edge still count
export const PAD_PX = 12;            // CSS pixels between the canvas edge and the map square,
                                     // so the pointer shows whole at the corners

const params = new URLSearchParams(window.location.search);
const token = params.get("token");
const claims = token ? tokenClaims(token) : null;
const room = params.get("room") || (claims && claims.room) || "";
const name = (claims && claims.name) || params.get("name") || "";
const statusEl = document.getElementById("status");

const state = { room, name, point: [0, 0], dims: 2, sent: 0, modelId: null, state: "",
  reason: "", renderer: "", pointsSent: 0, pad: PAD_PX };
window.emolinkMap = state;

if (!room || !name) {
  const form = document.getElementById("join");
  form.hidden = false;
  document.getElementById("room").value = room;
  document.getElementById("name").value = name;
  if (token) {
    const t = document.getElementById("token");
    t.value = token;
    t.disabled = false;
  }
  statusEl.textContent = "not joined: choose a room and a name";
} else {
  startMap();
}

function startMap() {
  document.getElementById("mapper").hidden = false;
  const mapCanvas = document.getElementById("map");
  const ctx = mapCanvas.getContext("2d");
  const renderer = makeRenderer(document.getElementById("preview"),
    params.get("render") === "2d");
  const previewCanvas = renderer.canvas;
  const zInput = document.getElementById("z");
  state.renderer = renderer.kind;
  let model = null;
  let teaching = TEACHING[2];
  let smoother = null;
  let last = performance.now();
  let client = null;

  const clamp = (v) => Math.min(1, Math.max(-1, v));

  function setPoint(p) {
    state.point = p.map(clamp);
    if (state.dims === 3) zInput.value = String(state.point[2]);
    if (client) client.setPoint(state.point);
    state.sent += 1;
    drawMap();
  }

  function status() {
    const s = client ? client.state : "connecting";
    const words = { connecting: "connecting...", connected: "connected", stalled: "link stalled",
      waiting: "reconnecting", refused: "refused", closed: "closed" }[s] || s;
    const w = client && client.welcome;
    const who = w ? ` as ${name} (id ${w.participantId})` : "";
    const why = client && client.reason && s !== "connected" ? `: ${client.reason}` : "";
    const counts = client && client.counts ? `  |  ${client.counts.watchers} watching  |  ` +
      `${client.counts.participants} in the room` : "";
    statusEl.textContent = `${room}  |  ${words}${who}${why}${counts}`;
    statusEl.classList.toggle("bad", s === "refused" || s === "waiting");
    state.state = s;
    state.reason = client ? client.reason : "";
  }

  async function loadModel(id) {
    if (model && model.id === id) return;
    try {
      const r = await fetch("/model", { cache: "no-cache" });
      model = new EmotionModel(new Uint8Array(await r.arrayBuffer()), id);
      state.modelId = model.id;
    } catch (e) {
      client.reason = `cannot load the room's model (${e.message})`;
      status();
    }
  }

  function onMessage(msg) {
    if (msg.type === "welcome") {
      if (msg.dims !== state.dims) {
        state.dims = msg.dims;
        teaching = TEACHING[msg.dims] || teaching;
        zInput.hidden = msg.dims !== 3;
        setPoint([...state.point, 0, 0].slice(0, msg.dims));
      }
      loadModel(msg.modelId);
    } else if (msg.type === "status") {
      client.counts = msg;
    }
    status();
  }

  client = new HubClient({ url: hubUrl(), room, name, roles: ROLE_SEND, token, onMessage,
    onState: status });
  client.start();
  Object.defineProperty(state, "pointsSent", { get: () => client.pointsSent });
  Object.defineProperty(state, "connects", { get: () => client.connects });
  Object.defineProperty(state, "restarts", { get: () => client.restarts });

  function size(canvas) {
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(canvas.clientWidth * dpr));
    const h = Math.max(1, Math.round(canvas.clientHeight * dpr));
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
    return [w, h, dpr];
  }

  function drawMap() {
    const [cw, ch, dpr] = size(mapCanvas);
    const pad = PAD_PX * dpr;
    const w = cw - 2 * pad, h = ch - 2 * pad;
    const px = (x) => pad + (x + 1) / 2 * w;
    const py = (y) => pad + (1 - y) / 2 * h;
    ctx.fillStyle = "#1c1f26";
    ctx.fillRect(0, 0, cw, ch);
    ctx.fillStyle = "#20232c";
    ctx.fillRect(pad, pad, w, h);
    for (let i = 0; i <= 8; i++) {
      ctx.strokeStyle = i === 4 ? "#787d8c" : "#343844";
      ctx.lineWidth = dpr;
      const t = pad + Math.round(i / 8 * (w - 1)) + 0.5;
      ctx.beginPath(); ctx.moveTo(t, pad); ctx.lineTo(t, pad + h); ctx.stroke();
      const u = pad + Math.round(i / 8 * (h - 1)) + 0.5;
      ctx.beginPath(); ctx.moveTo(pad, u); ctx.lineTo(pad + w, u); ctx.stroke();
    }
    ctx.font = `${12 * dpr}px system-ui, sans-serif`;
    ctx.textAlign = "center";
    ctx.textBaseline = "middle";
    ctx.fillStyle = "#fadc78";
    teaching.faces.forEach(([label, at], i) => {
      const x = Math.min(Math.max(px(at[0]), pad + 40 * dpr), pad + w - 40 * dpr);
      const y = Math.min(Math.max(py(at[1]), pad + 12 * dpr), pad + h - 12 * dpr);
      const z = at.length === 3 ? ` (z ${at[2] >= 0 ? "+" : ""}${at[2].toFixed(1)})` : "";
      ctx.fillText(i < 9 ? `${i + 1} ${label}${z}` : label, x, y);
    });
    if (state.dims === 3) {
      ctx.textAlign = "left";
      ctx.fillStyle = "#aaaab9";
      ctx.fillText(`x: ${teaching.axes[0]}  y: ${teaching.axes[1]}  slider: ${teaching.axes[2]}`,
        pad + 6 * dpr, pad + h - 10 * dpr);
    }
    const [x, y] = [px(state.point[0]), py(state.point[1])];
    ctx.fillStyle = "white";
    ctx.beginPath(); ctx.arc(x, y, 9 * dpr, 0, 2 * Math.PI); ctx.fill();
    ctx.fillStyle = "#eb503c";
    ctx.beginPath(); ctx.arc(x, y, 5 * dpr, 0, 2 * Math.PI); ctx.fill();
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

  let dragging = null;
  mapCanvas.addEventListener("pointerdown", (ev) => {
    if (fromPointer(ev.clientX, ev.clientY)) {
      dragging = ev.pointerId;
      mapCanvas.setPointerCapture(ev.pointerId);
      mapCanvas.focus();
      ev.preventDefault();
    }
  });
  mapCanvas.addEventListener("pointermove", (ev) => {
    if (dragging === ev.pointerId) fromPointer(ev.clientX, ev.clientY);
  });
  const release = (ev) => { if (dragging === ev.pointerId) dragging = null; };
  mapCanvas.addEventListener("pointerup", release);
  mapCanvas.addEventListener("pointercancel", release);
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

  const rec = new Float32Array(16);
  function frame(now) {
    const dt = Math.min((now - last) / 1000, 1);
    last = now;
    const [w, h] = size(previewCanvas);
    if (model) {
      const target = Float32Array.from([...state.point, 0, 0].slice(0, model.dims));
      if (!smoother || smoother.dims !== model.dims) smoother = new Smoother(model.dims);
      const shown = smoother.update([1], target, dt);
      const r = 0.45 * Math.min(w, h);
      faceRecords(model.physical(shown, 1), [w / 2, h / 2, r], [1], 1, rec);
      renderer.draw(rec, 1, w, h);
    } else {
      renderer.clear(w, h);
    }
    requestAnimationFrame(frame);
  }
  window.addEventListener("resize", drawMap);
  drawMap();
  status();
  requestAnimationFrame(frame);
}
