"""The face: parameters -> geometry (pure numpy), the GL renderer, and headless capture.

Shared by the emotion map window (sender) and the grid viewer (receiver). Only ``geometry`` is
imported here: the renderer and capture import pyglet, and capture must set headless mode first.
"""

from .geometry import face_geometry, grid_layout, instance_data

__all__ = ["face_geometry", "grid_layout", "instance_data"]
