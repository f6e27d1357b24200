"""The GL step: every face is one instanced quad; the fragment shader draws the face.

One buffer of per-face records (``geometry.instance_data``) is uploaded per frame and drawn with a
single ``glDrawArraysInstanced``; GL objects are made once, in ``__init__``, and the buffer only
grows when the number of faces passes its capacity. Must be used from the thread that owns the
GL context (the window's).
"""

from __future__ import annotations

import ctypes

import numpy as np
from numpy.typing import NDArray
from pyglet import gl
from pyglet.graphics.shader import Shader, ShaderProgram

from .geometry import BROW_RADIUS, EYE_X, EYE_Y, INSTANCE_FLOATS, MOUTH_RADIUS
from .shader_v2 import V2_GLSL

BACKGROUND = (0.11, 0.12, 0.15, 1.0)

POINT_SIZE_LIMIT = 255.0   # llvmpipe's largest point; bigger faces are drawn as quads
EDGE_PX = 1.5              # the sprite reaches this far past the head, for its soft edge

_VERTEX_COMMON = """#version 330 core
layout(location = 0) in vec4 a0;   // centre x, centre y (px), head radius (px), brightness
layout(location = 1) in vec4 a1;   // v1: eye w, eye h, brow inner x, brow inner y (head radii)
layout(location = 2) in vec4 a2;   // v1: brow outer x, brow outer y, mouth centre y, corner x
layout(location = 3) in vec4 a3;   // v1: corner y, unused (v2: geometry.py's docstring)
uniform vec2 u_viewport;
flat out vec4 v_a0;
flat out vec4 v_a1;
flat out vec4 v_a2;
flat out vec4 v_a3;
flat out float v_aa;
flat out float v_scale;
"""

# One point sprite per face: a single primitive, which llvmpipe sets up far faster than the
# two triangles of a quad (measured: 4000 faces 4.2 ms as points, 9.3 ms as quads, same shader).
VERTEX_SHADER_POINTS = _VERTEX_COMMON + f"""
void main() {{
    v_a0 = a0; v_a1 = a1; v_a2 = a2; v_a3 = a3;
    float r = max(a0.z, 1.0);
    v_aa = 0.8 / r;                            // head radii per pixel: anti-aliasing width
    v_scale = 1.0 + {EDGE_PX} / r;
    gl_PointSize = 2.0 * (r + {EDGE_PX});
    gl_Position = vec4(a0.xy / u_viewport * 2.0 - 1.0, 0.0, 1.0);
}}
"""

# Instanced quads, for faces too big to be points.
VERTEX_SHADER_QUADS = _VERTEX_COMMON + f"""
out vec2 v_p;
const vec2 CORNERS[4] = vec2[](vec2(-1.0, -1.0), vec2(1.0, -1.0), vec2(-1.0, 1.0),
                               vec2(1.0, 1.0));
void main() {{
    v_a0 = a0; v_a1 = a1; v_a2 = a2; v_a3 = a3;
    float r = max(a0.z, 1.0);
    v_aa = 0.8 / r;
    v_scale = 1.0 + {EDGE_PX} / r;
    vec2 c = CORNERS[gl_VertexID] * v_scale;
    v_p = c;
    gl_Position = vec4((a0.xy + c * r) / u_viewport * 2.0 - 1.0, 0.0, 1.0);
}}
"""

# The face in head radii. v1: a lit sphere, lit ellipsoid eyes, cylinder brows and a mouth of two
# cylinders meeting at the centre; v2: V2_GLSL. Each feature is shaded only inside its bounds
# (llvmpipe skips a branch that a whole block of pixels skips), and the soft edge mixes with the
# background colour instead of blending, which saves a framebuffer read per pixel.
FRAGMENT_SHADER = """
flat in vec4 v_a0;
flat in vec4 v_a1;
flat in vec4 v_a2;
flat in vec4 v_a3;
flat in float v_aa;
flat in float v_scale;
uniform vec3 u_background;
out vec4 frag;
const vec3 L = vec3(-0.4417, 0.5399, 0.7362);      // light direction (unit)
const vec3 SKIN = vec3(1.0, 0.80, 0.33);
const vec3 EYE = vec3(0.10, 0.09, 0.13);
const vec3 BROW = vec3(0.36, 0.20, 0.08);
const vec3 MOUTH = vec3(0.62, 0.10, 0.12);

// A lit cylinder of radius r along a-b painted over col.
vec3 cylinder(vec3 col, vec2 q, vec2 a, vec2 b, float r, vec3 base, float aa) {
    vec2 pa = q - a, ba = b - a;
    float h = clamp(dot(pa, ba) / dot(ba, ba), 0.0, 1.0);
    vec2 d = pa - ba * h;
    float len = length(d);
    float cover = clamp((r + aa - len) / (2.0 * aa), 0.0, 1.0);
    vec2 n2 = d / r;                            // the cylinder's normal, in the face plane
    float nz = sqrt(max(1.0 - dot(n2, n2), 0.0));
    float diff = max(dot(vec3(n2, nz), L), 0.0);
    float spec = max(dot(vec3(n2, nz), vec3(-0.2, 0.27, 0.94)), 0.0);
    spec *= spec; spec *= spec; spec *= spec; spec *= spec;
    return mix(col, base * (0.35 + 0.9 * diff) + vec3(0.45 * spec), cover);
}

""" + V2_GLSL + f"""
void main() {{
#ifdef POINTS
    vec2 p = (gl_PointCoord * 2.0 - 1.0) * vec2(v_scale, -v_scale);
#else
    vec2 p = v_p;
#endif
    float aa = v_aa;
    float r2 = dot(p, p);
    vec3 col = u_background;
    if (r2 < (1.0 + aa) * (1.0 + aa) && v_a0.w < 0.0) {{
        float r = sqrt(r2);
        float z = sqrt(max(1.0 - r2, 0.0));
        float diff = max(dot(vec3(p, z), L), 0.0);
        vec3 face = faceV2(SKIN2 * (0.90 + 0.12 * diff), p, r, 1.25 * aa, v_a1, v_a2, v_a3);
        float bright = -v_a0.w;
        float luma = dot(face, vec3(0.299, 0.587, 0.114));
        face = mix(vec3(luma), face, bright) * bright;   // dimmed: darker and greyer
        col = mix(col, face, clamp((1.0 + aa - r) / (2.0 * aa), 0.0, 1.0));
    }} else if (r2 < (1.0 + aa) * (1.0 + aa)) {{
        float r = sqrt(r2);
        float z = sqrt(max(1.0 - r2, 0.0));
        float diff = max(dot(vec3(p, z), L), 0.0);
        float spec = max(dot(vec3(p, z), vec3(-0.2, 0.27, 0.94)), 0.0);
        spec *= spec; spec *= spec; spec *= spec; spec *= spec; spec *= spec;
        float rim = 0.55 + 0.45 * clamp((1.0 - r) * 5.0, 0.0, 1.0);   // reads as round
        vec3 face = (SKIN * (0.30 + 0.80 * diff) + vec3(0.5 * spec)) * rim;
        vec2 q = vec2(abs(p.x), p.y);           // the face is symmetric: draw the right half
        vec2 axes = max(v_a1.xy, vec2(0.01));
        vec2 e = (q - vec2({EYE_X}, {EYE_Y})) / axes;
        float de2 = dot(e, e);
        float eaa = aa / min(axes.x, axes.y);
        if (de2 < (1.0 + eaa) * (1.0 + eaa)) {{
            float de = sqrt(de2);
            float cover = clamp((1.0 + eaa - de) / (2.0 * eaa), 0.0, 1.0);
            vec2 hl = e - vec2(-0.35, 0.4);
            vec3 eye = EYE * (1.0 - 0.5 * de2) + vec3(0.85) * max(0.0, 1.0 - 9.0 * dot(hl, hl));
            face = mix(face, eye, cover);
        }}
        float br = {BROW_RADIUS} + aa;
        if (q.y > min(v_a1.w, v_a2.y) - br && q.y < max(v_a1.w, v_a2.y) + br
                && q.x > v_a1.z - br && q.x < v_a2.x + br) {{
            face = cylinder(face, q, v_a1.zw, v_a2.xy, {BROW_RADIUS}, BROW, aa);
        }}
        float mr = {MOUTH_RADIUS} + aa;
        if (q.y > min(v_a2.z, v_a3.x) - mr && q.y < max(v_a2.z, v_a3.x) + mr
                && q.x < v_a2.w + mr) {{
            face = cylinder(face, q, vec2(0.0, v_a2.z), vec2(v_a2.w, v_a3.x), {MOUTH_RADIUS},
                            MOUTH, aa);
        }}
        float bright = v_a0.w;
        float luma = dot(face, vec3(0.299, 0.587, 0.114));
        face = mix(vec3(luma), face, bright) * bright;   // dimmed: darker and greyer
        col = mix(col, face, clamp((1.0 + aa - r) / (2.0 * aa), 0.0, 1.0));
    }}
    frag = vec4(col, 1.0);
}}
"""


class FaceRenderer:
    """Draws N faces from ``(N, 16)`` records in one upload and one draw call."""

    def __init__(self, capacity: int = 256) -> None:
        fragment = FRAGMENT_SHADER
        self.points = ShaderProgram(
            Shader(VERTEX_SHADER_POINTS, "vertex"),
            Shader("#version 330 core\n#define POINTS 1\n" + fragment, "fragment"))
        self.quads = ShaderProgram(Shader(VERTEX_SHADER_QUADS, "vertex"),
                                   Shader("#version 330 core\nin vec2 v_p;\n" + fragment,
                                          "fragment"))
        self.vao = gl.GLuint()
        gl.glGenVertexArrays(1, ctypes.byref(self.vao))
        self.vbo = gl.GLuint()
        gl.glGenBuffers(1, ctypes.byref(self.vbo))
        gl.glBindVertexArray(self.vao)
        gl.glBindBuffer(gl.GL_ARRAY_BUFFER, self.vbo)
        stride = INSTANCE_FLOATS * 4
        for loc in range(4):
            gl.glEnableVertexAttribArray(loc)
            gl.glVertexAttribPointer(loc, 4, gl.GL_FLOAT, gl.GL_FALSE, stride,
                                     ctypes.c_void_p(loc * 16))
        gl.glBindVertexArray(0)
        self.capacity = 0
        self._reserve(capacity)
        self.draw_calls = 0
        self.background = BACKGROUND[:3]

    def _reserve(self, n: int) -> None:
        if n <= self.capacity:
            return
        self.capacity = max(n, self.capacity * 2)
        gl.glBindBuffer(gl.GL_ARRAY_BUFFER, self.vbo)
        gl.glBufferData(gl.GL_ARRAY_BUFFER, self.capacity * INSTANCE_FLOATS * 4, None,
                        gl.GL_STREAM_DRAW)

    def draw(self, records: NDArray[np.float32], viewport: tuple[int, int]) -> None:
        """Upload ``records`` ``(N, 16)`` and draw them into a viewport of (w, h) pixels."""
        n = len(records)
        if n == 0:
            return
        data = np.ascontiguousarray(records, dtype=np.float32)
        self._reserve(n)
        gl.glBindBuffer(gl.GL_ARRAY_BUFFER, self.vbo)
        gl.glBufferSubData(gl.GL_ARRAY_BUFFER, 0, data.nbytes, data.ctypes.data)
        as_points = 2.0 * (float(data[:, 2].max()) + EDGE_PX) <= POINT_SIZE_LIMIT
        program = self.points if as_points else self.quads
        gl.glDisable(gl.GL_BLEND)
        program.use()
        program["u_viewport"] = (float(viewport[0]), float(viewport[1]))
        program["u_background"] = tuple(float(c) for c in self.background)
        gl.glBindVertexArray(self.vao)
        for loc in range(4):
            gl.glVertexAttribDivisor(loc, 0 if as_points else 1)
        if as_points:
            gl.glEnable(gl.GL_PROGRAM_POINT_SIZE)
            gl.glDrawArrays(gl.GL_POINTS, 0, n)
        else:
            gl.glDrawArraysInstanced(gl.GL_TRIANGLE_STRIP, 0, 4, n)
        gl.glBindVertexArray(0)
        program.stop()
        self.draw_calls += 1

    def delete(self) -> None:
        gl.glDeleteBuffers(1, ctypes.byref(self.vbo))
        gl.glDeleteVertexArrays(1, ctypes.byref(self.vao))
        self.points.delete()
        self.quads.delete()


def clear(color: tuple[float, float, float, float] = BACKGROUND) -> None:
    gl.glClearColor(*color)
    gl.glClear(gl.GL_COLOR_BUFFER_BIT)


def read_pixels(width: int, height: int) -> NDArray[np.uint8]:
    """The current framebuffer as ``(height, width, 4)`` RGBA, top row first."""
    buf = np.empty((height, width, 4), dtype=np.uint8)
    gl.glPixelStorei(gl.GL_PACK_ALIGNMENT, 1)
    gl.glReadPixels(0, 0, width, height, gl.GL_RGBA, gl.GL_UNSIGNED_BYTE, buf.ctypes.data)
    return buf[::-1].copy()
