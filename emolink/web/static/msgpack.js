// A small msgpack codec for exactly the types the emolink protocol uses (protocol.md):
// nil, booleans, integers (smallest encoding), float64 (float32 decoded too), str (UTF-8),
// bin (Uint8Array), arrays, and the small maps with string keys of HELLO's and WELCOME's options
// (a JS Map both ways). Other maps and extension types are refused. decode() throws
// MsgpackError on anything malformed, truncated, or followed by trailing bytes.

export class MsgpackError extends Error {}

// Marks a number to be encoded as float64 even when it is whole (WELCOME's tick_hz is 20.0).
export class Float64 {
  constructor(value) { this.value = value; }
}

const utf8 = new TextEncoder();
const utf8strict = new TextDecoder("utf-8", { fatal: true });

export function encode(value) {
  const out = [];
  const push = (...bytes) => { for (const b of bytes) out.push(b & 0xff); };
  const u16 = (n) => push(n >> 8, n);
  const u32 = (n) => push(n >>> 24, n >>> 16, n >>> 8, n);
  const f64 = (x) => {
    const v = new DataView(new ArrayBuffer(8));
    v.setFloat64(0, x);
    push(0xcb, ...new Uint8Array(v.buffer));
  };
  const length = (n, fix, fixMax, c8, c16, c32) => {
    if (fix !== null && n <= fixMax) push(fix | n);
    else if (c8 !== null && n < 0x100) push(c8, n);
    else if (n < 0x10000) { push(c16); u16(n); }
    else { push(c32); u32(n); }
  };
  const walk = (v) => {
    if (v === null || v === undefined) push(0xc0);
    else if (v === false) push(0xc2);
    else if (v === true) push(0xc3);
    else if (v instanceof Float64) f64(v.value);
    else if (typeof v === "number") {
      if (!Number.isInteger(v)) f64(v);
      else if (v >= 0 && v < 0x80) push(v);
      else if (v >= -32 && v < 0) push(0xe0 | (v + 32));
      else if (v >= 0 && v < 0x100) push(0xcc, v);
      else if (v >= 0 && v < 0x10000) { push(0xcd); u16(v); }
      else if (v >= 0 && v < 0x100000000) { push(0xce); u32(v); }
      else if (v >= -0x80 && v < 0) push(0xd0, v);
      else if (v >= -0x8000 && v < 0) { push(0xd1); u16(v); }
      else if (v >= -0x80000000 && v < 0) { push(0xd2); u32(v); }
      else throw new MsgpackError("integer out of the 32-bit range");
    } else if (typeof v === "string") {
      const b = utf8.encode(v);
      length(b.length, 0xa0, 31, 0xd9, 0xda, 0xdb);
      push(...b);
    } else if (v instanceof Uint8Array) {
      length(v.length, null, 0, 0xc4, 0xc5, 0xc6);
      for (const b of v) out.push(b);
    } else if (Array.isArray(v)) {
      length(v.length, 0x90, 15, null, 0xdc, 0xdd);
      v.forEach(walk);
    } else if (v instanceof Map && v.size <= 15) {
      push(0x80 | v.size);
      for (const [k, x] of v) {
        if (typeof k !== "string") throw new MsgpackError("map keys must be strings");
        walk(k);
        walk(x);
      }
    } else throw new MsgpackError(`cannot encode ${typeof v}`);
  };
  walk(value);
  return Uint8Array.from(out);
}

export function decode(bytes) {
  const buf = bytes instanceof Uint8Array ? bytes : new Uint8Array(bytes);
  const view = new DataView(buf.buffer, buf.byteOffset, buf.byteLength);
  let at = 0;
  const need = (n) => {
    if (at + n > buf.length) throw new MsgpackError("truncated message");
    const start = at;
    at += n;
    return start;
  };
  const u8 = () => buf[need(1)];
  const u16 = () => view.getUint16(need(2));
  const u32 = () => view.getUint32(need(4));
  const bytesOf = (n) => buf.slice(need(n), at);
  const str = (n) => {
    try { return utf8strict.decode(buf.subarray(need(n), at)); } catch (e) {
      if (e instanceof MsgpackError) throw e;
      throw new MsgpackError("invalid UTF-8 in a string");
    }
  };
  const array = (n) => {
    if (n > buf.length - at) throw new MsgpackError("truncated message");
    const a = new Array(n);
    for (let i = 0; i < n; i++) a[i] = value();
    return a;
  };
  const map = (n) => {            // a fixmap with string keys (the protocol's options)
    const m = new Map();
    for (let i = 0; i < n; i++) {
      const k = value();
      if (typeof k !== "string") throw new MsgpackError("map keys must be strings");
      m.set(k, value());
    }
    return m;
  };
  const big = (b) => {
    if (b > BigInt(Number.MAX_SAFE_INTEGER) || b < -BigInt(Number.MAX_SAFE_INTEGER)) {
      throw new MsgpackError("64-bit integer beyond 2^53");
    }
    return Number(b);
  };
  const value = () => {
    const t = u8();
    if (t < 0x80) return t;
    if (t >= 0xe0) return t - 0x100;
    if ((t & 0xe0) === 0xa0) return str(t & 0x1f);
    if ((t & 0xf0) === 0x90) return array(t & 0x0f);
    if ((t & 0xf0) === 0x80) return map(t & 0x0f);
    switch (t) {
      case 0xc0: return null;
      case 0xc2: return false;
      case 0xc3: return true;
      case 0xc4: return bytesOf(u8());
      case 0xc5: return bytesOf(u16());
      case 0xc6: return bytesOf(u32());
      case 0xca: return view.getFloat32(need(4));
      case 0xcb: return view.getFloat64(need(8));
      case 0xcc: return u8();
      case 0xcd: return u16();
      case 0xce: return u32();
      case 0xcf: return big(view.getBigUint64(need(8)));
      case 0xd0: return view.getInt8(need(1));
      case 0xd1: return view.getInt16(need(2));
      case 0xd2: return view.getInt32(need(4));
      case 0xd3: return big(view.getBigInt64(need(8)));
      case 0xd9: return str(u8());
      case 0xda: return str(u16());
      case 0xdb: return str(u32());
      case 0xdc: return array(u16());
      case 0xdd: return array(u32());
      default: throw new MsgpackError(`unsupported msgpack type 0x${t.toString(16)}`);
    }
  };
  const v = value();
  if (at !== buf.length) throw new MsgpackError("trailing bytes after the value");
  return v;
}
