"""The report's face thumbnails: each region's teaching face, as the room's viewers draw it.

Drawn without a GPU (``emolink.face.raster``, the shaders' arithmetic in numpy), so a report can
be made on a machine with no display and no EGL; the legend of the report's shares shows each
region's face beside its colour.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..face.geometry import face_geometry, instance_data
from ..face.raster import raster_faces
from ..model import BUILTIN_SETS, DEFAULT_SET, EmotionModel, load_teaching

THUMB_PX = 32               # drawn this size, shown at the legend's row height
WHITE = (1.0, 1.0, 1.0)     # the report's background


def region_faces(labels: tuple[str, ...], dims: int,
                 size: int = THUMB_PX) -> list[NDArray[np.uint8]] | None:
    """Each region's face, ``(size, size, 3)`` on white, from the built-in teaching set whose
    labels these are, drawn with that set's model (the default, paper-v2, for the paper's
    regions); ``None`` for regions no built-in set names (a teacher's own set)."""
    for name in (DEFAULT_SET, *BUILTIN_SETS):
        ts = load_teaching(name)
        if ts.dims != dims or not set(labels) <= set(ts.labels):
            continue
        points = ts.points[[ts.labels.index(label) for label in labels]]
        rows = EmotionModel.builtin(name)(points)
        layout = np.array([[size / 2, size / 2, size * 0.46]], np.float32)
        return [raster_faces(instance_data(face_geometry(row[None]), layout, 1.0), size, size,
                             WHITE) for row in rows]
    return None


def face_legend(ax: Any, labels: tuple[str, ...], dims: int, colours: list[str]) -> dict[str, Any]:
    """Keyword arguments for ``ax.legend`` that draw each of the share plot's regions as its
    colour and its face beside it; none (a plain legend) for regions no built-in set names."""
    from matplotlib.image import BboxImage
    from matplotlib.legend_handler import HandlerBase
    from matplotlib.patches import Rectangle
    from matplotlib.transforms import Bbox, TransformedBbox

    faces = region_faces(labels, dims)
    handles, _ = ax.get_legend_handles_labels()
    if faces is None or len(handles) != len(faces):
        return {}

    class FaceHandler(HandlerBase):
        def __init__(self, colour: str, face: NDArray[np.uint8]) -> None:
            super().__init__()
            self.colour, self.face = colour, face

        def create_artists(self, legend: Any, orig_handle: Any, xdescent: float,
                           ydescent: float, width: float, height: float, fontsize: float,
                           trans: Any) -> list[Any]:
            side = 3.0 * height
            patch = Rectangle((-xdescent, -ydescent), width - side - 3, height,
                              facecolor=self.colour, transform=trans)
            box = Bbox.from_bounds(width - side - xdescent, -ydescent - 1.0 * height, side, side)
            image = BboxImage(TransformedBbox(box, trans), interpolation="antialiased")
            image.set_data(self.face)
            return [patch, image]

    handlers = {h: FaceHandler(c, f) for h, c, f in zip(handles, colours, faces, strict=True)}
    return {"handler_map": handlers, "handlelength": 5.0, "labelspacing": 2.0,
            "borderpad": 1.2}
