// The life of a client, without I/O: emolink/clientcore.py's rules, for the browser and Node.
// `ClientCore` owns no socket, no timer and no clock: the shell (client.js's HubClient) tells it
// what happened, with the time it happened (`now`, seconds on a monotonic clock), and does what
// it answers:
//
//   connecting(now)          an attempt starts (or the socket just opened)
//   helloOptions()           this attempt's HELLO options: null (the 7-element HELLO), {} (no
//                            resume), {resume: null} (ask for a secret), {resume: secret}
//   heard(now)               any message from the hub: the link lives
//   joined(now)              WELCOME: the backoff starts over
//   welcomed(now, welcome)   a WELCOME ({participantId, epoch, resume, grace, resumed}): joined,
//                            its secret kept; true when the hub gave our old id back
//   poll(now) -> action      "none", "probe" (ping, if the shell can), "stall", "reconnect"
//   nextPoll()               the time at which poll may answer something new
//   ended(now, ending)       the connection is over: seconds before the next attempt, or null
//                            when the refusal is permanent (state "refused")
//   failed(reason), close()
//
// The rules are written out as cases in tests/client_cases.json, which this core and the Python
// one both run (tests/node/cases.test.mjs, tests/test_clientcore.py); protocol.md, *Silence*
// and *Resume (client side)*, says them in words.

export const BACKOFF_FIRST_S = 0.25;
export const BACKOFF_MAX_S = 10.0;
export const RESTART_JITTER_S = 1.0;     // after a 1012 close or a stall cut: uniform [0, this]
export const PROBE_AFTER_S = 1.5;        // silence before a ping (the hub's heartbeat: 1 s)
export const STALL_AFTER_S = 3.0;        // silence before the link counts as stalled
export const RECONNECT_AFTER_S = 5.0;    // silence before the socket is dropped and made again

// The states, in the order a life goes; the Python client's ClientState has the same values.
export const STATES = Object.freeze(["connecting", "joined", "stalled", "backoff", "refused",
  "failed", "closed"]);
const ENDED = new Set(["refused", "failed", "closed"]);
const LIVE = new Set(["connecting", "joined", "stalled"]);

export const NORMAL_CLOSE = 1000;
export const SERVICE_RESTART = 1012;
export const STALLED_CLOSE = 4000;       // our close of a link we drop: not a leave, the seat holds
export const MALFORMED = 1;
// Refusals the same HELLO would get again: the client stops and says why.
export const PERMANENT_CODES = Object.freeze([3, 5, 8]);     // BAD_FIELD, VERSION, AUTH
export const PERMANENT_HTTP = Object.freeze([400, 401, 403, 404, 405, 414, 431, 505]);
// The hub's reason for closing a connection whose seat a newer one took with its secret.
export const TAKEN_OVER_REASON = "resumed on a newer connection";
// The hub's words when a host ended the class (protocol.md, NOTICE): the client stops, "closed".
export const CLASS_ENDED_REASON = "the class has ended";
// The hub's words when a host removed this participant (protocol.md, KICK): "closed" too.
export const REMOVED_REASON = "removed by the host";
export const POLICY_CLOSE = 1008;

// How a connection ended, as data: {reason, errorCode, httpStatus, closeCode, closeReason,
// badUrl, stalled} (any may be missing).
export function takenOver(e) {
  return e.closeCode === NORMAL_CLOSE && e.closeReason === TAKEN_OVER_REASON;
}

export function classEnded(e) {
  return e.closeCode === NORMAL_CLOSE && e.closeReason === CLASS_ENDED_REASON;
}

export function removed(e) {
  return e.closeCode === POLICY_CLOSE && e.closeReason === REMOVED_REASON;
}

export function isPermanent(e) {
  return Boolean(e.badUrl) || PERMANENT_CODES.includes(e.errorCode) ||
    PERMANENT_HTTP.includes(e.httpStatus) || takenOver(e);
}

// The client's clocks, in seconds; each threshold larger than the one before.
export function timing(t = {}) {
  const out = { probeAfter: PROBE_AFTER_S, stallAfter: STALL_AFTER_S,
    reconnectAfter: RECONNECT_AFTER_S, backoffFirst: BACKOFF_FIRST_S, backoffMax: BACKOFF_MAX_S,
    restartJitter: RESTART_JITTER_S };
  for (const [k, v] of Object.entries(t)) if (v !== undefined) out[k] = v;
  if (!(out.probeAfter > 0 && out.probeAfter < out.stallAfter &&
        out.stallAfter < out.reconnectAfter)) {
    throw new RangeError("need 0 < probeAfter < stallAfter < reconnectAfter");
  }
  if (!(out.backoffFirst > 0 && out.backoffFirst <= out.backoffMax && out.restartJitter >= 0)) {
    throw new RangeError("need 0 < backoffFirst <= backoffMax and restartJitter >= 0");
  }
  return Object.freeze(out);
}

export class ClientCore {
  // timing: timing()'s fields; random: () => [0, 1) (the jitter); resume: a sender's secret.
  constructor({ timing: t = {}, random = Math.random, resume = false } = {}) {
    this.timing = timing(t);
    this.random = random;
    this.resume = resume;
    this.state = "connecting";
    this.reason = "";             // why the client is not (or not well) joined
    this.reconnects = 0;          // attempts after the first
    this.restarts = 0;            // 1012 closes: the hub asked us to reconnect now
    this.stalls = 0;              // times the link went stalled
    this.stallCuts = 0;           // sockets dropped for silence
    this.probes = 0;              // pings asked for silence
    this.resumes = 0;             // WELCOMEs that gave our old participant id back
    this.grace = null;            // seconds the hub holds our seat (its WELCOME's)
    this.optionsRefused = false;  // the hub predates HELLO's options: the 7-element HELLO
    this.lastHeard = 0;
    this.probing = false;
    this.backoff = this.timing.backoffFirst;
    this.optionsSent = false;
    this.seat = null;             // [participantId, epoch] of the last WELCOME
  }

  // The latest resume secret, and the one this attempt's HELLO carries: as sensitive as a
  // token, so private fields (never logged, never in JSON.stringify or an event). `secret`
  // reads and sets the latest for the shell (which keeps it across a reload: client.js).
  #secret = null;
  #presented = null;
  get secret() { return this.#secret; }
  set secret(s) { this.#secret = s instanceof Uint8Array && s.length === 16 ? s : null; }

  uniform(a, b) { return a + (b - a) * this.random(); }

  connecting(now) {
    if (ENDED.has(this.state)) return;
    this.state = "connecting";
    this.lastHeard = now;
    this.probing = false;
  }

  helloOptions() {
    this.#presented = null;
    this.optionsSent = !this.optionsRefused;
    if (this.optionsRefused) return null;
    if (!this.resume) return {};
    this.#presented = this.#secret;
    return { resume: this.#secret };
  }

  heard(now) {
    this.lastHeard = now;
    this.probing = false;
    if (this.state === "stalled") {
      this.state = "joined";
      this.reason = "";
    }
  }

  joined(now) {
    if (ENDED.has(this.state)) return;
    this.state = "joined";
    this.reason = "";
    this.backoff = this.timing.backoffFirst;
    this.heard(now);
  }

  // A WELCOME: {participantId, epoch, resume (16 bytes or null), grace, resumed}. True when
  // the secret we presented gave our old id back: `resumed` (also when this core saw no
  // WELCOME before: a page reloaded with its secret), or from a hub that predates that flag,
  // the id and epoch of our last WELCOME.
  welcomed(now, { participantId, epoch, resume = null, grace = null, resumed = false }) {
    const back = this.#presented !== null && (resumed === true || (this.seat !== null &&
      participantId === this.seat[0] && epoch === this.seat[1]));
    if (back) this.resumes += 1;
    this.seat = [participantId, epoch];
    this.secret = resume;
    this.grace = grace;
    this.#presented = null;
    this.joined(now);
    return back;
  }

  poll(now) {
    if (!LIVE.has(this.state)) return "none";
    const silent = now - this.lastHeard;
    const t = this.timing;
    if (silent >= t.reconnectAfter) return "reconnect";
    if (this.state === "connecting") return "none";
    if (silent >= t.stallAfter && this.state === "joined") {
      this.state = "stalled";
      this.reason = `link stalled: nothing heard for ${silent.toFixed(1)} s`;
      this.stalls += 1;
      return "stall";
    }
    if (silent >= t.probeAfter && !this.probing) {
      this.probing = true;
      this.probes += 1;
      return "probe";
    }
    return "none";
  }

  nextPoll() {
    const t = this.timing;
    let after;
    if (this.state === "joined") after = this.probing ? t.stallAfter : t.probeAfter;
    else if (this.state === "stalled" && !this.probing) after = t.probeAfter;
    else after = t.reconnectAfter;
    return this.lastHeard + after;
  }

  ended(now, ending = {}) {
    if (ENDED.has(this.state)) return null;
    this.reason = ending.reason || "";
    if (ending.errorCode === MALFORMED && this.state === "connecting" && this.optionsSent) {
      this.optionsRefused = true;         // a hub older than HELLO's options
    }
    if (classEnded(ending) || removed(ending)) {
      this.state = "closed";
      this.reason = classEnded(ending) ? CLASS_ENDED_REASON : REMOVED_REASON;
      return null;
    }
    if (isPermanent(ending)) {
      this.state = "refused";
      return null;
    }
    // A joined link that went silent comes back at once, like a 1012; a join that hung (no
    // WELCOME in reconnectAfter) is a failure like any other: the backoff grows.
    const wasJoined = this.state === "joined" || this.state === "stalled";
    this.state = "backoff";
    this.reconnects += 1;
    if (ending.stalled) this.stallCuts += 1;
    if (ending.closeCode === SERVICE_RESTART) {
      this.restarts += 1;
      return this.uniform(0, this.timing.restartJitter);
    }
    if (ending.stalled && wasJoined) return this.uniform(0, this.timing.restartJitter);
    const d = this.backoff;
    this.backoff = Math.min(d * 2, this.timing.backoffMax);
    return this.uniform(d / 2, d);
  }

  failed(reason) {
    if (this.state !== "closed") {
      this.state = "failed";
      this.reason = reason;
    }
  }

  close() {
    if (this.state !== "failed") this.state = "closed";
  }
}
