"""The emotion map window: point at an emotion, see your face, send the point.

``MapState`` is the pure part (the point, keys, pixel <-> map mapping) and is tested without a
window. ``MapWindow`` draws it with pyglet and hands points to a ``Sender`` running on a
``LoopThread``; ``Sender.set_point`` is a single attribute store, safe from the GUI thread.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..model import EmotionModel, TeachingSet

NUDGE = 0.05                     # arrow keys move the point this far
WHEEL_STEP = 0.1                 # one wheel click moves the third axis this far
WIDTH, HEIGHT = 900, 560
MAP_X, MAP_Y, MAP_SIZE = 30, 40, 480       # the map square, pixels (y up)
FACE_X, FACE_Y, FACE_R = 705, 300, 150     # the preview face
BACKGROUND = (0.11, 0.12, 0.15, 1.0)


@dataclass
class MapState:
    """The point being sent, in [-1, 1] per axis, and how input moves it."""

    teaching: TeachingSet
    point: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.point:
            self.point = [0.0] * self.teaching.dims

    @property
    def dims(self) -> int:
        return self.teaching.dims

    def _clamp(self) -> None:
        self.point = [min(1.0, max(-1.0, v)) for v in self.point]

    def to_pixel(self, x: float, y: float) -> tuple[float, float]:
        """Map coordinates -> window pixels inside the map square."""
        return (MAP_X + (x + 1.0) / 2.0 * MAP_SIZE, MAP_Y + (y + 1.0) / 2.0 * MAP_SIZE)

    def set_from_pixel(self, px: float, py: float) -> bool:
        """A click or drag at window pixel (px, py); return whether it was on the map."""
        x = (px - MAP_X) / MAP_SIZE * 2.0 - 1.0
        y = (py - MAP_Y) / MAP_SIZE * 2.0 - 1.0
        if not (-1.05 <= x <= 1.05 and -1.05 <= y <= 1.05):
            return False
        self.point[0], self.point[1] = x, y
        self._clamp()
        return True

    def jump(self, index: int) -> bool:
        """Go to teaching face ``index`` (0-based), if there is one."""
        if not 0 <= index < len(self.teaching.labels):
            return False
        self.point = [float(v) for v in self.teaching.points[index]]
        return True

    def nudge(self, dx: float, dy: float) -> None:
        self.point[0] += dx
        self.point[1] += dy
        self._clamp()

    def wheel(self, clicks: float) -> None:
        if self.dims == 3:
            self.point[2] += clicks * WHEEL_STEP
            self._clamp()

    def neutral(self) -> None:
        self.point = [0.0] * self.dims

    def key(self, name: str) -> bool:
        """Handle a key by pyglet name ('_1'.., 'LEFT', 'SPACE', ...); return if it was ours."""
        digits = name[1:] if name.startswith("_") else name[4:] if name.startswith("NUM_") else ""
        if digits.isdigit():
            digit = int(digits)
            if digit == 0:
                self.neutral()
                return True
            return self.jump(digit - 1)
        moves = {"LEFT": (-NUDGE, 0.0), "RIGHT": (NUDGE, 0.0), "UP": (0.0, NUDGE),
                 "DOWN": (0.0, -NUDGE)}
        if name in moves:
            self.nudge(*moves[name])
            return True
        if name == "SPACE":
            self.neutral()
            return True
        return False


class MapWindow:
    """The pyglet window around a MapState; ``sender`` (optional) gets every change."""

    def __init__(self, window: Any, state: MapState, model: EmotionModel,
                 sender: Any = None, status: Any = None) -> None:
        import pyglet

        from ..face.renderer import FaceRenderer

        self.pyglet, self.window, self.state, self.model = pyglet, window, state, model
        self.sender, self.status = sender, status
        self.renderer = FaceRenderer(capacity=1)
        self.renderer.background = BACKGROUND[:3]
        self.batch = pyglet.graphics.Batch()
        self._static: list[Any] = []
        self._build_static()
        self.pointer = pyglet.shapes.Circle(0, 0, 9, color=(255, 255, 255), batch=self.batch)
        self.pointer_core = pyglet.shapes.Circle(0, 0, 5, color=(235, 80, 60), batch=self.batch)
        self.status_label = pyglet.text.Label("", font_size=11, x=MAP_X, y=14,
                                              color=(210, 210, 220, 255), batch=self.batch)
        self.z_marker = None
        if state.dims == 3:
            x = MAP_X + MAP_SIZE + 14
            self._static.append(pyglet.shapes.Rectangle(x - 2, MAP_Y, 4, MAP_SIZE,
                                                         color=(90, 95, 110), batch=self.batch))
            self.z_marker = pyglet.shapes.Rectangle(x - 8, MAP_Y, 16, 6, color=(235, 80, 60),
                                                    batch=self.batch)
        self.sent = 0
        self.push()
        window.push_handlers(self)
        window.emolink_view = self   # pyglet holds handlers weakly: the window keeps us alive

    def _build_static(self) -> None:
        pg, b = self.pyglet, self.batch
        x0, y0, s = MAP_X, MAP_Y, MAP_SIZE
        self._static.append(pg.shapes.Rectangle(x0, y0, s, s, color=(32, 35, 44), batch=b))
        for i in range(9):                                   # a faint grid every 0.25
            t = i / 8 * s
            shade = (120, 125, 140) if i == 4 else (52, 56, 68)
            self._static.append(pg.shapes.Line(x0 + t, y0, x0 + t, y0 + s, color=shade, batch=b))
            self._static.append(pg.shapes.Line(x0, y0 + t, x0 + s, y0 + t, color=shade, batch=b))
        ts = self.state.teaching
        for i, (label, p) in enumerate(zip(ts.labels, ts.points, strict=True)):
            px, py = self.state.to_pixel(float(p[0]), float(p[1]))
            px = min(max(px, x0 + 40), x0 + s - 40)
            py = min(max(py, y0 + 12), y0 + s - 12)
            text = f"{i + 1} {label}" if i < 9 else label
            if ts.dims == 3:
                text += f" (z {p[2]:+.1f})"
            self._static.append(pg.text.Label(text, font_size=11, x=px, y=py,
                                              anchor_x="center", anchor_y="center",
                                              color=(250, 220, 120, 255), batch=b))
        names = ts.axes
        if tuple(names[:2]) != ("x", "y") or ts.dims == 3:
            self._static.append(pg.text.Label(
                f"x: {names[0]}   y: {names[1]}" + (f"   wheel: {names[2]}" if ts.dims == 3
                                                     else ""),
                font_size=10, x=x0, y=y0 + s + 8, color=(170, 170, 185, 255), batch=b))
        self._static.append(pg.text.Label(
            "click/drag: point   1-9: faces   arrows: nudge   0/space: neutral",
            font_size=9, x=WIDTH - 12, y=14, anchor_x="right", color=(150, 150, 165, 255),
            batch=b))

    def push(self) -> None:
        """The state changed: move the pointer and hand the point to the sender."""
        px, py = self.state.to_pixel(self.state.point[0], self.state.point[1])
        self.pointer.x = self.pointer_core.x = px
        self.pointer.y = self.pointer_core.y = py
        if self.z_marker is not None:
            self.z_marker.y = MAP_Y + (self.state.point[2] + 1) / 2 * MAP_SIZE - 3
        if self.sender is not None:
            self.sender.set_point(*self.state.point)
        self.sent += 1

    def preview_params(self) -> Any:
        return self.model(np.array([self.state.point], dtype=np.float32))

    # -- pyglet events ---------------------------------------------------------------------------

    def on_mouse_press(self, x: int, y: int, button: int, modifiers: int) -> None:
        if self.state.set_from_pixel(x, y):
            self.push()

    def on_mouse_drag(self, x: int, y: int, dx: int, dy: int, buttons: int,
                      modifiers: int) -> None:
        if self.state.set_from_pixel(x, y):
            self.push()

    def on_mouse_scroll(self, x: int, y: int, scroll_x: float, scroll_y: float) -> None:
        if self.state.dims == 3:
            self.state.wheel(scroll_y)
            self.push()

    def on_key_press(self, symbol: int, modifiers: int) -> bool:
        from pyglet.window import key

        if symbol == key.ESCAPE:
            self.window.close()
            return True
        if self.state.key(key.symbol_string(symbol)):
            self.push()
            return True
        return False

    def on_draw(self) -> None:
        from ..face.geometry import face_geometry, instance_data
        from ..face.renderer import clear

        clear(BACKGROUND)
        layout = np.array([[FACE_X, FACE_Y, FACE_R]], dtype=np.float32)
        recs = instance_data(face_geometry(self.preview_params()), layout, 1.0)
        w, h = self.window.get_framebuffer_size()
        self.renderer.draw(recs, (w, h))
        coords = ", ".join(f"{v:+.2f}" for v in self.state.point)
        self.status_label.text = f"({coords})   " + (self.status() if self.status else "")
        self.batch.draw()


def sender_status(sender: Any) -> Any:
    """A status-line function for a Sender: connection, id and how many watch."""
    def status() -> str:
        if not sender.connected.is_set():
            return "connecting..."
        return f"connected as #{sender.participant_id}  |  {sender.watchers} watching"
    return status


def run_map(url: str, room: str, name: str, teaching: TeachingSet, model: EmotionModel,
            token: str | None = None) -> None:
    """Open the map window and send through a Sender until the window closes."""
    from ..aio import LoopThread
    from ..face.capture import use_pyglet
    from .client import Sender

    pyglet = use_pyglet(headless=False)
    loop = LoopThread()
    sender = Sender(url, room, name, token=token)
    loop.call(sender.start)
    window = pyglet.window.Window(WIDTH, HEIGHT, caption=f"emolink map - {name} in {room}")
    MapWindow(window, MapState(teaching), model, sender, sender_status(sender))
    pyglet.clock.schedule_interval(lambda dt: None, 1 / 30)
    try:
        pyglet.app.run()
    finally:
        loop.submit(sender.close(), 5.0)
        loop.stop()
