// One connection to the hub: HELLO, the hub's messages, reconnecting with jittered exponential
// backoff (as emolink/reconnect.py; after a 1012 "service restart" close: at once, with up to
// RESTART_JITTER_S of jitter), and for a sender the point loop: at most `rate` points a second,
// the latest point always, a refresh every 5 s, re-sent on reconnect. A permanent refusal
// (ERROR AUTH, VERSION or BAD_FIELD, before or after WELCOME: a token taken over by another tab
// is one) ends the retries. Liveness: a joined connection that hears nothing for `stallAfter`
// seconds is "stalled"; after `reconnectAfter` it is dropped and made again.
import * as proto from "./protocol.js";

export const BACKOFF_FIRST_S = 0.25;
export const BACKOFF_MAX_S = 10.0;
export const RESTART_JITTER_S = 1.0;
export const SERVICE_RESTART = 1012;
export const RATE_HZ = 10;
export const REFRESH_S = 5.0;
export const STALL_AFTER_S = 3.0;
export const RECONNECT_AFTER_S = 5.0;
export const WATCHDOG_S = 0.25;
export const KEEPALIVES_TO_ARM = 3;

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

// Liveness (the `liveness` option): "on" (the default: this hub sends every connection
// something at least once a second, protocol.md) watches every joined connection for silence;
// "off" never; "auto" starts watching once the hub has shown that it keeps a quiet
// connection alive (KEEPALIVES_TO_ARM empty FRAMEs, or STATUSes that repeat the counts, in a
// row; the watch then lasts for the client's life): a hub that sends nothing while nothing
// changes is not taken for a stalled one.
export const LIVENESS = ["auto", "on", "off"];

export class HubClient {
  // opts: url, room, name, roles, token, rate, stallAfter, reconnectAfter, liveness, WebSocket
  // (a constructor; the global one by default); handlers: onMessage(msg), onState(client).
  constructor(opts) {
    Object.assign(this, { rate: RATE_HZ, token: null, onMessage: () => {}, onState: () => {},
      stallAfter: STALL_AFTER_S, reconnectAfter: RECONNECT_AFTER_S, liveness: "on",
      WebSocket: globalThis.WebSocket }, opts);
    this.WebSocket = this.WebSocket || globalThis.WebSocket;
    if (typeof this.WebSocket !== "function") {
      throw new Error("no WebSocket here: pass one (in Node 20: the ws package's WebSocket)");
    }
    this.urls = [].concat(this.url);      // one URL or several (hubs of a cluster)
    if (this.urls.length === 0) throw new Error("no hub URL");
    this.urlIndex = 0;
    if (!LIVENESS.includes(this.liveness)) throw new Error(`liveness: one of ${LIVENESS}`);
    if (!(this.stallAfter > 0 && this.reconnectAfter >= this.stallAfter)) {
      throw new Error("stallAfter must be > 0 and reconnectAfter >= stallAfter");
    }
    this.state = "connecting";    // connecting | connected | stalled | waiting | refused | closed
    this.reason = "";             // the last refusal or close, in words
    this.welcome = null;
    this.ws = null;
    this.delay = BACKOFF_FIRST_S;
    this.retryAt = 0;
    this.latest = null;           // quantised point (array of bytes) to send
    this.sentQ = null;
    this.lastSend = -Infinity;
    this.pointsSent = 0;
    this.framesPerS = null;       // the hub's RATE for this viewer, while it paces our link
    this.connects = 0;
    this.restarts = 0;            // 1012 closes: the hub drains, reconnect now
    this.stalls = 0;              // times the link went silent past stallAfter
    this.drops = 0;               // ... and past reconnectAfter (dropped and made again)
    this.lastHeard = 0;           // performance.now() of the hub's last message
    this.keepsAlive = this.liveness === "on";   // watch for silence (see LIVENESS)
    this.pending = null;          // a permanent refusal heard after WELCOME, final at the close
    this.lastCounts = null;       // the last FRAME watchers or STATUS counts (heartbeat check)
    this.beats = 0;               // keepalive-like messages in a row
    this.timer = null;
    this.watchdog = null;
  }

  start() {
    this.connect();
    if (this.roles & proto.ROLE_SEND) {
      this.timer = setInterval(() => this.pump(), 1000 / this.rate);
    }
    if (this.liveness !== "off") {
      this.watchdog = setInterval(() => this.watch(), WATCHDOG_S * 1000);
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
    this.pending = null;
    this.setState("connecting");
    let ws;
    try {
      ws = new this.WebSocket(this.urls[this.urlIndex % this.urls.length]);
    } catch (e) {
      this.retry(proto.closeWords(1006));
      return;
    }
    ws.binaryType = "arraybuffer";
    this.ws = ws;
    ws.onopen = () => {
      // A viewer asks to be told when the hub paces its link (RATE): "slow link" in words.
      const options = this.roles & proto.ROLE_VIEW ? new Map([["rate", true]]) : null;
      ws.send(proto.hello({ room: this.room, name: this.name, roles: this.roles,
        modelId: this.modelId || null, token: this.token, options }));
    };
    ws.onmessage = (ev) => this.receive(ev.data);
    ws.onerror = () => {};      // the close event that follows says what happened
    ws.onclose = (ev) => {
      if (this.ws !== ws) return;
      if (!this.welcome) this.urlIndex += 1;    // never joined there: try the next hub
      this.ws = null;
      this.welcome = null;
      if (this.state === "refused" || this.state === "closed") return;
      if (this.pending !== null) {
        this.setState("refused", this.pending);
        this.stop();
      } else if (ev.code === SERVICE_RESTART) {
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
    this.lastHeard = performance.now();
    if (this.state === "stalled") this.setState("connected", "");
    let msg;
    try {
      msg = proto.parseHub(new Uint8Array(data), this.welcome ? this.welcome.dims : null);
    } catch (e) {
      this.reason = `a message from the hub was not understood (${e.message})`;
      return;
    }
    if (msg.type === "rate") {
      this.framesPerS = msg.framesPerS;         // what the hub sends us now (a slow link)
    } else if (msg.type === "welcome") {
      this.welcome = msg;
      this.framesPerS = null;
      this.delay = BACKOFF_FIRST_S;
      this.lastCounts = null;
      this.beats = 0;
      this.sentQ = null;                        // a new connection: re-send the latest point
      this.setState("connected", "");
    } else if (msg.type === "error") {
      const words = proto.errorWords(msg.code, msg.text);
      if (!this.welcome && proto.isFinalRefusal(msg.code)) {
        this.setState("refused", words);
        this.stop();
      } else {
        // After WELCOME the hub closes right after a permanent refusal (a token taken over by
        // a newer connection, or expired): final if the close follows before anything else.
        this.pending = proto.isFinalRefusal(msg.code) ? words : null;
        this.refusal = words;
        this.reason = words;
        this.onState(this);
      }
    } else {
      this.pending = null;
      this.heartbeat(msg);
    }
    this.onMessage(msg);
  }

  // "auto" liveness: an empty FRAME or a STATUS that repeats the last counts is a keepalive;
  // KEEPALIVES_TO_ARM of them in a row arm the watchdog. (A hub without keepalives repeats
  // itself at most twice: the counts a joiner got, again at the next tick.)
  heartbeat(msg) {
    let counts;
    let empty = true;
    if (msg.type === "frame") {
      counts = `${msg.watchers}`;
      empty = !msg.full && msg.points.length === 0 && msg.joins.length === 0 &&
        msg.leaves.length === 0 && msg.stale.length === 0;
    } else if (msg.type === "status") {
      counts = `${msg.watchers}:${msg.participants}`;
    } else {
      return;
    }
    this.beats = empty && counts === this.lastCounts ? this.beats + 1 : 0;
    this.lastCounts = counts;
    if (this.beats >= KEEPALIVES_TO_ARM) this.keepsAlive = true;
  }

  // Every WATCHDOG_S: silence past stallAfter is a stall, past reconnectAfter a new connection.
  watch() {
    if (!this.keepsAlive || !this.welcome || !this.ws) return;
    const silent = (performance.now() - this.lastHeard) / 1000;
    if (silent > this.reconnectAfter) {
      const ws = this.ws;
      this.ws = null;                     // its close event, whenever it comes, is ignored
      this.urlIndex += 1;
      this.welcome = null;
      this.drops += 1;
      if (typeof ws.terminate === "function") ws.terminate();   // Node's ws: no handshake
      else ws.close(1000);
      this.retry(`the link stalled: nothing from the hub for ${this.reconnectAfter} s; ` +
        "reconnecting");
    } else if (silent > this.stallAfter && this.state === "connected") {
      this.stalls += 1;
      this.setState("stalled", `nothing from the hub for ${this.stallAfter} s`);
    }
  }

  stop() {
    clearInterval(this.timer);
    clearInterval(this.watchdog);
    this.timer = this.watchdog = null;
  }

  // The latest point, per axis in [-1, 1]; sent by the point loop.
  setPoint(coords) {
    this.latest = coords.map(proto.quantise);
  }

  pump() {
    if (!this.ws || !this.welcome || this.latest === null) return;
    const q = [...this.latest, 127, 127].slice(0, this.welcome.dims);
    const same = this.sentQ !== null && q.every((v, i) => v === this.sentQ[i]);
    if (same && performance.now() - this.lastSend < REFRESH_S * 1000) return;
    this.sendQ(q);
  }

  sendQ(q) {
    this.ws.send(proto.pointQ(q));
    this.sentQ = q;
    this.lastSend = performance.now();
    this.pointsSent += 1;
  }

  // Leave: the latest point is sent first if it has not been (the final point always arrives).
  close() {
    if (this.state === "closed") return;
    this.flush();
    this.stop();
    this.setState("closed", "");
    if (this.ws) this.ws.close(1000);
  }

  // Send the latest point now if the hub has not had it.
  flush() {
    if (!this.ws || !this.welcome || this.latest === null) return;
    const q = [...this.latest, 127, 127].slice(0, this.welcome.dims);
    if (this.sentQ === null || q.some((v, i) => v !== this.sentQ[i])) this.sendQ(q);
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
