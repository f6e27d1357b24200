"""Offscreen rendering: a GL context with no display, single faces and PNG files.

pyglet picks its platform when ``pyglet.gl`` is first imported, so ``use_pyglet(headless)`` must
run before anything imports the renderer.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import EmolinkError


def use_pyglet(headless: bool) -> Any:
    """Import pyglet for a window (``headless=False``) or an offscreen EGL context."""
    import pyglet

    if "pyglet.gl" in sys.modules:
        if bool(pyglet.options["headless"]) != headless:
            raise EmolinkError("pyglet was already started in the other mode")
        return pyglet
    pyglet.options["headless"] = headless
    pyglet.options["shadow_window"] = False
    return pyglet


# pyglet's headless mode is EGL, which only Linux has; macOS and Windows draw offscreen in a
# hidden ordinary window instead (which needs their window system, always there).
HEADLESS_EGL = sys.platform.startswith("linux")


def offscreen_window(width: int, height: int) -> Any:
    """A hidden window whose framebuffer is ``width`` x ``height`` pixels (headless EGL on
    Linux, a hidden window elsewhere)."""
    pyglet = use_pyglet(headless=HEADLESS_EGL)
    # Ask for 8 bits a channel: some EGL setups hand out RGB565 by default.
    config = pyglet.gl.Config(red_size=8, green_size=8, blue_size=8, alpha_size=8,
                              double_buffer=False)
    try:
        window = pyglet.window.Window(width, height, visible=False, config=config)
    except Exception as exc:  # no EGL, no GL 3.3: say so in one line
        raise EmolinkError(f"cannot open an offscreen OpenGL context: {exc}") from None
    window.switch_to()
    return window


def save_png(rgba: NDArray[np.uint8], path: str | Path) -> None:
    from PIL import Image

    Image.fromarray(rgba, "RGBA").convert("RGB").save(path)


def render_faces(params: NDArray[np.floating], layout: NDArray[np.floating], width: int,
                 height: int, dim: NDArray[np.floating] | float = 1.0) -> NDArray[np.uint8]:
    """Render faces (physical params ``(N, 6)`` for face v1 or ``(N, 12)`` for v2, layout
    ``(N, 3)`` px) offscreen; RGBA image."""
    window = offscreen_window(width, height)
    try:
        from .geometry import face_geometry, instance_data
        from .renderer import FaceRenderer, clear, read_pixels

        renderer = FaceRenderer()
        clear()
        records = instance_data(face_geometry(params), np.asarray(layout, np.float32), dim)
        renderer.draw(records, (width, height))
        image = read_pixels(width, height)
        renderer.delete()
        return image
    finally:
        window.close()


def render_face(params: NDArray[np.floating], size: int = 256) -> NDArray[np.uint8]:
    """One face (physical params ``(6,)`` or ``(12,)``) centred in a ``size`` x ``size``
    image."""
    layout = np.array([[size / 2, size / 2, size * 0.46]], dtype=np.float32)
    return render_faces(np.asarray(params, np.float32).reshape(1, -1), layout, size, size)
