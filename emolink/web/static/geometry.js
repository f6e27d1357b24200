// Pure geometry, as emolink/face/geometry.py: face parameters -> right-half features in head
// radii (head centre at 0, y up), and the grid layout in pixels (origin bottom left, y up).
// Two faces (emolink/model/params.py): rows of 6 parameters are the seed's face (v1), rows of 12
// the v2 face; geometry.py's docstring has the record of each (16 floats either way, the sign of
// the brightness saying which).
export const EYE_X = 0.36, EYE_Y = 0.16;
export const BROW_X = 0.36, BROW_Y = 0.47, BROW_HALF = 0.19, BROW_RADIUS = 0.05;
export const MOUTH_Y = -0.46, MOUTH_HALF = 0.30, MOUTH_RADIUS = 0.055;
export const RECORD_FLOATS = 16;   // per face: 4 vec4 (see renderer.js)
export const V1_WIDTH = 6, V2_WIDTH = 12;
// The v2 face's anatomy and strokes in head radii (geometry.py), and what each of its 12
// parameters shows: a value past its end is drawn as the end (params.py, FaceParam.shown).
export const V2 = {
  BROW_X: 0.34, BROW_Y: 0.50, BROW_HALF: 0.17, BROW_HW: 0.055, MOUTH_Y: -0.44, LID_HW: 0.03,
  LIP_HW: 0.045, WRINKLE_HW: 0.03, RIM: 0.035, MIN_STROKE_PX: 2.0,
};
export const V2_SHOWN = [
  [0.06, 0.20], [0.04, 0.24], [-1.0, 1.0], [-30.0, 30.0], [-1.0, 0.8], [-0.18, 0.20],
  [-0.18, 0.20], [0.08, 0.40], [-0.20, 0.20], [0.0, 0.30], [0.0, 0.16], [0.0, 1.0],
];

const RAD = Math.PI / 180;
const clamp = (v, [lo, hi]) => Math.min(hi, Math.max(lo, v));

// params (n rows of 6 or 12, physical: exactly n rows, the row's length says the face), layout
// (n * 3: x, y, radius px), dim (n) -> records (n * 16). v1: centre x, centre y, radius,
// brightness, eye w, eye h, brow inner x, y, brow outer x, y, mouth centre y, corner x, corner y,
// 0, 0, 0; v2: centre x, centre y, radius, -brightness, then geometry.py's v2 columns.
export function faceRecords(params, layout, dim, n, out = new Float32Array(n * RECORD_FLOATS)) {
  if (n > 0 && params.length === n * V2_WIDTH) return v2Records(params, layout, dim, n, out);
  if (n > 0 && params.length !== n * V1_WIDTH) {
    throw new TypeError(`face parameters are ${n} rows of ${V1_WIDTH} or ${V2_WIDTH}, ` +
      `got ${params.length} numbers`);
  }
  for (let i = 0; i < n; i++) {
    const p = i * 6, r = i * RECORD_FLOATS;
    const th = params[p + 3] * RAD;
    const by = BROW_Y + params[p + 2];
    const phi = params[p + 5] * RAD;
    const my = MOUTH_Y + params[p + 4];
    out[r] = layout[i * 3]; out[r + 1] = layout[i * 3 + 1]; out[r + 2] = layout[i * 3 + 2];
    out[r + 3] = dim[i];
    out[r + 4] = params[p]; out[r + 5] = params[p + 1];
    out[r + 6] = BROW_X - BROW_HALF * Math.cos(th);
    out[r + 7] = by + BROW_HALF * Math.sin(th);
    out[r + 8] = BROW_X + BROW_HALF * Math.cos(th);
    out[r + 9] = by - BROW_HALF * Math.sin(th);
    out[r + 10] = my;
    out[r + 11] = MOUTH_HALF * Math.cos(phi);
    out[r + 12] = my + MOUTH_HALF * Math.sin(phi);
    out[r + 13] = 0; out[r + 14] = 0; out[r + 15] = 0;
  }
  return out;
}

function v2Records(params, layout, dim, n, out) {
  for (let i = 0; i < n; i++) {
    const p = i * V2_WIDTH, r = i * RECORD_FLOATS;
    out[r] = layout[i * 3]; out[r + 1] = layout[i * 3 + 1]; out[r + 2] = layout[i * 3 + 2];
    out[r + 3] = -Math.max(dim[i], 1e-3);        // a brightness of 0 would lose its sign
    for (let k = 0; k < V2_WIDTH; k++) out[r + 4 + k] = clamp(params[p + k], V2_SHOWN[k]);
    out[r + 7] = Math.tan(out[r + 7] * RAD);     // lid_angle -> slope
    out[r + 9] += V2.BROW_Y;                     // brow ends: offsets -> heights
    out[r + 10] += V2.BROW_Y;
  }
  return out;
}

// Centres and radii (n * 3) of n faces in the best-filling grid of width x height pixels,
// row-major from the top left; labelPx is room under each face for its name, topPx a band kept
// free at the top (the status line).
export function gridLayout(n, width, height, labelPx = 0, topPx = 0) {
  const out = new Float32Array(n * 3);
  if (n <= 0) return out;
  const availH = Math.max(height - topPx, 1);
  let best = -1, bestCols = 1;
  for (let cols = 1; cols <= n; cols++) {
    const rows = Math.ceil(n / cols);
    const r = Math.min(width / cols, availH / rows - labelPx) / 2;
    if (r > best) { best = r; bestCols = cols; }
  }
  const cols = bestCols, rows = Math.ceil(n / cols);
  const cellW = width / cols, cellH = availH / rows;
  const radius = Math.max(0.45 * Math.min(cellW, cellH - labelPx), 1);
  for (let i = 0; i < n; i++) {
    out[i * 3] = ((i % cols) + 0.5) * cellW;
    out[i * 3 + 1] = availH - Math.floor(i / cols) * cellH - (cellH - labelPx) / 2;
    out[i * 3 + 2] = radius;
  }
  return out;
}
