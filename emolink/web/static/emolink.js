// emolink for other apps: the module a chat or teaching app imports (no build step). The hub's
// own pages run the same files (client.js, protocol.js, model.js, renderer.js); this one adds
// the public face: `Sender` and `Receiver` as EventTargets, the built-in model, `drawFace`.
// Served by every hub at /app/emolink.js; declarations in emolink.d.ts; documented in README.md.
import { HubClient, RoomTable } from "./client.js";
import { faceRecords } from "./geometry.js";
import { EmotionModel, OUTPUTS } from "./model.js";
import { checkName } from "./names.js";
import { dequantise, ROLE_SEND, ROLE_VIEW } from "./protocol.js";
import { makeRenderer } from "./renderer.js";
import { PAPER_ID, PAPER_WEIGHTS_B64 } from "./weights.js";

export { HubClient, RoomTable, hubUrl, tokenClaims, STALL_AFTER_S, RECONNECT_AFTER_S, RATE_HZ,
  STATES } from "./client.js";
export { EmotionModel, WeightsError, FACE_PARAMS, modelId } from "./model.js";
export { ProtocolError, quantise, dequantise, VERSION, ROLE_SEND, ROLE_VIEW } from "./protocol.js";
export { TEACHING } from "./teach.js";

let builtin = null;

// The model every hub runs unless told otherwise (the paper's 2-axis map).
export function defaultModel() {
  if (builtin === null) {
    const bytes = Uint8Array.from(atob(PAPER_WEIGHTS_B64), (c) => c.charCodeAt(0));
    builtin = new EmotionModel(bytes, PAPER_ID);
  }
  return builtin;
}

// A hub address (http(s):// or ws(s)://, a path is kept) -> its websocket URL.
export function websocketUrl(hub) {
  const u = new URL(hub);
  if (u.protocol === "http:") u.protocol = "ws:";
  else if (u.protocol === "https:") u.protocol = "wss:";
  else if (u.protocol !== "ws:" && u.protocol !== "wss:") {
    throw new Error(`hub URL must be http(s):// or ws(s)://, not ${hub}`);
  }
  return u.href;
}

// ... and its http(s) origin, where /model and /app/ are.
export function httpBase(hub) {
  const u = new URL(websocketUrl(hub));
  return `${u.protocol === "wss:" ? "https:" : "http:"}//${u.host}`;
}

function checkText(value, what) {
  if (typeof value !== "string" || value.length === 0) throw new TypeError(`${what}: a string`);
  if (new TextEncoder().encode(value).length > 64) throw new RangeError(`${what}: over 64 bytes`);
}

// What Sender and Receiver share: one HubClient and its states as events.
//   "state"   {state, reason}   every change (STATES: connecting, joined, stalled, backoff,
//                               refused, closed; the Python clients' names)
//   "joined"  {participantId, dims, modelId, resumed}   each WELCOME (again after a reconnect;
//             resumed: the hub gave this participant its old id back, viewers saw no leave)
//   "stalled" {reason}   "refused" {reason}   "closed" {reason}
class Link extends EventTarget {
  constructor(opts, roles) {
    super();
    const { hub, room, name, token = null, WebSocket, stallAfter, reconnectAfter, liveness,
      resume } = opts;
    checkText(room, "room");
    checkName(name);             // the hub's rules for a name, in its words (names.js)
    const hubs = [].concat(hub);
    if (hubs.length === 0) throw new TypeError("hub: a URL or a list of URLs");
    this.hubs = hubs;
    this.room = room;
    this.name = name;
    this.model = null;
    const options = { url: hubs.map(websocketUrl), room, name, roles, token,
      modelId: PAPER_ID, onMessage: (m) => this.message(m), onState: () => this.changed() };
    for (const [k, v] of Object.entries({ WebSocket, stallAfter, reconnectAfter, liveness,
      resume })) {
      if (v !== undefined) options[k] = v;
    }
    this.client = new HubClient(options);
    this.seen = "";
    this.client.start();
  }

  get state() { return this.client.state; }
  get reason() { return this.client.reason; }
  get participantId() { return this.client.welcome ? this.client.welcome.participantId : null; }
  get dims() { return this.client.welcome ? this.client.welcome.dims : null; }

  emit(type, detail = {}) {
    this.dispatchEvent(new CustomEvent(type, { detail }));
  }

  changed() {
    const { state, reason } = this.client;
    if (state === this.seen) return;
    this.seen = state;
    this.emit("state", { state, reason });
    if (state === "stalled" || state === "refused" || state === "closed") {
      this.emit(state, { reason });
    }
  }

  message(msg) {
    if (msg.type === "welcome") {
      if (msg.modelId === PAPER_ID) this.setModel(defaultModel());
      this.emit("joined", { participantId: msg.participantId, dims: msg.dims,
        modelId: msg.modelId, resumed: this.client.keptSeat });
    } else if (msg.type === "model") {
      try {
        this.setModel(new EmotionModel(msg.weights, msg.modelId));
      } catch (e) {
        this.emit("error", { reason: `the hub's model is unusable (${e.message})` });
      }
    }
  }

  setModel(model) {
    if (this.model && this.model.id === model.id) return;
    this.model = model;
    this.client.modelId = model.id;
    this.emit("model", { model });
  }

  close() {
    this.client.close();
  }
}

// A participant: `setPoint` at any rate; at most `rate` points a second reach the hub, the
// latest always, re-sent every 5 s and after a reconnect; `close()` sends the final one first.
export class Sender extends Link {
  constructor(opts) {
    super(opts, ROLE_SEND);
    this.point = null;
  }

  setPoint(point) {
    if (!Array.isArray(point) || point.length < 2 || point.length > 3 ||
        !point.every(Number.isFinite)) {
      throw new TypeError("a point is [x, y] or [x, y, z] of finite numbers");
    }
    this.point = point.map((v) => Math.min(1, Math.max(-1, v)));
    this.client.setPoint(this.point);
  }

  get pointsSent() { return this.client.pointsSent; }

  // The room's model, for a preview of one's own face: the built-in one, or the hub's /model.
  async loadModel() {
    if (this.model) return this.model;
    const id = this.client.welcome ? this.client.welcome.modelId : null;
    if (id === null) throw new Error("not joined yet");
    const r = await fetch(`${httpBase(this.hubs[0])}/model`, { cache: "no-cache" });
    this.setModel(new EmotionModel(new Uint8Array(await r.arrayBuffer()), id));
    return this.model;
  }
}

// A viewer: the room's participants as a table (`participants()`, `get(id)`) and as events:
//   "join" {id, name}   "leave" {id, name}   "point" {id, point}   "stale" {id}
//   "watchers" {watchers}   "frame" {frame}   "model" {model}
export class Receiver extends Link {
  constructor(opts) {
    super({ name: "web viewer", ...opts }, ROLE_VIEW);
    this.table = new RoomTable(2);
  }

  message(msg) {
    if (msg.type === "welcome" && msg.dims !== this.table.dims) {
      this.table = new RoomTable(msg.dims);
    }
    super.message(msg);
    if (msg.type === "frame") this.apply(msg);
  }

  apply(frame) {
    const before = new Map([...this.table.people].map(([id, p]) => [id, p.name]));
    const watchers = this.table.watchers;
    this.table.apply(frame);
    for (const [id, name] of before) {
      if (!this.table.people.has(id)) this.emit("leave", { id, name });
    }
    for (const [id, p] of this.table.people) {
      if (!before.has(id)) this.emit("join", { id, name: p.name });
    }
    const size = 2 + this.table.dims;
    for (let i = 0; i + size <= frame.points.length; i += size) {
      const id = (frame.points[i] << 8) | frame.points[i + 1];
      if (this.table.people.has(id)) this.emit("point", { id, point: this.get(id).point });
    }
    for (const id of frame.stale) if (this.table.people.has(id)) this.emit("stale", { id });
    if (this.table.watchers !== watchers) {
      this.emit("watchers", { watchers: this.table.watchers });
    }
    this.emit("frame", { frame });
  }

  get watchers() { return this.table.watchers; }

  // One participant: {id, name, point: [x, y(, z)], stale}, or null.
  get(id) {
    const p = this.table.people.get(id);
    if (!p) return null;
    return { id, name: p.name, point: Array.from(p.q, dequantise), stale: p.stale };
  }

  // Everyone in the room, in join order.
  participants() {
    return [...this.table.people.keys()].sort((a, b) => a - b).map((id) => this.get(id));
  }
}

// drawFace draws with one shared renderer (one WebGL context for every face on the page:
// browsers allow only a few contexts at once) and copies the result to the canvas's 2-D context.
const shared = { webgl: null, "2d": null };
const drawn = new Set();             // canvases drawFace drew on and releaseFace did not release

// One face filling `canvas` (its pixel size): `face` is a point [x, y(, z)] run through `model`
// (default: the built-in one), or six physical face parameters. Drawn with WebGL, or canvas 2D
// where WebGL is missing or `force2d`; the canvas itself is drawn on with its 2-D context.
// Returns the renderer's kind, "webgl" or "2d".
export function drawFace(canvas, face, { model = null, brightness = 1, force2d = false } = {}) {
  const ctx = canvas.getContext("2d");
  if (!ctx) throw new Error("drawFace draws on a canvas's 2D context; this one has another");
  const params = faceParams(face, model || defaultModel());
  let renderer = shared[force2d ? "2d" : "webgl"];
  if (!renderer) {
    renderer = makeRenderer(document.createElement("canvas"), force2d);
    shared[force2d ? "2d" : "webgl"] = renderer;
    if (renderer.kind === "2d") shared["2d"] = renderer;
  }
  const { width: w, height: h } = canvas;
  const out = renderer.canvas;
  if (out.width !== w || out.height !== h) { out.width = w; out.height = h; }
  renderer.draw(faceRecords(params, [w / 2, h / 2, 0.45 * Math.min(w, h)], [brightness], 1),
    1, w, h);
  ctx.drawImage(out, 0, 0);
  drawn.add(canvas);
  return renderer.kind;
}

function faceParams(face, model) {
  const values = Array.from(face);
  if (!values.every(Number.isFinite)) throw new TypeError("a face is finite numbers");
  if (values.length === OUTPUTS) return Float32Array.from(values);
  if (values.length !== model.dims) {
    throw new TypeError(`a face is ${model.dims} coordinates or ${OUTPUTS} face parameters`);
  }
  return model.physical(Float32Array.from(values), 1);
}

// `canvas` needs no more faces; when no canvas does, the shared WebGL context is given back.
export function releaseFace(canvas) {
  drawn.delete(canvas);
  if (drawn.size > 0) return;
  for (const kind of ["webgl", "2d"]) {
    const r = shared[kind];
    const lose = r && r.gl && r.gl.getExtension("WEBGL_lose_context");
    if (lose) lose.loseContext();
    shared[kind] = null;
  }
}
