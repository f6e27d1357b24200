// Faces on a canvas, drawn like emolink/face/renderer.py draws them: each face is one point
// sprite (an instanced quad when it is bigger than the GPU's largest point) and the fragment
// shader draws the whole face: the seed's (v1: lit sphere head, ellipsoid eyes, cylinder brows, a
// mouth of two cylinders) or the v2 face (flat dark features, no stroke under 2 px: V2_GLSL, the
// same text as emolink/face/shader_v2.py's). All faces go up in one buffer upload and one draw
// call. `Canvas2DRenderer` draws the same faces with canvas 2D calls when WebGL is missing.
import { BROW_RADIUS, EYE_X, EYE_Y, MOUTH_RADIUS, RECORD_FLOATS, V2 } from "./geometry.js";

export const BACKGROUND = [0.11, 0.12, 0.15];
export const EDGE_PX = 1.5;            // the sprite reaches this far past the head (soft edge)
const f = (x) => x.toFixed(4);

const VERTEX_COMMON = `
attribute vec4 a0;   // centre x, centre y (px), head radius (px), brightness
attribute vec4 a1;   // eye w, eye h, brow inner x, brow inner y (head radii)
attribute vec4 a2;   // brow outer x, brow outer y, mouth centre y, corner x
attribute vec4 a3;   // corner y, unused
uniform vec2 u_viewport;
varying vec4 v_a0;
varying vec4 v_a1;
varying vec4 v_a2;
varying vec4 v_a3;
varying float v_aa;
varying float v_scale;
`;

const VERTEX_POINTS = VERTEX_COMMON + `
void main() {
  v_a0 = a0; v_a1 = a1; v_a2 = a2; v_a3 = a3;
  float r = max(a0.z, 1.0);
  v_aa = 0.8 / r;                      // head radii per pixel: the anti-aliasing width
  v_scale = 1.0 + ${f(EDGE_PX)} / r;
  gl_PointSize = 2.0 * (r + ${f(EDGE_PX)});
  gl_Position = vec4(a0.xy / u_viewport * 2.0 - 1.0, 0.0, 1.0);
}`;

const VERTEX_QUADS = VERTEX_COMMON + `
attribute vec2 a_corner;
varying vec2 v_p;
void main() {
  v_a0 = a0; v_a1 = a1; v_a2 = a2; v_a3 = a3;
  float r = max(a0.z, 1.0);
  v_aa = 0.8 / r;
  v_scale = 1.0 + ${f(EDGE_PX)} / r;
  vec2 c = a_corner * v_scale;
  v_p = c;
  gl_Position = vec4((a0.xy + c * r) / u_viewport * 2.0 - 1.0, 0.0, 1.0);
}`;

// emolink/face/shader_v2.py's V2_GLSL, character for character (tests/test_render_v2.py).
export const V2_GLSL = `// -- face v2 --
const vec3 SKIN2 = vec3(1.00, 0.80, 0.30);
const vec3 RIM2 = vec3(0.80, 0.52, 0.12);
const vec3 INK2 = vec3(0.24, 0.13, 0.05);
const vec3 INSIDE2 = vec3(0.45, 0.10, 0.08);
const float MIN_HALF = 1.0000;
const float RIM_W = 0.0350;
const float EYE_CX = 0.3600;
const float EYE_CY = 0.1600;
const float LID_HW = 0.0300;
const float BROW_IN_X = 0.1700;
const float BROW_OUT_X = 0.5100;
const float BROW_HW = 0.0550;
const float WRINKLE_HW = 0.0300;
const float LIP_HW = 0.0450;
const float MOUTH_CY = -0.4400;

float cover2(float d, float px) {
    return clamp(0.5 - d / px, 0.0, 1.0);
}

float segment2(vec2 q, vec2 a, vec2 b) {
    vec2 pa = q - a;
    vec2 ba = b - a;
    float h = clamp(dot(pa, ba) / max(dot(ba, ba), 1e-8), 0.0, 1.0);
    return length(pa - ba * h);
}

// The two lid curves of an eye (e relative to its centre, outer end +x), each a polyline of
// 10 pieces, denser towards the corners: the distances from e to them, and whether e lies
// between them. upper = ul * E(x) - slope * x and lower = ll * E(x), both clamped to the oval
// (E is its half height at x), so they meet at its corners.
vec3 eye2(vec2 e, float ew, float eh, float ul, float slope, float ll) {
    vec2 best = vec2(1e9);
    vec2 pu0 = vec2(0.0);
    vec2 pl0 = vec2(0.0);
    for (int k = 0; k <= 10; k++) {
        float t = float(k) / 5.0 - 1.0;
        float x = ew * t * (1.5 - 0.5 * t * t);
        float E = eh * sqrt(max(1.0 - x * x / (ew * ew), 0.0));
        vec2 pu = vec2(x, clamp(ul * E - slope * x, -E, E));
        vec2 pl = vec2(x, clamp(ll * E, -E, E));
        if (k > 0) {
            best = min(best, vec2(segment2(e, pu0, pu), segment2(e, pl0, pl)));
        }
        pu0 = pu;
        pl0 = pl;
    }
    float E = eh * sqrt(max(1.0 - e.x * e.x / (ew * ew), 0.0));
    float inside = abs(e.x) < ew && e.y < clamp(ul * E - slope * e.x, -E, E)
        && e.y > clamp(ll * E, -E, E) ? 1.0 : 0.0;
    return vec3(best, inside);
}

// The mouth's two curves round its lip line mid = c * (x / w)^2 (m relative to the line's
// centre, x >= 0: the mouth is symmetric): upper = mid + up * S(x), lower = mid - open * S(x),
// S(x) = sqrt(1 - (x / w)^2); as eye2.
vec3 mouth2(vec2 m, float w, float c, float open, float up) {
    vec2 best = vec2(1e9);
    vec2 pu0 = vec2(0.0);
    vec2 pl0 = vec2(0.0);
    for (int k = 0; k <= 6; k++) {
        float t = float(k) / 6.0;
        float u = t * (1.5 - 0.5 * t * t);
        float S = sqrt(max(1.0 - u * u, 0.0));
        vec2 pu = vec2(u * w, c * u * u + up * S);
        vec2 pl = vec2(u * w, c * u * u - open * S);
        if (k > 0) {
            best = min(best, vec2(segment2(m, pu0, pu), segment2(m, pl0, pl)));
        }
        pu0 = pu;
        pl0 = pl;
    }
    float u = m.x / w;
    float S = sqrt(max(1.0 - u * u, 0.0));
    float inside = u < 1.0 && m.y < c * u * u + up * S && m.y > c * u * u - open * S
        ? 1.0 : 0.0;
    return vec3(best, inside);
}

vec3 faceV2(vec3 face, vec2 p, float r, float px, vec4 a1, vec4 a2, vec4 a3) {
    vec2 q = vec2(abs(p.x), p.y);
    float hmin = MIN_HALF * px;
    face = mix(face, RIM2, cover2(1.0 - max(RIM_W, px) - r, px));
    // Eyes: the part of each oval between its lids, and a line along each lid.
    float ew = max(a1.x, 0.01);
    float eh = max(a1.y, 0.01);
    float hl = max(LID_HW, hmin);
    vec2 e = q - vec2(EYE_CX, EYE_CY);
    if (abs(e.x) < ew + hl + px && abs(e.y) < eh + hl + px) {
        vec3 c = eye2(e, ew, eh, a1.z, a1.w, a2.x);
        float d = min(c.x, c.y);
        face = mix(face, INK2, cover2(min(c.z > 0.5 ? -d : d, d - hl), px));
    }
    // Brows: inner end (x smaller) at a2.y, outer at a2.z; lifted by what the minimum stroke
    // adds to them and to the lids, so that skin still shows between brow and eye when small.
    float lift = max(hmin - BROW_HW, 0.0) + max(hmin - LID_HW, 0.0);
    float d = segment2(q, vec2(BROW_IN_X, a2.y + lift), vec2(BROW_OUT_X, a2.z + lift))
        - max(BROW_HW, hmin);
    face = mix(face, INK2, cover2(d, px));
    // Nose wrinkles, fading in with their depth a3.w.
    if (a3.w > 0.01) {
        float len = 0.04 + 0.06 * a3.w;
        d = min(segment2(q, vec2(0.0, 0.07), vec2(len, 0.09)),
                segment2(q, vec2(0.0, -0.01), vec2(len, 0.01)));
        face = mix(face, INK2, cover2(d - max(WRINKLE_HW, hmin) * min(1.0, 4.0 * a3.w), px));
    }
    // Mouth: the opening filled, its curves outlined (one line when it is closed).
    float mw = max(a2.w, 0.02);
    float hm = max(LIP_HW, hmin);
    vec2 m = vec2(q.x, p.y - MOUTH_CY);
    if (m.x < mw + hm + px && m.y < max(a3.x, 0.0) + a3.z + hm + px
            && m.y > min(a3.x, 0.0) - a3.y - hm - px) {
        vec3 c = mouth2(m, mw, a3.x, a3.y, a3.z);
        float dm = min(c.x, c.y);
        face = mix(face, INSIDE2, cover2(c.z > 0.5 ? -dm : dm, px));
        face = mix(face, INK2, cover2(dm - hm, px));
    }
    return face;
}
// -- end of face v2 --
`;

// The port of renderer.py's FRAGMENT_SHADER to GLSL ES 1.00.
const FRAGMENT = `
precision highp float;
#ifndef POINTS
varying vec2 v_p;
#endif
varying vec4 v_a0;
varying vec4 v_a1;
varying vec4 v_a2;
varying vec4 v_a3;
varying float v_aa;
varying float v_scale;
uniform vec3 u_background;
const vec3 L = vec3(-0.4417, 0.5399, 0.7362);
const vec3 SKIN = vec3(1.0, 0.80, 0.33);
const vec3 EYE = vec3(0.10, 0.09, 0.13);
const vec3 BROW = vec3(0.36, 0.20, 0.08);
const vec3 MOUTH = vec3(0.62, 0.10, 0.12);

vec3 cylinder(vec3 col, vec2 q, vec2 a, vec2 b, float r, vec3 base, float aa) {
  vec2 pa = q - a, ba = b - a;
  float h = clamp(dot(pa, ba) / dot(ba, ba), 0.0, 1.0);
  vec2 d = pa - ba * h;
  float len = length(d);
  float cover = clamp((r + aa - len) / (2.0 * aa), 0.0, 1.0);
  vec2 n2 = d / r;
  float nz = sqrt(max(1.0 - dot(n2, n2), 0.0));
  float diff = max(dot(vec3(n2, nz), L), 0.0);
  float spec = max(dot(vec3(n2, nz), vec3(-0.2, 0.27, 0.94)), 0.0);
  spec *= spec; spec *= spec; spec *= spec; spec *= spec;
  return mix(col, base * (0.35 + 0.9 * diff) + vec3(0.45 * spec), cover);
}
${V2_GLSL}
void main() {
#ifdef POINTS
  vec2 p = (gl_PointCoord * 2.0 - 1.0) * vec2(v_scale, -v_scale);
#else
  vec2 p = v_p;
#endif
  float aa = v_aa;
  float r2 = dot(p, p);
  vec3 col = u_background;
  if (r2 < (1.0 + aa) * (1.0 + aa) && v_a0.w < 0.0) {
    float r = sqrt(r2);
    float z = sqrt(max(1.0 - r2, 0.0));
    float diff = max(dot(vec3(p, z), L), 0.0);
    vec3 face = faceV2(SKIN2 * (0.90 + 0.12 * diff), p, r, 1.25 * aa, v_a1, v_a2, v_a3);
    float bright = -v_a0.w;
    float luma = dot(face, vec3(0.299, 0.587, 0.114));
    face = mix(vec3(luma), face, bright) * bright;
    col = mix(col, face, clamp((1.0 + aa - r) / (2.0 * aa), 0.0, 1.0));
  } else if (r2 < (1.0 + aa) * (1.0 + aa)) {
    float r = sqrt(r2);
    float z = sqrt(max(1.0 - r2, 0.0));
    float diff = max(dot(vec3(p, z), L), 0.0);
    float spec = max(dot(vec3(p, z), vec3(-0.2, 0.27, 0.94)), 0.0);
    spec *= spec; spec *= spec; spec *= spec; spec *= spec; spec *= spec;
    float rim = 0.55 + 0.45 * clamp((1.0 - r) * 5.0, 0.0, 1.0);
    vec3 face = (SKIN * (0.30 + 0.80 * diff) + vec3(0.5 * spec)) * rim;
    vec2 q = vec2(abs(p.x), p.y);
    vec2 axes = max(v_a1.xy, vec2(0.01));
    vec2 e = (q - vec2(${f(EYE_X)}, ${f(EYE_Y)})) / axes;
    float de2 = dot(e, e);
    float eaa = aa / min(axes.x, axes.y);
    if (de2 < (1.0 + eaa) * (1.0 + eaa)) {
      float de = sqrt(de2);
      float cover = clamp((1.0 + eaa - de) / (2.0 * eaa), 0.0, 1.0);
      vec2 hl = e - vec2(-0.35, 0.4);
      vec3 eye = EYE * (1.0 - 0.5 * de2) + vec3(0.85) * max(0.0, 1.0 - 9.0 * dot(hl, hl));
      face = mix(face, eye, cover);
    }
    float br = ${f(BROW_RADIUS)} + aa;
    if (q.y > min(v_a1.w, v_a2.y) - br && q.y < max(v_a1.w, v_a2.y) + br
        && q.x > v_a1.z - br && q.x < v_a2.x + br) {
      face = cylinder(face, q, v_a1.zw, v_a2.xy, ${f(BROW_RADIUS)}, BROW, aa);
    }
    float mr = ${f(MOUTH_RADIUS)} + aa;
    if (q.y > min(v_a2.z, v_a3.x) - mr && q.y < max(v_a2.z, v_a3.x) + mr
        && q.x < v_a2.w + mr) {
      face = cylinder(face, q, vec2(0.0, v_a2.z), vec2(v_a2.w, v_a3.x), ${f(MOUTH_RADIUS)},
                      MOUTH, aa);
    }
    float bright = v_a0.w;
    float luma = dot(face, vec3(0.299, 0.587, 0.114));
    face = mix(vec3(luma), face, bright) * bright;
    col = mix(col, face, clamp((1.0 + aa - r) / (2.0 * aa), 0.0, 1.0));
  }
  gl_FragColor = vec4(col, 1.0);
}`;

function program(gl, vertex, fragment) {
  const compile = (type, src) => {
    const s = gl.createShader(type);
    gl.shaderSource(s, src);
    gl.compileShader(s);
    if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) {
      throw new Error(`shader: ${gl.getShaderInfoLog(s)}`);
    }
    return s;
  };
  const p = gl.createProgram();
  gl.attachShader(p, compile(gl.VERTEX_SHADER, vertex));
  gl.attachShader(p, compile(gl.FRAGMENT_SHADER, fragment));
  gl.linkProgram(p);
  if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
  const loc = {};
  for (const a of ["a0", "a1", "a2", "a3", "a_corner"]) loc[a] = gl.getAttribLocation(p, a);
  loc.viewport = gl.getUniformLocation(p, "u_viewport");
  loc.background = gl.getUniformLocation(p, "u_background");
  return { p, loc };
}

export class WebGLRenderer {
  // Throws when the canvas has no WebGL; callers fall back to Canvas2DRenderer.
  constructor(canvas) {
    const gl = canvas.getContext("webgl", { antialias: false, alpha: false,
      preserveDrawingBuffer: false });
    if (!gl) throw new Error("no WebGL");
    this.kind = "webgl";
    this.gl = gl;
    this.background = BACKGROUND;
    this.points = program(gl, VERTEX_POINTS, "#define POINTS 1\n" + FRAGMENT);
    this.inst = gl.getExtension("ANGLE_instanced_arrays");
    this.quads = this.inst ? program(gl, VERTEX_QUADS, FRAGMENT) : null;
    this.maxPoint = gl.getParameter(gl.ALIASED_POINT_SIZE_RANGE)[1];
    this.buffer = gl.createBuffer();
    this.corners = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, this.corners);
    gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([-1, -1, 1, -1, -1, 1, 1, 1]),
      gl.STATIC_DRAW);
    this.capacity = 0;
    this.drawCalls = 0;
  }

  clear(width, height) {
    const gl = this.gl;
    gl.viewport(0, 0, width, height);
    gl.clearColor(...this.background, 1);
    gl.clear(gl.COLOR_BUFFER_BIT);
  }

  // records: n * 16 floats (geometry.faceRecords), in pixels of a width x height canvas.
  draw(records, n, width, height) {
    const gl = this.gl;
    this.clear(width, height);
    if (n === 0) return;
    gl.bindBuffer(gl.ARRAY_BUFFER, this.buffer);
    const bytes = n * RECORD_FLOATS * 4;
    if (bytes > this.capacity) {
      this.capacity = Math.max(bytes, 2 * this.capacity);
      gl.bufferData(gl.ARRAY_BUFFER, this.capacity, gl.DYNAMIC_DRAW);
    }
    gl.bufferSubData(gl.ARRAY_BUFFER, 0, records.subarray(0, n * RECORD_FLOATS));
    let rmax = 0;
    for (let i = 0; i < n; i++) rmax = Math.max(rmax, records[i * RECORD_FLOATS + 2]);
    const asPoints = 2 * (rmax + EDGE_PX) <= this.maxPoint || !this.quads;
    const { p, loc } = asPoints ? this.points : this.quads;
    gl.useProgram(p);
    gl.uniform2f(loc.viewport, width, height);
    gl.uniform3f(loc.background, ...this.background);
    ["a0", "a1", "a2", "a3"].forEach((name, k) => {
      gl.enableVertexAttribArray(loc[name]);
      gl.vertexAttribPointer(loc[name], 4, gl.FLOAT, false, RECORD_FLOATS * 4, k * 16);
      if (this.inst) this.inst.vertexAttribDivisorANGLE(loc[name], asPoints ? 0 : 1);
    });
    if (asPoints) {
      gl.drawArrays(gl.POINTS, 0, n);
    } else {
      gl.bindBuffer(gl.ARRAY_BUFFER, this.corners);
      gl.enableVertexAttribArray(loc.a_corner);
      gl.vertexAttribPointer(loc.a_corner, 2, gl.FLOAT, false, 0, 0);
      this.inst.vertexAttribDivisorANGLE(loc.a_corner, 0);
      this.inst.drawArraysInstancedANGLE(gl.TRIANGLE_STRIP, 0, 4, n);
      gl.disableVertexAttribArray(loc.a_corner);
    }
    this.drawCalls += 1;
  }

  // Wait until the GPU has drawn everything (for benchmarks): a one-pixel read.
  finish() {
    const px = new Uint8Array(4);
    this.gl.readPixels(0, 0, 1, 1, this.gl.RGBA, this.gl.UNSIGNED_BYTE, px);
  }
}

const css = (c, k = 1) => `rgb(${c.map((v) => Math.round(Math.min(1, v * k) * 255)).join(",")})`;
const SKIN = [1.0, 0.80, 0.33], EYE = [0.10, 0.09, 0.13], BROW = [0.36, 0.20, 0.08];
const MOUTH = [0.62, 0.10, 0.12];
// The v2 face's flat colours (shader_v2.py), and a colour dimmed as the shader dims it.
const SKIN2 = [1.0, 0.80, 0.30], RIM2 = [0.80, 0.52, 0.12], INK2 = [0.24, 0.13, 0.05];
const INSIDE2 = [0.45, 0.10, 0.08];
const dimmed = (col, b) => {
  const luma = 0.299 * col[0] + 0.587 * col[1] + 0.114 * col[2];
  return css(col.map((v) => (luma + (v - luma) * b) * b));
};
const CURVE_STEPS = 16;        // points along each curve of an eye or the mouth

// One v2 face with canvas 2D: the shader's shapes as paths. Each eye and the mouth is the
// region between its two curves, filled, and its outline stroked as wide as the shader's lines
// (the shader's ink is the region and a band round each curve: the same set); the brows and
// wrinkles are round-capped lines.
function drawV2(c, r, height) {
  const [x, yUp, rad] = r;
  const bright = -r[3];
  const y = height - yUp;
  const at = (fx, fy) => [x + fx * rad, y - fy * rad];
  const px = 1 / rad, hmin = (V2.MIN_STROKE_PX / 2) * px;
  const g = c.createRadialGradient(x - 0.44 * rad, y - 0.54 * rad, 0.05 * rad, x, y, rad);
  g.addColorStop(0, dimmed(SKIN2.map((v) => v * 1.02), bright));
  g.addColorStop(1, dimmed(SKIN2.map((v) => v * 0.92), bright));
  c.fillStyle = g;
  c.beginPath();
  c.arc(x, y, rad, 0, 2 * Math.PI);
  c.fill();
  const rim = Math.max(V2.RIM, px);
  c.strokeStyle = dimmed(RIM2, bright);
  c.lineWidth = rim * rad;
  c.beginPath();
  c.arc(x, y, rad * (1 - rim / 2), 0, 2 * Math.PI);
  c.stroke();
  c.lineCap = "round";
  c.lineJoin = "round";
  const ink = dimmed(INK2, bright);
  // A closed path along `upper` (u from -1 to 1) and back along `lower`, at (cx, cy) mirrored
  // by `side`; `fill` inside, the outline `hw` either side of both curves.
  const lens = (side, cx, cy, w, upper, lower, fill, hw) => {
    c.beginPath();
    const node = (k) => {            // denser towards the corners, as the shader's nodes
      const t = -1 + (2 * k) / CURVE_STEPS;
      return t * (1.5 - 0.5 * t * t);
    };
    for (let k = 0; k <= CURVE_STEPS; k++) {
      const u = node(k);
      c.lineTo(...at(side * (cx + u * w), cy + upper(u)));
    }
    for (let k = CURVE_STEPS; k >= 0; k--) {
      const u = node(k);
      c.lineTo(...at(side * (cx + u * w), cy + lower(u)));
    }
    c.closePath();
    c.fillStyle = fill;
    c.fill();
    c.strokeStyle = ink;
    c.lineWidth = 2 * hw * rad;
    c.stroke();
  };
  const ew = Math.max(r[4], 0.01), eh = Math.max(r[5], 0.01);
  const E = (u) => eh * Math.sqrt(Math.max(1 - u * u, 0));
  const clampE = (v, u) => Math.min(E(u), Math.max(-E(u), v));
  const hl = Math.max(V2.LID_HW, hmin);
  const lift = Math.max(hmin - V2.BROW_HW, 0) + Math.max(hmin - V2.LID_HW, 0);
  for (const side of [-1, 1]) {
    lens(side, EYE_X, EYE_Y, ew, (u) => clampE(r[6] * E(u) - r[7] * u * ew, u),
      (u) => clampE(r[8] * E(u), u), ink, hl);
    c.strokeStyle = ink;
    c.lineWidth = 2 * Math.max(V2.BROW_HW, hmin) * rad;
    c.beginPath();
    c.moveTo(...at(side * (V2.BROW_X - V2.BROW_HALF), r[9] + lift));
    c.lineTo(...at(side * (V2.BROW_X + V2.BROW_HALF), r[10] + lift));
    c.stroke();
    if (r[15] > 0.01) {
      const len = 0.04 + 0.06 * r[15];
      c.lineWidth = 2 * Math.max(V2.WRINKLE_HW, hmin) * Math.min(1, 4 * r[15]) * rad;
      c.beginPath();
      c.moveTo(...at(0, 0.07));
      c.lineTo(...at(side * len, 0.09));
      c.moveTo(...at(0, -0.01));
      c.lineTo(...at(side * len, 0.01));
      c.stroke();
    }
  }
  const mw = Math.max(r[11], 0.02), curve = r[12];
  const S = (u) => Math.sqrt(Math.max(1 - u * u, 0));
  lens(1, 0, V2.MOUTH_Y, mw, (u) => curve * u * u + r[14] * S(u),
    (u) => curve * u * u - r[13] * S(u), dimmed(INSIDE2, bright),
    Math.max(V2.LIP_HW, hmin));
}

// The same faces with canvas 2D: a shaded disc, ellipse eyes, round-capped strokes for the
// brows and the two mouth halves (v1), or drawV2. Slower (a few calls per face), but needs no
// GPU.
export class Canvas2DRenderer {
  constructor(canvas) {
    this.kind = "2d";
    this.ctx = canvas.getContext("2d");
    this.background = BACKGROUND;
    this.drawCalls = 0;
  }

  clear(width, height) {
    this.ctx.fillStyle = css(this.background);
    this.ctx.fillRect(0, 0, width, height);
  }

  draw(records, n, width, height) {
    const c = this.ctx;
    this.clear(width, height);
    for (let i = 0; i < n; i++) {
      const r = records.subarray(i * RECORD_FLOATS, (i + 1) * RECORD_FLOATS);
      if (r[3] < 0) { drawV2(c, r, height); continue; }
      const [x, yUp, rad, bright] = r;
      const y = height - yUp;
      const at = (fx, fy) => [x + fx * rad, y - fy * rad];
      const g = c.createRadialGradient(x - 0.45 * rad, y - 0.55 * rad, 0.05 * rad, x, y, rad);
      g.addColorStop(0, css(SKIN, 1.1 * bright));
      g.addColorStop(0.75, css(SKIN, 0.85 * bright));
      g.addColorStop(1, css(SKIN, 0.45 * bright));
      c.fillStyle = g;
      c.beginPath();
      c.arc(x, y, rad, 0, 2 * Math.PI);
      c.fill();
      c.lineCap = "round";
      for (const side of [-1, 1]) {
        c.fillStyle = css(EYE, bright);
        c.beginPath();
        c.ellipse(...at(side * EYE_X, EYE_Y), Math.max(r[4], 0.01) * rad,
          Math.max(r[5], 0.01) * rad, 0, 0, 2 * Math.PI);
        c.fill();
        c.strokeStyle = css(BROW, bright);
        c.lineWidth = 2 * BROW_RADIUS * rad;
        c.beginPath();
        c.moveTo(...at(side * r[6], r[7]));
        c.lineTo(...at(side * r[8], r[9]));
        c.stroke();
        c.strokeStyle = css(MOUTH, bright);
        c.lineWidth = 2 * MOUTH_RADIUS * rad;
        c.beginPath();
        c.moveTo(...at(0, r[10]));
        c.lineTo(...at(side * r[11], r[12]));
        c.stroke();
      }
    }
    this.drawCalls += 1;
  }

  finish() {}
}

// The best renderer this browser has for `canvas`; `force2d` (the ?render=2d query) skips
// WebGL. A canvas that got a WebGL context keeps it, so after a WebGL failure a fresh canvas
// takes its place: read the renderer's `canvas`, not the one passed in.
export function makeRenderer(canvas, force2d = false) {
  if (!force2d) {
    try {
      const r = new WebGLRenderer(canvas);
      r.canvas = canvas;
      return r;
    } catch (e) {
      console.warn(`WebGL unusable, drawing with canvas 2D: ${e.message}`);
      const fresh = canvas.cloneNode(false);
      canvas.replaceWith(fresh);
      canvas = fresh;
    }
  }
  const r = new Canvas2DRenderer(canvas);
  r.canvas = canvas;
  return r;
}
