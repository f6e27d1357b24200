// One connection to the hub, kept: HELLO, the hub's messages, and reconnecting, as the shell
// around clientcore.js's ClientCore, whose rules the Python clients share (tests/
// client_cases.json): jittered exponential backoff, at once (within RESTART_JITTER_S) after a
// 1012 "service restart" close or a joined link dropped for silence; a permanent refusal
// (ERROR AUTH, VERSION or BAD_FIELD before WELCOME, ERROR AUTH after it: a token taken over by
// another tab; a close "resumed on a newer connection": our seat taken with our secret) ends
// the retries. Liveness: a joined connection that hears nothing for `stallAfter` seconds is
// "stalled"; after `reconnectAfter` it is dropped (close 4000: the hub holds the seat) and made
// again; a join that hears nothing for `reconnectAfter` is dropped and retried with the backoff.
// A sender asks for a resume secret and presents it on reconnect (see TabSeat for where it is
// kept). For a sender, the point loop: at most `rate` points a second, the latest point always,
// a refresh every 5 s, re-sent on reconnect.
import * as proto from "./protocol.js";
import {
  BACKOFF_FIRST_S, BACKOFF_MAX_S, ClientCore, NORMAL_CLOSE, PROBE_AFTER_S, RECONNECT_AFTER_S,
  RESTART_JITTER_S, SERVICE_RESTART, STALL_AFTER_S, STALLED_CLOSE, STATES, takenOver,
} from "./clientcore.js";

export {
  BACKOFF_FIRST_S, BACKOFF_MAX_S, PROBE_AFTER_S, RECONNECT_AFTER_S, RESTART_JITTER_S,
  SERVICE_RESTART, STALL_AFTER_S, STATES,
};
export const RATE_HZ = 10;
export const REFRESH_S = 5.0;
export const KEEPALIVES_TO_ARM = 3;
// Node's ws probes a silent link with a ping only if the probe comes after this much silence:
// the hub takes pings at 1 a second, and a quiet link hears the hub every second anyway.
export const PING_AFTER_MIN_S = 1.0;

const now = () => performance.now() / 1000;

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
// changes is not taken for a stalled one. A join that hangs is cut whatever the liveness.
export const LIVENESS = ["auto", "on", "off"];

// Where a sender's resume secret is kept (the `resume` option): "tab" (the default in a
// browser), "memory" (the default in Node, and where the page has no sessionStorage), "off"
// (no secret asked: every reconnection is a new participant).
export const RESUME = ["tab", "memory", "off"];

const hex = (b) => Array.from(b, (v) => v.toString(16).padStart(2, "0")).join("");
const unhex = (s) => (/^[0-9a-f]{32}$/.test(s)
  ? Uint8Array.from(s.match(/../g), (h) => parseInt(h, 16)) : null);

function tabStorage() {
  try {
    return globalThis.sessionStorage || null;    // a sandboxed or storage-blocked frame throws
  } catch (e) {
    return null;
  }
}

// A resume secret is as sensitive as a token (protocol.md, Resume (client side)): never in a
// URL, a log, or storage that outlives the tab. It lives in the client's memory. While the page
// is hidden or going away (a reload, a phone discarding a background tab) it is also in this
// tab's sessionStorage, keyed by hub, room and name, so the page that comes back takes the
// seat back within the grace; it is taken out again as soon as the page is shown, or read by
// the page that comes back. So a tab duplicated from a page on screen (the browser copies
// sessionStorage into the duplicate) starts without it: it is a new participant, or on a class
// link "that name is taken", never a second holder of the seat. (A hidden tab duplicated from
// the tab strip does carry it: the duplicate takes the seat over, and the old tab, closed
// "resumed on a newer connection", stops and says so: one tab holds a seat, never two.)
export class TabSeat {
  constructor(key, storage = tabStorage()) {
    this.key = key;
    this.storage = storage;
  }

  // The secret the page before this one left (once: it is removed); `q` is the point it was
  // showing (quantised), so the page that comes back shows it again, not neutral.
  take() {
    this.q = null;
    try {
      const v = this.storage ? this.storage.getItem(this.key) : null;
      if (v !== null) this.storage.removeItem(this.key);
      if (v === null) return null;
      const [secret, point] = v.split(" ");
      const q = point ? point.split(",").map(Number) : [];
      if (q.length >= 2 && q.length <= 3 && q.every((b) => Number.isInteger(b) && b >= 0 &&
          b <= 254)) this.q = q;
      return unhex(secret);
    } catch (e) {
      return null;
    }
  }

  put(secret, q = null) {
    try {
      if (!this.storage) return;
      if (secret) this.storage.setItem(this.key, hex(secret) + (q ? ` ${q.join(",")}` : ""));
      else this.storage.removeItem(this.key);
    } catch (e) {
      // storage full or blocked: the secret stays in memory only
    }
  }
}

export class HubClient {
  // opts: url, room, name, roles, token, rate, stallAfter, reconnectAfter, liveness, resume,
  // WebSocket (a constructor; the global one by default); handlers: onMessage(msg),
  // onState(client).
  constructor(opts) {
    Object.assign(this, { rate: RATE_HZ, token: null, onMessage: () => {}, onState: () => {},
      stallAfter: STALL_AFTER_S, reconnectAfter: RECONNECT_AFTER_S, liveness: "on",
      resume: null, WebSocket: globalThis.WebSocket }, opts);
    this.WebSocket = this.WebSocket || globalThis.WebSocket;
    if (typeof this.WebSocket !== "function") {
      throw new Error("no WebSocket here: pass one (in Node 20: the ws package's WebSocket)");
    }
    this.urls = [].concat(this.url);      // one URL or several (hubs of a cluster)
    if (this.urls.length === 0) throw new Error("no hub URL");
    this.urlIndex = 0;
    if (!LIVENESS.includes(this.liveness)) throw new Error(`liveness: one of ${LIVENESS}`);
    const sender = (this.roles & proto.ROLE_SEND) !== 0;
    if (this.resume === null) this.resume = !sender ? "off" : tabStorage() ? "tab" : "memory";
    if (!RESUME.includes(this.resume)) throw new Error(`resume: one of ${RESUME}`);
    if (!(this.stallAfter > 0 && this.reconnectAfter > this.stallAfter)) {
      throw new Error("stallAfter must be > 0 and reconnectAfter > stallAfter");
    }
    this.core = new ClientCore({ resume: sender && this.resume !== "off", timing: {
      probeAfter: Math.min(PROBE_AFTER_S, this.stallAfter / 2), stallAfter: this.stallAfter,
      reconnectAfter: this.reconnectAfter } });
    this.seat = this.core.resume && this.resume === "tab"
      ? new TabSeat(`emolink.seat ${JSON.stringify([this.urls, this.room, this.name])}`) : null;
    if (this.seat) this.core.secret = this.seat.take();    // a reload inside the grace
    // The point the page before this one showed (with its secret): the page shows it again.
    this.restoredPoint = this.seat && this.core.secret && this.seat.q
      ? this.seat.q.map(proto.dequantise) : null;
    this.state = this.core.state;   // one of STATES (the Python client's, lowercased)
    this.reason = "";             // the last refusal or close, in words
    this.welcome = null;          // this connection's WELCOME (without its secret)
    this.keptSeat = false;        // the last WELCOME gave our old participant id back
    this.ws = null;
    this.conn = null;             // what this connection heard that may end it
    this.latest = null;           // quantised point (array of bytes) to send
    this.sentQ = null;
    this.lastSend = -Infinity;
    this.pointsSent = 0;
    this.framesPerS = null;       // the hub's RATE for this viewer, while it paces our link
    this.connects = 0;
    this.keepsAlive = this.liveness === "on";   // watch for silence (see LIVENESS)
    this.lastCounts = null;       // the last FRAME watchers or STATUS counts (heartbeat check)
    this.beats = 0;               // keepalive-like messages in a row
    this.timer = null;            // the point loop
    this.watchTimer = null;       // the core's next deadline
    this.retryTimer = null;
    this.page = null;             // the page's lifecycle listeners (a tab-kept seat)
    this.synced = null;           // the core's [state, reason] last passed on
  }

  // The core's counters (the Python clients' names).
  get reconnects() { return this.core.reconnects; }
  get restarts() { return this.core.restarts; }
  get stalls() { return this.core.stalls; }
  get stallCuts() { return this.core.stallCuts; }
  get resumes() { return this.core.resumes; }
  get grace() { return this.core.grace; }

  start() {
    this.watchPage();
    this.connect();
    if (this.roles & proto.ROLE_SEND) {
      this.timer = setInterval(() => this.pump(), 1000 / this.rate);
    }
    return this;
  }

  // The core's state and reason, passed on when either changed (a page may say more in
  // `reason` meanwhile: it stands until the core's next change).
  sync() {
    const { state, reason } = this.core;
    if (this.synced && this.synced[0] === state && this.synced[1] === reason) return;
    this.synced = [state, reason];
    this.state = state;
    this.reason = reason;
    this.onState(this);
  }

  connect() {
    this.connects += 1;
    this.conn = { errorCode: null, words: null };
    this.core.connecting(now());
    this.sync();
    let ws;
    try {
      ws = new this.WebSocket(this.urls[this.urlIndex % this.urls.length]);
    } catch (e) {
      // A URL the browser will never open (malformed, or ws: from an https page): final.
      this.finish({ reason: `bad hub URL (${e.message})`, badUrl: true });
      return;
    }
    ws.binaryType = "arraybuffer";
    this.ws = ws;
    ws.onopen = () => {
      if (this.ws !== ws) return;
      this.core.connecting(now());          // the handshake is done: silence counts from here
      this.rearm();
      ws.send(proto.hello({ room: this.room, name: this.name, roles: this.roles,
        modelId: this.modelId || null, token: this.token, options: this.helloOptions() }));
    };
    ws.onmessage = (ev) => { if (this.ws === ws) this.receive(ws, ev.data); };
    ws.onerror = (ev) => {
      // The close event that follows says what happened; Node's ws also names the HTTP status
      // of a refused handshake (a browser never shows it).
      const m = /Unexpected server response: (\d+)/.exec((ev && ev.message) || "");
      if (m && this.ws === ws) this.conn.httpStatus = Number(m[1]);
    };
    ws.onclose = (ev) => {
      if (this.ws !== ws) return;
      this.ws = null;
      const http = this.conn.httpStatus;
      this.finish({ reason: this.conn.words ||
          (http ? `the hub answered HTTP ${http}` : proto.closeWords(ev.code)),
        errorCode: this.conn.errorCode, httpStatus: http, closeCode: ev.code,
        closeReason: ev.reason });
    };
    if (typeof ws.on === "function") {      // Node's ws: a pong to our probe is a sign of life
      ws.on("pong", () => { if (this.ws === ws) this.core.heard(now()); });
    }
    this.rearm();
  }

  // HELLO's options: the core's (a resume secret asked for or presented), and a viewer asks
  // to be told when the hub paces its link (RATE: "slow link" in words) and when each
  // participant entered its region (ENTERED: an alert's "since" that survives a reload).
  helloOptions() {
    const base = this.core.helloOptions();
    if (base === null) return null;         // a hub that predates options
    const options = new Map();
    if ("resume" in base) options.set("resume", base.resume);
    if (this.roles & proto.ROLE_VIEW) { options.set("rate", true); options.set("entered", true); }
    return options.size ? options : null;
  }

  // The connection is over (`ending`: clientcore.js's): wait the core's delay and connect
  // again, or stop for good.
  finish(ending) {
    if (takenOver(ending)) {
      ending.reason = proto.errorWords(proto.ERROR.AUTH, proto.REPLACED_TEXT);
    }
    this.welcome = null;
    this.urlIndex += 1;                     // the next hub of a cluster, as the Python clients
    clearTimeout(this.watchTimer);
    this.watchTimer = null;
    const delay = this.core.ended(now(), ending);
    if (delay === null) {
      this.stop();
      if (this.seat) this.seat.put(null);   // refused: the secret is of no more use
    } else {
      this.retryTimer = setTimeout(() => {
        this.retryTimer = null;
        if (this.core.state === "backoff") this.connect();
      }, delay * 1000);
    }
    this.sync();
  }

  receive(ws, data) {
    if (typeof data === "string") return;       // hubs send binary frames only
    this.core.heard(now());
    this.sync();                                // a stall ends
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
      const resume = msg.resume;
      delete msg.resume;                        // the secret goes to the core, nowhere else
      this.welcome = msg;
      this.framesPerS = null;
      this.lastCounts = null;
      this.beats = 0;
      this.sentQ = null;                        // a new connection: re-send the latest point
      this.keptSeat = this.core.welcomed(now(), { participantId: msg.participantId,
        epoch: msg.epoch, resume, grace: msg.grace, resumed: msg.resumed });
      if (this.seat && typeof document !== "undefined" && document.visibilityState === "hidden") {
        this.seat.put(this.core.secret, this.latest);   // a hidden page may not be shown again
      }
      this.rearm();
      this.sync();
    } else if (msg.type === "error") {
      const words = proto.errorWords(msg.code, msg.text);
      if (!this.welcome) {
        // A refused HELLO: the hub closes next, and the close ends the connection with it.
        this.conn.errorCode = msg.code;
        this.conn.words = words;
      } else if (msg.code === proto.ERROR.AUTH) {
        // After WELCOME, AUTH ends the connection for good: our token was used by a newer
        // connection (another tab), or expired.
        this.ws = null;
        ws.close(NORMAL_CLOSE);
        this.finish({ reason: words, errorCode: msg.code });
      } else {
        this.reason = words;                    // said, and the connection goes on
        this.onState(this);
      }
    } else {
      this.heartbeat(msg);
    }
    this.onMessage(msg);
  }

  // "auto" liveness: an empty FRAME or a STATUS that repeats the last counts is a keepalive;
  // KEEPALIVES_TO_ARM of them in a row arm the watch. (A hub without keepalives repeats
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

  // Wake at the core's next deadline (as the Python shell sleeps until next_poll).
  rearm() {
    clearTimeout(this.watchTimer);
    this.watchTimer = null;
    if (!this.ws) return;
    const wait = Math.max(0, this.core.nextPoll() - now());
    this.watchTimer = setTimeout(() => this.watch(), wait * 1000 + 1);
  }

  // What the silence calls for: a ping (Node's ws can, unless stallAfter is under 2 s; a
  // browser cannot, and relies on the hub's heartbeat), a stall said, or the socket dropped. A joined link is watched only
  // with liveness (see LIVENESS); a hung join always.
  watch() {
    this.watchTimer = null;
    const ws = this.ws;
    if (!ws) return;
    if (this.core.state === "connecting" || this.keepsAlive) {
      const action = this.core.poll(now());
      if (action === "probe" && typeof ws.ping === "function" &&
          this.core.timing.probeAfter >= PING_AFTER_MIN_S) {
        try { ws.ping(); } catch (e) { /* not open yet: the next deadline decides */ }
      } else if (action === "stall") {
        this.sync();
      } else if (action === "reconnect") {
        this.drop(ws);
        return;
      }
    }
    this.rearm();
  }

  // Drop a silent socket: closed with 4000, which is no leave (the hub holds our seat), or in
  // Node torn down at once; its close event, whenever it comes, is ignored.
  drop(ws) {
    const joined = this.welcome !== null;
    this.ws = null;
    if (typeof ws.terminate === "function") ws.terminate();
    else ws.close(STALLED_CLOSE, "link stalled");
    this.finish({ stalled: true, reason: joined
      ? `the link stalled: nothing from the hub for ${this.reconnectAfter} s; reconnecting`
      : `no answer from the hub in ${this.reconnectAfter} s` });
  }

  // A tab-kept seat follows the page (see TabSeat): the secret is stored while the page is
  // hidden, taken out while it is shown; when the page goes away the socket is closed with
  // 4000 before the browser closes it with 1001 (a leave), so the seat is held for the grace.
  watchPage() {
    if (!this.seat || this.page || typeof document === "undefined" ||
        typeof globalThis.addEventListener !== "function") return;
    this.page = {
      visibilitychange: () => {
        if (document.visibilityState === "hidden") this.seat.put(this.core.secret, this.latest);
        else this.seat.take();
      },
      pagehide: () => {
        this.seat.put(this.core.secret, this.latest);
        const ws = this.ws;
        if (!ws) return;
        this.ws = null;
        ws.close(STALLED_CLOSE, "page hidden");
        this.finish({ reason: "the page was hidden", closeCode: STALLED_CLOSE });
      },
      pageshow: (ev) => { if (ev.persisted) this.seat.take(); },
    };
    document.addEventListener("visibilitychange", this.page.visibilitychange);
    globalThis.addEventListener("pagehide", this.page.pagehide);
    globalThis.addEventListener("pageshow", this.page.pageshow);
  }

  stop() {
    clearInterval(this.timer);
    clearTimeout(this.watchTimer);
    clearTimeout(this.retryTimer);
    this.timer = this.watchTimer = this.retryTimer = null;
    if (this.page) {
      document.removeEventListener("visibilitychange", this.page.visibilitychange);
      globalThis.removeEventListener("pagehide", this.page.pagehide);
      globalThis.removeEventListener("pageshow", this.page.pageshow);
      this.page = null;
    }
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

  // Leave: the latest point is sent first if it has not been (the final point always
  // arrives), then a close 1000: the seat goes, and so does its secret.
  close() {
    if (this.core.state === "closed") return;
    this.flush();
    this.stop();
    this.core.close();
    if (this.seat) this.seat.put(null);
    const ws = this.ws;
    this.ws = null;
    this.welcome = null;
    if (ws) ws.close(NORMAL_CLOSE);
    this.sync();
  }

  // A host's messages (protocol.md KICK, NOTICE): sent if joined; whether they went.
  kick(participantId) { return this.sendIfJoined(proto.kick(participantId)); }
  notice(kind, text = "") { return this.sendIfJoined(proto.notice(kind, text)); }

  sendIfJoined(data) {
    if (!this.ws || !this.welcome) return false;
    this.ws.send(data);
    return true;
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
