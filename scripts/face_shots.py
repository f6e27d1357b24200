"""Make the README's pictures of the teaching faces, on purpose (tests never write into docs/):
each built-in set's faces in a row, at 256, 96, 48 and 24 px, drawn by the desktop renderer
(headless EGL), on the grid's background.

    .venv/bin/python scripts/face_shots.py        # docs/faces-SET-SIZE.png, 12 files

- docs/faces-paper-v2-*.png: the default set, the paper's five points with v2 faces
- docs/faces-ekman3d-*.png: Ekman's six and neutral, v2 faces
- docs/faces-paper-*.png: the seed's faces (v1), as the paper draws them

Look at each picture before committing it.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from emolink.face.capture import render_faces, save_png  # noqa: E402
from emolink.model import EmotionModel, load_teaching  # noqa: E402

DOCS = ROOT / "docs"
SETS = ("paper-v2", "ekman3d", "paper")
SIZES = (256, 96, 48, 24)
GAP = 0.25          # between faces, a share of the size


def strip(name: str, size: int) -> Path:
    ts = load_teaching(name)
    rows = EmotionModel.builtin(name)(ts.points)
    gap = max(int(round(GAP * size)), 4)
    n = len(rows)
    width, height = n * size + (n + 1) * gap, size + 2 * gap
    layout = np.array([[gap + i * (size + gap) + size / 2, height / 2, size * 0.46]
                       for i in range(n)], np.float32)
    path = DOCS / f"faces-{name}-{size}.png"
    save_png(render_faces(rows, layout, width, height), path)
    return path


def main() -> int:
    DOCS.mkdir(exist_ok=True)
    for name in SETS:
        labels = ", ".join(load_teaching(name).labels)
        for size in SIZES:
            print(f"{strip(name, size).relative_to(ROOT)}: {labels}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
