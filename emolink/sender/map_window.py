"""The emotion map window: point at an emotion, see your face, send the point.

``MapState`` is the pure part (the point, keys, pixel <-> map mapping) and is tested without a
window. ``MapWindow`` draws it with pyglet and hands points to a ``Sender`` running on a
``LoopThread``; ``Sender.set_point`` is a single attribute store, safe from the GUI thread.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..face.geometry import face_geometry, instance_data
from ..model import EmotionModel, TeachingSet
from ..receiver.labels import (
    STATUS_SEPARATOR,
    LineBox,
    connection_words,
    fit_status,
    script_label,
    set_text,
    ui_font,
)

NUDGE = 0.05                     # arrow keys move the point this far
WHEEL_STEP = 0.1                 # one wheel click moves the third axis this far
WIDTH, HEIGHT = 900, 560
MAP_X, MAP_Y, MAP_SIZE = 30, 40, 480       # the map square, pixels (y up)
FACE_X, FACE_Y, FACE_R = 705, 300, 150     # the preview face
THUMB_R = 15                     # teaching faces' thumbnails, head radius in pixels
BACKGROUND = (0.11, 0.12, 0.15, 1.0)
MAP_COLOUR = (32, 35, 44)
# Where teaching labels may go (x0, y0, x1, y1): left of the preview, between the status line
# at the bottom and the axis line at the top.
LABEL_BOUNDS = (4.0, 30.0, FACE_X - FACE_R - 6.0, MAP_Y + MAP_SIZE + 6.0)
FRAME_HZ = 60.0                  # most frames a second; a frame is drawn only on a change
# The class's lines (recorded, the link expiring, removed: receiver/notices.py) under the
# preview face, right of the map: (x, top y, width) in pixels.
NOTICE_BOX = (MAP_X + MAP_SIZE + 34.0, FACE_Y - FACE_R - 8.0, WIDTH - MAP_X - MAP_SIZE - 46.0)
NOTICE_COLOUR = (250, 200, 120, 255)

Rect = tuple[float, float, float, float]       # x0, y0, x1, y1 in pixels, y up


def overlap(a: Rect, b: Rect) -> float:
    """The area two rectangles share."""
    return max(0.0, min(a[2], b[2]) - max(a[0], b[0])) * max(0.0, min(a[3], b[3]) - max(a[1], b[1]))


def place_labels(anchors: list[tuple[float, float]], sizes: list[tuple[float, float]],
                 bounds: Rect, obstacles: list[Rect], gap: float = THUMB_R + 3.0) -> list[Rect]:
    """A rectangle for each label near its anchor: inside ``bounds``, clear of ``obstacles``
    and of the labels placed before it. Greedy over candidate spots around the anchor (below,
    above, right, left, then the diagonals and farther out); if none is clear, the spot with the
    least overlap. Pure: tested without a window."""
    placed: list[Rect] = []
    for (ax, ay), (w, h) in zip(anchors, sizes, strict=True):
        best: Rect | None = None
        best_cost = float("inf")
        for reach in (1.0, 1.8, 2.6):
            g = gap * reach
            spots = [(ax - w / 2, ay - g - h), (ax - w / 2, ay + g), (ax + g, ay - h / 2),
                     (ax - g - w, ay - h / 2), (ax + g * 0.7, ay - g * 0.7 - h),
                     (ax - g * 0.7 - w, ay - g * 0.7 - h), (ax + g * 0.7, ay + g * 0.7),
                     (ax - g * 0.7 - w, ay + g * 0.7)]
            for x, y in spots:
                x = min(max(x, bounds[0]), bounds[2] - w)       # slide inside the bounds
                y = min(max(y, bounds[1]), bounds[3] - h)
                rect = (x, y, x + w, y + h)
                cost = sum(overlap(rect, o) for o in (*obstacles, *placed))
                if cost < best_cost:
                    best, best_cost = rect, cost
            if best_cost == 0.0:
                break
        assert best is not None
        placed.append(best)
    return placed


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
                 sender: Any = None, status: Any = None, lang: str | None = None,
                 notices: Any = None) -> None:
        import pyglet

        from ..face.renderer import FaceRenderer
        from ..i18n import say_once, translator

        # The window's language: ``lang`` (--lang), else the locale (LANG); the faces' words
        # from the set's [labels], else its own names, said once.
        self.t = translator(lang)
        say_once(self.t.fallback_note(state.teaching.words, state.teaching.name))

        self.pyglet, self.window, self.state, self.model = pyglet, window, state, model
        self.sender, self.status, self.notices = sender, status, notices
        ts = state.teaching
        self.renderer = FaceRenderer(capacity=1 + len(ts.labels))
        self.renderer.background = BACKGROUND[:3]
        self.under = pyglet.graphics.Batch()
        self.batch = pyglet.graphics.Batch()
        self.font = ui_font()
        self._static: list[Any] = []
        self.z_bar: Rect | None = None
        if state.dims == 3:
            x = MAP_X + MAP_SIZE + 14
            self.z_bar = (x - 8.0, float(MAP_Y), x + 8.0, float(MAP_Y + MAP_SIZE))
        self.thumbs = self._thumb_layout()
        self.teach_labels: list[Any] = []
        self._build_static()
        self.pointer = pyglet.shapes.Circle(0, 0, 9, color=(255, 255, 255), batch=self.batch)
        self.pointer_core = pyglet.shapes.Circle(0, 0, 5, color=(235, 80, 60), batch=self.batch)
        self.status_label = script_label(self.font, 11, (210, 210, 220, 255), x=MAP_X, y=14,
                                         batch=self.batch)
        # The class's lines: recorded by whom, the link expiring, removed by the teacher.
        self.notice_box = LineBox(self.font, 11, NOTICE_COLOUR, self.batch, *NOTICE_BOX, 17.0,
                                  rtl=self.t.dir == "rtl")
        self.z_marker = None
        if self.z_bar is not None:
            x = MAP_X + MAP_SIZE + 14
            self._static.append(pyglet.shapes.Rectangle(x - 2, MAP_Y, 4, MAP_SIZE,
                                                         color=(90, 95, 110), batch=self.batch))
            self.z_marker = pyglet.shapes.Rectangle(x - 8, MAP_Y, 16, 6, color=(235, 80, 60),
                                                    batch=self.batch)
        # The teaching faces never change: their records are made once, the preview's per push.
        thumb_params = model(np.asarray(ts.points, dtype=np.float32))
        self.records = np.zeros((1 + len(ts.labels), 16), dtype=np.float32)
        self.records[1:] = instance_data(face_geometry(thumb_params), self.thumbs, 1.0)
        self.sent = 0
        self.draws = 0
        self.dirty = True
        self._status_text: str | None = None
        self.push()
        window.push_handlers(self)
        window.emolink_view = self   # pyglet holds handlers weakly: the window keeps us alive
        pyglet.clock.schedule_interval(self.update, 1.0 / FRAME_HZ)

    def _thumb_layout(self) -> Any:
        """``(F, 3)`` centres and radii of the teaching faces' thumbnails, inside the map."""
        lay = np.zeros((len(self.state.teaching.labels), 3), dtype=np.float32)
        for i, p in enumerate(self.state.teaching.points):
            px, py = self.state.to_pixel(float(p[0]), float(p[1]))
            lay[i] = (min(max(px, MAP_X + THUMB_R), MAP_X + MAP_SIZE - THUMB_R),
                      min(max(py, MAP_Y + THUMB_R), MAP_Y + MAP_SIZE - THUMB_R), THUMB_R)
        return lay

    def label_rects(self) -> list[Rect]:
        """Where each teaching label is drawn (pixels, y up): for checks and tests."""
        return [(lab.x, lab.y, lab.x + lab.content_width, lab.y + lab.content_height)
                for lab in self.teach_labels]

    def _build_static(self) -> None:
        pg, b = self.pyglet, self.batch
        x0, y0, s = MAP_X, MAP_Y, MAP_SIZE
        u = self.under            # the map's ground: under the thumbnails, not over them
        self._static.append(pg.shapes.Rectangle(x0, y0, s, s, color=MAP_COLOUR, batch=u))
        for i in range(9):                                   # a faint grid every 0.25
            t = i / 8 * s
            shade = (120, 125, 140) if i == 4 else (52, 56, 68)
            self._static.append(pg.shapes.Line(x0 + t, y0, x0 + t, y0 + s, color=shade, batch=u))
            self._static.append(pg.shapes.Line(x0, y0 + t, x0 + s, y0 + t, color=shade, batch=u))
        ts = self.state.teaching
        for i, (key, p) in enumerate(zip(ts.labels, ts.points, strict=True)):
            label = self.t.label(ts.words, key)
            text = f"{i + 1} {label}" if i < 9 else label
            if ts.dims == 3:
                text += f" z{p[2]:+.1f}"
            lab = script_label(self.font, 10, (250, 220, 120, 255), x=0, y=0, anchor_x="left",
                               anchor_y="bottom", batch=b)
            set_text(lab, text)
            self.teach_labels.append(lab)
        # Labels go around the thumbnails, clear of every thumbnail, the z bar and each other.
        obstacles: list[Rect] = [(x - r, y - r, x + r, y + r) for x, y, r in self.thumbs]
        if self.z_bar is not None:
            obstacles.append(self.z_bar)
        rects = place_labels([(float(x), float(y)) for x, y, _ in self.thumbs],
                             [(lab.content_width, lab.content_height)
                              for lab in self.teach_labels], LABEL_BOUNDS, obstacles)
        for lab, rect in zip(self.teach_labels, rects, strict=True):
            lab.x, lab.y = rect[0], rect[1]
        names = ts.axes
        if tuple(names[:2]) != ("x", "y") or ts.dims == 3:
            self._static.append(pg.text.Label(
                f"x: {names[0]}   y: {names[1]}" + (f"   wheel: {names[2]}" if ts.dims == 3
                                                     else ""),
                font_name=self.font, font_size=10, x=x0, y=y0 + s + 12,
                color=(170, 170, 185, 255), batch=b))
        # Top right, so that the status line at the bottom has the window's whole width.
        keys = script_label(self.font, 9, (150, 150, 165, 255), x=WIDTH - 12, y=HEIGHT - 22,
                            anchor_x="right", batch=b)
        set_text(keys, self.t("desk.map_keys"))
        self._static.append(keys)

    def push(self) -> None:
        """The state changed: move the pointer and hand the point to the sender."""
        if self.window.context is not None:
            self.window.switch_to()     # the pointer's GL objects belong to our context
        px, py = self.state.to_pixel(self.state.point[0], self.state.point[1])
        self.pointer.x = self.pointer_core.x = px
        self.pointer.y = self.pointer_core.y = py
        if self.z_marker is not None:
            self.z_marker.y = MAP_Y + (self.state.point[2] + 1) / 2 * MAP_SIZE - 3
        if self.sender is not None:
            self.sender.set_point(*self.state.point)
        self.sent += 1
        layout = np.array([[FACE_X, FACE_Y, FACE_R]], dtype=np.float32)
        self.records[:1] = instance_data(face_geometry(self.preview_params()), layout, 1.0)
        self._status_text = None            # the coordinates in it changed
        self.dirty = True

    @property
    def notice_text(self) -> str:
        """What the class's lines say now, one per line ("" for none): for checks and tests."""
        return str(self.notice_box.text)

    def showing_words(self) -> str:
        """The face nearest the point in the window's language ("悲しみ")."""
        return self.t.label(self.state.teaching.words, self.showing())

    def showing(self) -> str:
        """The teaching face nearest the point, its label ("happy"), as the web map says it."""
        ts = self.state.teaching
        at = np.asarray(ts.points, dtype=np.float64)
        p = np.asarray(self.state.point, dtype=np.float64)[: at.shape[1]]
        return str(ts.labels[int(np.argmin(((at[:, : len(p)] - p) ** 2).sum(axis=1)))])

    def preview_params(self) -> Any:
        return self.model(np.array([self.state.point], dtype=np.float32))

    def update(self, dt: float) -> bool:
        """Refresh the status line; draw the window if anything changed since it was drawn,
        and return whether it did."""
        if self.window.context is None:
            return False
        self.window.switch_to()         # the status label's GL objects belong to our context
        coords = ", ".join(f"{v:+.2f}" for v in self.state.point)
        # What matters first (a narrow window drops parts from the end): the face in words,
        # the connection (as whom), then the coordinates.
        parts = [self.t("map.showing", emotion=self.showing_words()),
                 *([self.status()] if self.status else []), f"({coords})"]
        text = STATUS_SEPARATOR.join(parts)
        if text != self._status_text:
            self._status_text = text
            fit_status(self.status_label, text, WIDTH - MAP_X - 12.0)
            self.dirty = True
        if self.notice_box.show(self.notices() if self.notices else []):
            self.dirty = True
        if not self.dirty:
            return False
        # Window.draw() by hand: outside app.run pyglet queues a dispatched on_draw.
        self.on_draw()
        self.window.flip()
        return True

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
            self.on_close()
            self.window.close()
            return True
        if self.state.key(key.symbol_string(symbol)):
            self.push()
            return True
        return False

    def on_expose(self) -> None:
        self.dirty = True

    def on_resize(self, width: int, height: int) -> None:
        self.dirty = True

    def on_close(self) -> None:
        self.pyglet.clock.unschedule(self.update)

    def on_draw(self) -> None:
        """Only draws: the records and labels were made when the state changed."""
        from ..face.renderer import clear

        clear(BACKGROUND)
        self.under.draw()
        size = self.window.get_framebuffer_size()
        # A face's sprite paints its corners in the renderer's background: the map's colour
        # for the thumbnails, the window's for the preview.
        self.renderer.background = (MAP_COLOUR[0] / 255, MAP_COLOUR[1] / 255, MAP_COLOUR[2] / 255)
        self.renderer.draw(self.records[1:], size)
        self.renderer.background = BACKGROUND[:3]
        self.renderer.draw(self.records[:1], size)
        self.batch.draw()
        self.dirty = False
        self.draws += 1


def sender_status(sender: Any, lang: str | None = None) -> Any:
    """A status-line function for a Sender, in ``lang`` (else the locale's): connection, name
    and how many watch; a refusal as one plain sentence with its advice (the pages' words)."""
    from ..i18n import refusal_key, translator

    t = translator(lang)

    def status() -> str:
        state = sender.state.value
        if state in ("refused", "closed") or (state == "backoff" and sender.reason):
            key = refusal_key(state, sender.reason or "")
            return f"{t('state.' + state)}: {t(key)}" if key else t("state." + state)
        if not sender.connected.is_set() or sender.stalled:
            return connection_words(sender) if t.lang == "en" else t(
                "state.stalled" if sender.stalled else "state.connecting")
        return STATUS_SEPARATOR.join((t("map.status_as", name=sender.name),
                                      t.n("map.watching", sender.watchers)))
    return status


def sender_notices(sender: Any, lang: str | None = None) -> Any:
    """The class's lines for a Sender's window, in ``lang``: recorded by whom, the link
    expiring, removed by the teacher (``receiver.notices.notice_lines``)."""
    from ..i18n import translator
    from ..receiver.notices import notice_lines

    t = translator(lang)
    return lambda: notice_lines(sender.board, sender.state.value, sender.reason, t)


def run_map(url: str, room: str, name: str, teaching: TeachingSet, model: EmotionModel,
            token: str | None = None, lang: str | None = None) -> None:
    """Open the map window and send through a Sender until the window closes."""
    from ..aio import LoopThread
    from ..face.capture import use_pyglet
    from ..receiver.signals import exit_on_signals
    from .client import Sender

    pyglet = use_pyglet(headless=False)
    with exit_on_signals():             # SIGINT and SIGTERM close it, in the background too
        loop = LoopThread()
        sender = Sender(url, room, name, token=token)
        loop.call(sender.start)
        window = pyglet.window.Window(WIDTH, HEIGHT, caption=f"emolink map - {name} in {room}")
        MapWindow(window, MapState(teaching), model, sender, sender_status(sender, lang), lang,
                  sender_notices(sender, lang))
        try:
            pyglet.app.run(None)        # the window draws itself when something changed
            if window.context is not None:
                window.dispatch_event("on_close")
                window.close()
        finally:
            loop.submit(sender.close(), 5.0)
            loop.stop()
