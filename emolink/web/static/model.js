// The emotion model in the browser: the room's weights file (protocol.md, *Models*) -> a
// batched forward pass, points (N, dims) -> six face parameters (N, 6). Nothing of the network
// is written here: every weight comes from the bytes the hub sends.
import { sha256hex } from "./sha256.js";

// The face parameters' physical ranges (README, *The model*): lengths in head radii, angles in
// degrees. The network's outputs are these normalised to [0, 1].
export const FACE_PARAMS = [
  ["eye_width", 0.06, 0.20], ["eye_height", 0.02, 0.24], ["brow_offset", -0.12, 0.16],
  ["brow_angle", -35.0, 35.0], ["mouth_offset", -0.12, 0.12], ["mouth_angle", -40.0, 40.0],
];
export const HIDDEN = 7;
export const OUTPUTS = 6;
const HEADER = 8;

export class WeightsError extends Error {}

export function modelId(bytes) {
  return sha256hex(bytes).slice(0, 12);
}

const sigmoid = (z) => 1 / (1 + Math.exp(-Math.min(60, Math.max(-60, z))));

export class EmotionModel {
  // `bytes`: a weights file (Uint8Array); `expectId`: the id the hub announced, if any.
  constructor(bytes, expectId = null) {
    if (bytes.length < HEADER) throw new WeightsError("weights file too short");
    const magic = String.fromCharCode(...bytes.subarray(0, 4));
    const [version, dims, hidden, outputs] = bytes.subarray(4, 8);
    if (magic !== "EMOW" || version !== 1) throw new WeightsError("not an emolink weights file");
    if ((dims !== 2 && dims !== 3) || hidden !== HIDDEN || outputs !== OUTPUTS) {
      throw new WeightsError(`unsupported topology ${dims}-${hidden}-${outputs}`);
    }
    const count = dims * HIDDEN + HIDDEN + HIDDEN * OUTPUTS + OUTPUTS;
    if (bytes.length !== HEADER + 4 * count) throw new WeightsError("weights file size");
    this.id = modelId(bytes);
    if (expectId !== null && expectId !== this.id) {
      throw new WeightsError(`weights hash to ${this.id}, the hub said ${expectId}`);
    }
    const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    const flat = new Float64Array(count);
    for (let i = 0; i < count; i++) flat[i] = view.getFloat32(HEADER + 4 * i, true);
    if (!flat.every(Number.isFinite)) throw new WeightsError("weights contain NaN or infinity");
    this.dims = dims;
    let at = 0;
    const take = (n) => flat.subarray(at, (at += n));
    this.w1 = take(dims * HIDDEN);    // (dims, 7) row-major
    this.b1 = take(HIDDEN);
    this.w2 = take(HIDDEN * OUTPUTS); // (7, 6) row-major
    this.b2 = take(OUTPUTS);
  }

  // Points (n * dims, row-major, clamped to [-1, 1]) -> normalised parameters (n * 6) in [0, 1].
  normalised(points, n, out = new Float32Array(n * OUTPUTS)) {
    const d = this.dims;
    const h = new Float64Array(HIDDEN);
    for (let i = 0; i < n; i++) {
      for (let j = 0; j < HIDDEN; j++) {
        let z = this.b1[j];
        for (let k = 0; k < d; k++) {
          z += Math.min(1, Math.max(-1, points[i * d + k])) * this.w1[k * HIDDEN + j];
        }
        h[j] = sigmoid(z);
      }
      for (let o = 0; o < OUTPUTS; o++) {
        let z = this.b2[o];
        for (let j = 0; j < HIDDEN; j++) z += h[j] * this.w2[j * OUTPUTS + o];
        out[i * OUTPUTS + o] = sigmoid(z);
      }
    }
    return out;
  }

  // Points -> physical parameters (head radii and degrees), (n * 6).
  physical(points, n, out = new Float32Array(n * OUTPUTS)) {
    this.normalised(points, n, out);
    for (let i = 0; i < n * OUTPUTS; i++) {
      const [, lo, hi] = FACE_PARAMS[i % OUTPUTS];
      out[i] = lo + out[i] * (hi - lo);
    }
    return out;
  }
}
