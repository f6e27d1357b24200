// The emolink wire protocol, version 1 (protocol.md), for the browser: message builders,
// one parser for hub messages, quantisation, and the hub's refusals in words.
import { decode, encode, MsgpackError } from "./msgpack.js";

export const VERSION = 1;
export const ROLE_SEND = 1;
export const ROLE_VIEW = 2;
export const FLAG_FULL = 1;
export const Q_MAX = 254;
export const MSG = {
  HELLO: 1, KICK: 2, SUBSCRIBE: 3, MEMBERS_ASK: 4, NOTICE: 5, WELCOME: 16, FRAME: 17,
  MODEL: 18, STATUS: 19, ERROR: 20, RATE: 21, SUMMARY: 22, MEMBERS: 23, HUB_NOTICE: 24,
  ENTERED: 25,
};
export const MAX_NOTICE_BYTES = 200;  // NOTICE: a host's one line, a recorder's name
// What the hub sends: to the room, to one connection ("expiring"), to the hosts (a name).
export const NOTICE_KINDS = Object.freeze(["notice", "end", "recorded", "unrecorded", "expiring",
  "removed", "readmitted"]);
export const REMOVED = "removed by the host";   // a KICK's close reason; a barred HELLO's AUTH
export const CLASS_ENDED = "the class has ended";   // NOTICE "end", and the close's reason
export const MAX_WINDOW = 1000;       // SUBSCRIBE: seats in a window
export const MAX_SUBSCRIBE_IDS = 300; // SUBSCRIBE: ids in its list
export const MAX_MEMBERS_PAGE = 200;  // MEMBERS: members in a page
export const SUMMARY_GRID = 8;        // SUMMARY: density cells per axis
export const ERROR = {
  MALFORMED: 1, UNKNOWN_TYPE: 2, BAD_FIELD: 3, BAD_STATE: 4, VERSION: 5, TOO_LARGE: 6,
  RATE: 7, AUTH: 8, FULL: 9, NOT_SENDER: 10, INTERNAL: 11,
};

export class ProtocolError extends Error {}

// What each ERROR code means to the person looking at the page.
const ERROR_WORDS = {
  1: "the hub could not read a message from this page",
  2: "the hub does not accept that kind of message",
  3: "the hub refused a field (a room or name over 64 bytes, or with control characters?)",
  4: "the hub did not expect that message now",
  5: "this page speaks a protocol version the hub does not support",
  6: "a message was too large for the hub",
  7: "too many messages: slow down",
  8: "not allowed: this hub is private and the link's token is missing, expired, " +
     "or for another room or role",
  9: "the hub or the room is full; trying again later",
  10: "this connection may not send points",
  11: "the hub failed; its log says why",
};
const CLOSE_WORDS = {
  1000: "the connection was closed",
  1001: "the hub is shutting down",
  1002: "the hub refused the join",
  1006: "cannot reach the hub (offline, or refused at the handshake)",
  1008: "the hub closed the connection (refused, or removed by the host)",
  1009: "a message was too large for the hub",
  1011: "the hub failed",
  1012: "the hub is restarting; reconnecting",
  1013: "the hub or the room is full",
};

export const REPLACED_TEXT = "replaced by a newer connection with this token";
// ERROR AUTH texts a class link gets, written for the person at the page: shown as they are
// (not as a token problem).
const CLASS_LINK_TEXTS = [/^that name is taken/, /^this class link is full/];

export function errorWords(code, text) {
  if (code === ERROR.AUTH && text === REPLACED_TEXT) {
    return "this link was opened somewhere else (another tab or device), so this page stopped";
  }
  if (code === ERROR.AUTH && CLASS_LINK_TEXTS.some((re) => re.test(text))) return text;
  const words = ERROR_WORDS[code] || `error ${code}`;
  return text ? `${words} (${text})` : words;
}

export function closeWords(code) {
  return CLOSE_WORDS[code] || `the connection closed (code ${code})`;
}

// Refusals that retrying cannot fix: the page stops reconnecting and says why.
export function isFinalRefusal(code) {
  return code === ERROR.AUTH || code === ERROR.VERSION || code === ERROR.BAD_FIELD;
}

// Round half to even, as numpy's rint and Python's round do.
export function roundHalfEven(x) {
  const f = Math.floor(x);
  const d = x - f;
  if (d > 0.5) return f + 1;
  if (d < 0.5) return f;
  return f % 2 === 0 ? f : f + 1;
}

// A coordinate in [-1, 1] (clamped) -> its wire byte 0..254.
export function quantise(v) {
  if (!Number.isFinite(v)) throw new ProtocolError("coordinates must be finite");
  return roundHalfEven((Math.min(1, Math.max(-1, v)) + 1) * 127);
}

export function dequantise(q) {
  return q / 127 - 1;
}

// HELLO; `options` (a Map, protocol.md) makes it the 8-element form, e.g. {rate: true}.
export function hello({ room, name, roles, modelId = null, token = null, options = null }) {
  const fields = [MSG.HELLO, VERSION, room, name, roles, modelId, token];
  return encode(options ? [...fields, options] : fields);
}

// POINT: a bare bin of the quantised coordinates, x first.
export function point(coords) {
  return encode(Uint8Array.from(coords, quantise));
}

export function pointQ(q) {
  return encode(Uint8Array.from(q));
}

export function kick(participantId) {
  return encode([MSG.KICK, participantId]);
}

// A host's NOTICE: kind "notice" (a one-line text for the whole class), "end" (the class), or
// "readmit" (text: the name of a participant a KICK removed, let back in).
export function notice(kind, text = "") {
  const n = new TextEncoder().encode(text).length;
  check(((kind === "notice" || kind === "readmit") && n >= 1 &&
    n <= (kind === "readmit" ? 64 : MAX_NOTICE_BYTES) &&
    !/[\u0000-\u001f\u007f-\u009f]/.test(text)) || (kind === "end" && n === 0), "NOTICE");
  return encode([MSG.NOTICE, kind, text]);
}

// What a viewer shows (protocol.md, Subscriptions): a window of the seat order and ids.
export function subscribe({ offset = 0, count = 0, ids = [] } = {}) {
  check(isInt(offset, 0, 0xffff) && isInt(count, 0, MAX_WINDOW), "SUBSCRIBE window");
  check(Array.isArray(ids) && ids.length <= MAX_SUBSCRIBE_IDS &&
    ids.every((i) => isInt(i, 1, 0xffff)), "SUBSCRIBE ids");
  return encode([MSG.SUBSCRIBE, offset, count, ids]);
}

// A page of region `region`'s members (the answer: a "members" message).
export function membersAsk(region, offset = 0, count = MAX_MEMBERS_PAGE) {
  check(isInt(region, 0, 15) && isInt(offset, 0, 0xffff) && isInt(count, 1, MAX_MEMBERS_PAGE),
    "MEMBERS request");
  return encode([MSG.MEMBERS_ASK, region, offset, count]);
}

const isInt = (v, lo, hi) => Number.isInteger(v) && v >= lo && v <= hi;
const isNum = (v) => typeof v === "number" && Number.isFinite(v);

function check(ok, what) {
  if (!ok) throw new ProtocolError(`bad ${what}`);
}

function ids(list, what) {
  check(Array.isArray(list) && list.every((i) => isInt(i, 1, 0xffff)), what);
  return list;
}

// Bytes from the hub -> a message object; ProtocolError for anything protocol.md does not allow.
// `dims` (from WELCOME) checks FRAME records.
// Whether a FRAME changes anything: the hub's 1 s heartbeat is an empty one.
export function frameChanges(f) {
  return f.full || f.points.length > 0 || f.joins.length > 0 || f.leaves.length > 0 ||
    f.stale.length > 0;
}

export function parseHub(data, dims = null) {
  let v;
  try {
    v = decode(data);
  } catch (e) {
    if (e instanceof MsgpackError) throw new ProtocolError(`malformed: ${e.message}`);
    throw e;
  }
  check(Array.isArray(v) && v.length > 0 && Number.isInteger(v[0]), "message");
  const [type] = v;
  const len = (n, what) => check(v.length === n, `${what} length`);
  switch (type) {
    case MSG.WELCOME: {
      if (v.length !== 9) len(8, "WELCOME");    // a 9th element: options
      const [, version, epoch, participantId, modelId, d, tickHz, staleAfter, options] = v;
      check(version === VERSION, "WELCOME version");
      check(isInt(epoch, 0, 0xffffffff) && isInt(participantId, 0, 0xffff), "WELCOME ids");
      check(typeof modelId === "string" && (d === 2 || d === 3), "WELCOME model");
      check(isNum(tickHz) && isNum(staleAfter), "WELCOME timing");
      // Options (keys we do not know are ignored): a new resume secret, its grace, whether
      // the HELLO's secret gave this seat back.
      const o = options === undefined ? new Map() : options;
      check(o instanceof Map, "WELCOME options");
      const resume = o.has("resume") ? o.get("resume") : null;
      const grace = o.has("grace") ? o.get("grace") : null;
      check(resume === null || (resume instanceof Uint8Array && resume.length === 16),
        "WELCOME resume");
      check(grace === null || (isNum(grace) && grace >= 0), "WELCOME grace");
      check(!o.has("resumed") || typeof o.get("resumed") === "boolean", "WELCOME resumed");
      return { type: "welcome", epoch, participantId, modelId, dims: d, tickHz, staleAfter,
        resume, grace, resumed: o.get("resumed") === true };
    }
    case MSG.FRAME: {
      len(8, "FRAME");
      const [, tick, flags, points, joins, leaves, stale, watchers] = v;
      check(isInt(tick, 0, Number.MAX_SAFE_INTEGER) && isInt(flags, 0, 255), "FRAME header");
      check(points instanceof Uint8Array, "FRAME points");
      if (dims !== null) {
        const size = 2 + dims;
        check(points.length % size === 0, "FRAME records");
        for (let i = 0; i < points.length; i += size) {
          for (let k = 2; k < size; k++) check(points[i + k] <= Q_MAX, "FRAME coordinate");
        }
      }
      check(Array.isArray(joins) && joins.length % 2 === 0, "FRAME joins");
      const pairs = [];
      for (let i = 0; i < joins.length; i += 2) {
        check(isInt(joins[i], 1, 0xffff) && typeof joins[i + 1] === "string", "FRAME join");
        pairs.push([joins[i], joins[i + 1]]);
      }
      check(isInt(watchers, 0, 2 ** 31 - 1), "FRAME watchers");
      return {
        type: "frame", tick, flags, full: (flags & FLAG_FULL) !== 0, points, joins: pairs,
        leaves: ids(leaves, "FRAME leaves"), stale: ids(stale, "FRAME stale"), watchers,
      };
    }
    case MSG.MODEL: {
      len(3, "MODEL");
      check(typeof v[1] === "string" && v[2] instanceof Uint8Array, "MODEL fields");
      return { type: "model", modelId: v[1], weights: v[2] };
    }
    case MSG.STATUS: {
      len(3, "STATUS");
      check(isInt(v[1], 0, 2 ** 31 - 1) && isInt(v[2], 0, 2 ** 31 - 1), "STATUS counts");
      return { type: "status", watchers: v[1], participants: v[2] };
    }
    case MSG.ERROR: {
      len(3, "ERROR");
      check(isInt(v[1], 0, 65535) && typeof v[2] === "string", "ERROR fields");
      return { type: "error", code: v[1], text: v[2] };
    }
    case MSG.RATE: {
      len(2, "RATE");
      check(isNum(v[1]), "RATE frames_per_s");
      return { type: "rate", framesPerS: v[1] };
    }
    case MSG.SUMMARY: {
      len(9, "SUMMARY");
      const [, tick, participants, quiet, labels, counts, mean, spread, grid] = v;
      check(isInt(tick, 0, Number.MAX_SAFE_INTEGER) && isInt(participants, 0, 2 ** 31 - 1) &&
        isInt(quiet, 0, participants), "SUMMARY counts");
      check(Array.isArray(labels) && labels.length >= 1 && labels.length <= 16 &&
        labels.every((l) => typeof l === "string"), "SUMMARY labels");
      check(Array.isArray(counts) && counts.length === labels.length &&
        counts.every((c) => isInt(c, 0, participants)), "SUMMARY region counts");
      check(mean instanceof Uint8Array && (mean.length === 2 || mean.length === 3) &&
        spread instanceof Uint8Array && spread.length === mean.length &&
        [...mean, ...spread].every((q) => q <= Q_MAX), "SUMMARY mean");
      check(grid instanceof Uint8Array && grid.length === SUMMARY_GRID * SUMMARY_GRID,
        "SUMMARY grid");
      return { type: "summary", tick, participants, quiet, active: participants - quiet, labels,
        counts, mean: [...mean].map(dequantise), spread: [...spread].map((q) => q / 254), grid };
    }
    case MSG.MEMBERS: {
      len(5, "MEMBERS");
      const [, region, offset, total, flat] = v;
      check(isInt(region, 0, 15) && isInt(offset, 0, 0xffff) && isInt(total, 0, 0xffff),
        "MEMBERS header");
      check(Array.isArray(flat) && flat.length % 2 === 0, "MEMBERS members");
      const members = [];
      for (let i = 0; i < flat.length; i += 2) {
        check(isInt(flat[i], 1, 0xffff) && typeof flat[i + 1] === "string", "MEMBERS member");
        members.push([flat[i], flat[i + 1]]);
      }
      return { type: "members", region, offset, total, members };
    }
    case MSG.ENTERED: {
      // [[id, seconds in its region], ...]: the ages of the participants' region entries.
      len(2, "ENTERED");
      const flat = v[1];
      check(Array.isArray(flat) && flat.length % 2 === 0, "ENTERED entries");
      const entries = [];
      for (let i = 0; i < flat.length; i += 2) {
        check(isInt(flat[i], 1, 0xffff) && isInt(flat[i + 1], 0, 0xffffffff), "ENTERED entry");
        entries.push([flat[i], flat[i + 1]]);
      }
      return { type: "entered", entries };
    }
    case MSG.HUB_NOTICE: {
      len(3, "NOTICE");
      check(NOTICE_KINDS.includes(v[1]) && typeof v[2] === "string" &&
        new TextEncoder().encode(v[2]).length <= MAX_NOTICE_BYTES, "NOTICE fields");
      return { type: "notice", kind: v[1], text: v[2] };
    }
    default:
      throw new ProtocolError(`unknown message type ${type}`);
  }
}

// FRAME points -> [[id, Uint8Array(dims)], ...]
export function records(points, dims) {
  const out = [];
  const size = 2 + dims;
  for (let i = 0; i + size <= points.length; i += size) {
    out.push([(points[i] << 8) | points[i + 1], points.slice(i + 2, i + size)]);
  }
  return out;
}
