// One connection to the hub for a page: HELLO, the hub's messages, reconnecting with jittered
// exponential backoff (as emolink/reconnect.py; after a 1012 "service restart" close: at once,
// with up to RESTART_JITTER_S of jitter), and for a sender the point loop: at most
// `rate` points a second, the latest point always, a refresh every 5 s, re-sent on reconnect.
import * as proto from "./protocol.js";

export const BACKOFF_FIRST_S = 0.25;
export const BACKOFF_MAX_S = 10.0;
export const RESTART_JITTER_S = 1.0;
export const SERVICE_RESTART = 1012;
export const RATE_HZ = 10;
export const REFRESH_S = 5.0;

// The hub's websocket URL: the page's own origin (the hub serves this page).
export function hubUrl(loc = window.location) {
  return `${loc.protocol === "https:" ? "wss:" : "ws:"}//${loc.host}/`;
}

// The claims of a token (room, name, role), read without checking the signature (the hub
// checks it); null if it is not a JWT.
export function tokenClaims(token) {
  try {
    const part = token.split(".")[1].replace(/-/g, "+").replace(/_/g, "/");
    const json = new TextDecoder().decode(Uint8Array.from(atob(part), (c) => c.charCodeAt(0)));
    const c = JSON.parse(json);
    return typeof c === "object" && c !== null ? c : null;
  } catch (e) {
    return null;
  }
}

export class HubClient {
  // opts: url, room, name, roles, token; handlers: onMessage(msg), onState(client).
  constructor(opts) {
    Object.assign(this, { rate: RATE_HZ, token: null, onMessage: () => {}, onState: () => {} },
      opts);
    this.state = "connecting";    // connecting | connected | waiting | refused | closed
    this.reason = "";             // the last refusal or close, in words
    this.welcome = null;
    this.ws = null;
    this.delay = BACKOFF_FIRST_S;
    this.retryAt = 0;
    this.latest = null;           // quantised point (array of bytes) to send
    this.sentQ = null;
    this.lastSend = -Infinity;
    this.pointsSent = 0;
    this.connects = 0;
    this.restarts = 0;            // 1012 closes: the hub drains, reconnect now
    this.timer = null;
  }

  start() {
    this.connect();
    if (this.roles & proto.ROLE_SEND) {
      this.timer = setInterval(() => this.pump(), 1000 / this.rate);
    }
    return this;
  }

  setState(state, reason = this.reason) {
    this.state = state;
    this.reason = reason;
    this.onState(this);
  }

  connect() {
    this.connects += 1;
    this.setState("connecting");
    let ws;
    try {
      ws = new WebSocket(this.url);
    } catch (e) {
      this.retry(proto.closeWords(1006));
      return;
    }
    ws.binaryType = "arraybuffer";
    this.ws = ws;
    ws.onopen = () => {
      ws.send(proto.hello({ room: this.room, name: this.name, roles: this.roles,
        modelId: this.modelId || null, token: this.token }));
    };
    ws.onmessage = (ev) => this.receive(ev.data);
    ws.onclose = (ev) => {
      if (this.ws !== ws) return;
      this.ws = null;
      this.welcome = null;
      if (this.state === "refused" || this.state === "closed") return;
      if (ev.code === SERVICE_RESTART) {
        this.restarts += 1;
        this.retry(proto.closeWords(ev.code), RESTART_JITTER_S * Math.random());
      } else {
        this.retry(this.refusal || proto.closeWords(ev.code));
      }
      this.refusal = null;
    };
  }

  // Reconnect after `wait` seconds (default: the next jittered exponential backoff).
  retry(reason, wait = null) {
    if (wait === null) {
      wait = this.delay * (0.5 + 0.5 * Math.random());
      this.delay = Math.min(2 * this.delay, BACKOFF_MAX_S);
    }
    this.retryAt = performance.now() + wait * 1000;
    this.setState("waiting", reason);
    setTimeout(() => { if (this.state === "waiting") this.connect(); }, wait * 1000);
  }

  receive(data) {
    if (typeof data === "string") return;       // hubs send binary frames only
    let msg;
    try {
      msg = proto.parseHub(new Uint8Array(data), this.welcome ? this.welcome.dims : null);
    } catch (e) {
      this.reason = `a message from the hub was not understood (${e.message})`;
      return;
    }
    if (msg.type === "welcome") {
      this.welcome = msg;
      this.delay = BACKOFF_FIRST_S;
      this.sentQ = null;                        // a new connection: re-send the latest point
      this.setState("connected", "");
    } else if (msg.type === "error") {
      const words = proto.errorWords(msg.code, msg.text);
      if (!this.welcome && proto.isFinalRefusal(msg.code)) {
        this.setState("refused", words);
      } else {
        this.refusal = words;
        this.reason = words;
        this.onState(this);
      }
    }
    this.onMessage(msg);
  }

  // The latest point, per axis in [-1, 1]; sent by the point loop.
  setPoint(coords) {
    this.latest = coords.map(proto.quantise);
  }

  pump() {
    const ws = this.ws;
    if (!ws || this.state !== "connected" || this.latest === null) return;
    const dims = this.welcome.dims;
    const q = [...this.latest, 127, 127].slice(0, dims);
    const now = performance.now();
    const same = this.sentQ !== null && q.every((v, i) => v === this.sentQ[i]);
    if (same && now - this.lastSend < REFRESH_S * 1000) return;
    ws.send(proto.pointQ(q));
    this.sentQ = q;
    this.lastSend = now;
    this.pointsSent += 1;
  }

  close() {
    this.setState("closed", "");
    clearInterval(this.timer);
    if (this.ws) this.ws.close(1000);
  }
}

// The room as a viewer sees it: participants by id, applied from FRAMEs (protocol.md: joins,
// then points, then stale marks, then leaves; a point clears its participant's stale mark).
export class RoomTable {
  constructor(dims = 2) {
    this.dims = dims;
    this.people = new Map();      // id -> {name, q: Uint8Array, stale}
    this.version = 0;             // bumps on joins and leaves (layouts re-flow on it)
    this.staleVersion = 0;
    this.watchers = 0;
    this.updates = 0;
  }

  apply(frame) {
    if (frame.full) { this.people.clear(); this.version += 1; }
    for (const [id, name] of frame.joins) {
      const p = this.people.get(id);
      if (p) p.name = name;
      else this.people.set(id, { name, q: new Uint8Array(this.dims).fill(127), stale: false });
    }
    if (frame.joins.length || frame.leaves.length) this.version += 1;
    for (const [id, q] of proto.records(frame.points, this.dims)) {
      const p = this.people.get(id);
      if (!p) continue;
      p.q = q;
      if (p.stale) { p.stale = false; this.staleVersion += 1; }
      this.updates += 1;
    }
    for (const id of frame.stale) {
      const p = this.people.get(id);
      if (p && !p.stale) { p.stale = true; this.staleVersion += 1; }
    }
    for (const id of frame.leaves) this.people.delete(id);
    this.watchers = frame.watchers;
  }

  // Participants in join order (ids grow), as parallel arrays.
  rows() {
    const ids = [...this.people.keys()].sort((a, b) => a - b);
    const points = new Float32Array(ids.length * this.dims);
    ids.forEach((id, i) => {
      const q = this.people.get(id).q;
      for (let k = 0; k < this.dims; k++) points[i * this.dims + k] = proto.dequantise(q[k]);
    });
    return { ids, names: ids.map((id) => this.people.get(id).name),
      stale: ids.map((id) => this.people.get(id).stale), points };
  }
}
