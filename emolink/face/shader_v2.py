"""The v2 face's fragment code: the same GLSL text in 3.30 (renderer.py) and ES 1.00
(emolink/web/static/renderer.js has it between the same marker lines, character for character;
tests/test_render_v2.py compares them). Text only, so that it can be read without a GL context.
"""

from __future__ import annotations

from .geometry import (
    EYE_X,
    EYE_Y,
    MIN_STROKE_PX,
    V2_BROW_HALF,
    V2_BROW_HW,
    V2_BROW_X,
    V2_LID_HW,
    V2_LIP_HW,
    V2_MOUTH_Y,
    V2_RIM,
    V2_WRINKLE_HW,
)

SKIN2 = (1.0, 0.80, 0.30)           # the v2 face's flat colours (renderer.js has the same)
RIM2 = (0.80, 0.52, 0.12)
INK2 = (0.24, 0.13, 0.05)           # every feature
INSIDE2 = (0.45, 0.10, 0.08)        # the mouth's opening


def _f(x: float) -> str:
    return f"{x:.4f}"


def _v(c: tuple[float, float, float]) -> str:
    return f"vec3({', '.join(f'{v:.2f}' for v in c)})"


# The v2 face in head radii, the same text in GLSL 3.30 and GLSL ES 1.00 (renderer.js has it
# between the same two marker lines; tests/test_render_v2.py checks they are equal). Flat
# colours, no shading on any feature: every feature is a dark shape over the skin, no stroke
# narrower than MIN_STROKE_PX, with a one-pixel anti-aliased edge. Each eye is the part of its
# oval between the lid curves (upper: upper_lid * oval + tilt; lower: lower_lid * oval), with
# a line along each lid; the mouth is the opening between an upper and a lower curve round a
# parabolic lip line through its corners, outlined; the brows are thick segments; the nose
# wrinkles two short strokes each side of the nose root.
V2_GLSL = f"""// -- face v2 --
const vec3 SKIN2 = {_v(SKIN2)};
const vec3 RIM2 = {_v(RIM2)};
const vec3 INK2 = {_v(INK2)};
const vec3 INSIDE2 = {_v(INSIDE2)};
const float MIN_HALF = {_f(MIN_STROKE_PX / 2.0)};
const float RIM_W = {_f(V2_RIM)};
const float EYE_CX = {_f(EYE_X)};
const float EYE_CY = {_f(EYE_Y)};
const float LID_HW = {_f(V2_LID_HW)};
const float BROW_IN_X = {_f(V2_BROW_X - V2_BROW_HALF)};
const float BROW_OUT_X = {_f(V2_BROW_X + V2_BROW_HALF)};
const float BROW_HW = {_f(V2_BROW_HW)};
const float WRINKLE_HW = {_f(V2_WRINKLE_HW)};
const float LIP_HW = {_f(V2_LIP_HW)};
const float MOUTH_CY = {_f(V2_MOUTH_Y)};
"""

V2_GLSL += """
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
"""
