// The emotion model in the browser: the room's weights file (protocol.md, *Models*) -> a
// batched forward pass, points (N, dims) -> face parameters. Nothing of the network is written
// here: every weight comes from the bytes the hub sends. A version-1 file is the seed's face (six
// parameters); a version-2 file carries its parameter table, and `physical` gives the rows of its
// face: 6 parameters for v1, all 12 of the v2 face (emolink/model/params.py) for v2.
import { sha256hex } from "./sha256.js";

// The v1 face's parameters and physical ranges (README, *The model*): lengths in head radii,
// angles in degrees. The network's outputs are these normalised to [0, 1].
export const FACE_PARAMS = [
  ["eye_width", 0.06, 0.20], ["eye_height", 0.02, 0.24], ["brow_offset", -0.12, 0.16],
  ["brow_angle", -35.0, 35.0], ["mouth_offset", -0.12, 0.12], ["mouth_angle", -40.0, 40.0],
];
// The v2 face's: name, drawable range, rest (the value a table that leaves it out is drawn at).
export const V2_PARAMS = [
  ["eye_width", 0.06, 0.20, 0.12], ["eye_height", 0.04, 0.24, 0.12],
  ["upper_lid", -1.5, 1.5, 0.9], ["lid_angle", -30.0, 30.0, 0.0],
  ["lower_lid", -2.4, 0.8, -1.0], ["brow_inner", -0.18, 0.20, 0.0],
  ["brow_outer", -0.18, 0.20, 0.0], ["mouth_width", 0.08, 0.40, 0.24],
  ["mouth_curve", -0.20, 0.20, 0.0], ["mouth_open", -0.20, 0.30, 0.0],
  ["upper_lip", -0.15, 0.16, 0.0], ["nose_wrinkle", -0.8, 1.2, 0.0],
];
export const HIDDEN = 7;
export const OUTPUTS = 6;            // the v1 face's parameters (a model's own: `outputs`)
const HEADER = 8;
const MAX_BYTES = 4096;
const MAX_TABLE = 32;
const NAME = /^[a-z][a-z0-9_]{0,31}$/;
const f32 = Math.fround;

export class WeightsError extends Error {}

export function modelId(bytes) {
  return sha256hex(bytes).slice(0, 12);
}

const sigmoid = (z) => 1 / (1 + Math.exp(-Math.min(60, Math.max(-60, z))));

// The parameter table of a version-2 file at `view` from byte 8: [{name, lo, hi}], and where the
// weights start. Throws WeightsError as emolink/model/weights.py does.
function readTable(bytes, view, n) {
  const table = [];
  let at = HEADER;
  for (let i = 0; i < n; i++) {
    if (at >= bytes.length) throw new WeightsError(`the parameter table ends in entry ${i}`);
    const size = bytes[at];
    if (size < 1 || size > 32 || at + 1 + size + 8 > bytes.length) {
      throw new WeightsError(`parameter table entry ${i}: a name of 1 to 32 bytes and a range`);
    }
    const raw = bytes.subarray(at + 1, at + 1 + size);
    if (raw.some((b) => b > 0x7f)) {
      throw new WeightsError(`parameter table entry ${i}: the name is not ASCII`);
    }
    const name = String.fromCharCode(...raw);
    table.push({ name, lo: view.getFloat32(at + 1 + size, true),
      hi: view.getFloat32(at + 5 + size, true) });
    at += 1 + size + 8;
  }
  return { table, at };
}

// The face a table draws (1 or 2), or a WeightsError saying why it cannot be drawn.
function checkTable(table) {
  const names = table.map((t) => t.name);
  if (new Set(names).size !== names.length) {
    throw new WeightsError("a parameter table names a parameter twice");
  }
  const bad = names.find((nm) => !NAME.test(nm));
  if (bad !== undefined) throw new WeightsError(`parameter name "${bad}" is not [a-z][a-z0-9_]*`);
  const vocab = [FACE_PARAMS, V2_PARAMS].map((v) => new Map(v.map((p) => [p[0], p])));
  const face = vocab.findIndex((v) => names.every((nm) => v.has(nm))) + 1;
  if (!face) {
    const unknown = names.find((nm) => !vocab[0].has(nm) && !vocab[1].has(nm));
    throw new WeightsError(unknown !== undefined
      ? `parameter "${unknown}" is not one this client draws`
      : "a parameter table mixes the v1 face's parameters with the v2 face's");
  }
  for (const { name, lo, hi } of table) {
    const [, plo, phi] = vocab[face - 1].get(name);
    if (!Number.isFinite(lo) || !Number.isFinite(hi) || !(lo < hi)) {
      throw new WeightsError(`parameter "${name}": its range must be finite, lo < hi`);
    }
    if (lo < f32(plo) || hi > f32(phi)) {
      throw new WeightsError(`parameter "${name}": range [${lo}, ${hi}] is outside the ` +
        `drawable [${plo}, ${phi}]`);
    }
  }
  return face;
}

const V1_TABLE = FACE_PARAMS.map(([name, lo, hi]) => ({ name, lo: f32(lo), hi: f32(hi) }));

export class EmotionModel {
  // `bytes`: a weights file (Uint8Array); `expectId`: the id the hub announced, if any.
  constructor(bytes, expectId = null) {
    if (bytes.length < HEADER || bytes.length > MAX_BYTES) {
      throw new WeightsError(`weights must be ${HEADER} to ${MAX_BYTES} bytes`);
    }
    const magic = String.fromCharCode(...bytes.subarray(0, 4));
    const [version, dims, hidden, outputs] = bytes.subarray(4, 8);
    if (magic !== "EMOW") throw new WeightsError("not an emolink weights file");
    if (version !== 1 && version !== 2) {
      throw new WeightsError(`unsupported weights format version ${version}`);
    }
    const okOutputs = version === 1 ? outputs === OUTPUTS : outputs >= 1 && outputs <= MAX_TABLE;
    if ((dims !== 2 && dims !== 3) || hidden !== HIDDEN || !okOutputs) {
      throw new WeightsError(`unsupported topology ${dims}-${hidden}-${outputs}`);
    }
    const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    let table = V1_TABLE, at = HEADER;
    if (version === 2) {
      ({ table, at } = readTable(bytes, view, outputs));
      if (table.length === 6 && table.every((t, i) => t.name === V1_TABLE[i].name &&
          t.lo === V1_TABLE[i].lo && t.hi === V1_TABLE[i].hi)) {
        throw new WeightsError("a version 2 file with the v1 table: that model is written " +
          "as version 1");
      }
    }
    this.face = checkTable(table);
    this.table = table;
    this.outputs = outputs;
    const count = dims * HIDDEN + HIDDEN + HIDDEN * outputs + outputs;
    if (bytes.length !== at + 4 * count) {
      throw new WeightsError(`a ${dims}-7-${outputs} weights file is ${at + 4 * count} bytes`);
    }
    this.id = modelId(bytes);
    if (expectId !== null && expectId !== this.id) {
      throw new WeightsError(`weights hash to ${this.id}, the hub said ${expectId}`);
    }
    const flat = new Float64Array(count);
    for (let i = 0; i < count; i++) flat[i] = view.getFloat32(at + 4 * i, true);
    if (!flat.every(Number.isFinite)) throw new WeightsError("weights contain NaN or infinity");
    this.dims = dims;
    let k = 0;
    const take = (n) => flat.subarray(k, (k += n));
    this.w1 = take(dims * HIDDEN);    // (dims, 7) row-major
    this.b1 = take(HIDDEN);
    this.w2 = take(HIDDEN * outputs); // (7, N) row-major
    this.b2 = take(outputs);
    // Each row of the face: the table's output that sets it (-1: drawn at rest), and the rest.
    this.width = this.face === 1 ? OUTPUTS : V2_PARAMS.length;
    const names = table.map((t) => t.name);
    this.source = (this.face === 1 ? FACE_PARAMS : V2_PARAMS).map((p) => names.indexOf(p[0]));
    this.rest = this.face === 1 ? FACE_PARAMS.map(() => 0) : V2_PARAMS.map((p) => p[3]);
  }

  // Points (n * dims, row-major, clamped to [-1, 1]) -> normalised outputs (n * outputs) in
  // [0, 1], in the table's order.
  normalised(points, n, out = new Float32Array(n * this.outputs)) {
    const d = this.dims, N = this.outputs;
    const h = new Float64Array(HIDDEN);
    for (let i = 0; i < n; i++) {
      for (let j = 0; j < HIDDEN; j++) {
        let z = this.b1[j];
        for (let k = 0; k < d; k++) {
          z += Math.min(1, Math.max(-1, points[i * d + k])) * this.w1[k * HIDDEN + j];
        }
        h[j] = sigmoid(z);
      }
      for (let o = 0; o < N; o++) {
        let z = this.b2[o];
        for (let j = 0; j < HIDDEN; j++) z += h[j] * this.w2[j * N + o];
        out[i * N + o] = sigmoid(z);
      }
    }
    return out;
  }

  // Points -> the face's rows in physical units (head radii, degrees, eye semi-axes): n * 6
  // for a v1 model, n * 12 for a v2 one (what geometry.faceRecords takes).
  physical(points, n, out = new Float32Array(n * this.width)) {
    const N = this.outputs, W = this.width;
    const y = this.normalised(points, n);
    for (let i = 0; i < n; i++) {
      for (let c = 0; c < W; c++) {
        const s = this.source[c];
        out[i * W + c] = s < 0 ? this.rest[c]
          : this.table[s].lo + y[i * N + s] * (this.table[s].hi - this.table[s].lo);
      }
    }
    return out;
  }
}
