"""The grid viewer: every participant of a room as a face, in a window or offscreen.

The network runs in a background thread with its own event loop (``NetworkThread``); the window's
thread takes a locked copy of the participant table each frame and does all pyglet work itself.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..aio import LoopThread
from ..face.geometry import face_geometry, grid_layout, instance_data
from ..model import EmotionModel
from .client import Receiver
from .smoothing import Smoother

STALE_BRIGHTNESS = 0.4          # stale faces, and every face while we are disconnected
STATUS_PX = 26                  # status line height
MIN_LABEL_RADIUS_PX = 14        # below this head radius, names are not drawn
FRAME_HZ = 60.0


class NetworkThread:
    """A Receiver on its own event loop in a daemon thread."""

    def __init__(self, url: str, room: str, name: str = "viewer",
                 token: str | None = None, ssl: Any = None) -> None:
        self.receiver = Receiver(url, room, name=name, token=token, ssl=ssl)
        self.loop: LoopThread | None = None

    def start(self) -> NetworkThread:
        self.loop = LoopThread()
        self.loop.call(self.receiver.start)
        return self

    def stop(self) -> None:
        if self.loop is not None:
            try:
                self.loop.submit(self.receiver.close(), 5.0)
            finally:
                self.loop.stop()

    @property
    def connected(self) -> bool:
        return bool(self.receiver.connected.is_set())


class GridView:
    """Draws a room's faces into the current GL context; call ``frame(dt, w, h)`` per frame."""

    def __init__(self, source: Callable[[], tuple[Any, ...]], model: Callable[[], EmotionModel],
                 status: Callable[[], str]) -> None:
        import pyglet

        from ..face.renderer import FaceRenderer

        self.pyglet = pyglet
        self.source, self.model, self.status = source, model, status
        self.renderer = FaceRenderer()
        self.smoother = Smoother(model().dims)
        self.batch = pyglet.graphics.Batch()
        self.labels: list[Any] = []
        self.status_label = pyglet.text.Label("", font_size=11, x=8, y=0, anchor_y="top",
                                              color=(220, 220, 230, 255), batch=self.batch)
        self._key: tuple[int, int, int, int] | None = None
        self.layout = np.zeros((0, 3), dtype=np.float32)
        self.records = np.zeros((0, 16), dtype=np.float32)
        self.faces_drawn = 0
        self._label_stale = np.zeros(0, dtype=bool)

    def _relayout(self, names: list[str], width: int, height: int) -> None:
        n = len(names)
        label_px = 18.0 if n and grid_layout(n, width, height, 0, STATUS_PX)[0, 2] \
            > MIN_LABEL_RADIUS_PX else 0.0
        self.layout = grid_layout(n, width, height, label_px, STATUS_PX)
        self.records = np.zeros((n, 16), dtype=np.float32)
        for label in self.labels:
            label.delete()
        self.labels = []
        if label_px:
            size = float(np.clip(self.layout[0, 2] * 0.22, 8, 14))
            for name, (x, y, r) in zip(names, self.layout, strict=True):
                self.labels.append(self.pyglet.text.Label(
                    name, font_size=size, x=float(x), y=float(y - r - 4), anchor_x="center",
                    anchor_y="top", color=(230, 230, 235, 255), batch=self.batch))

    def frame(self, dt: float, width: int, height: int, connected: bool = True) -> None:
        from ..face.renderer import clear

        ids, names, points, stale, version = self.source()
        ids = np.asarray(ids, dtype=np.int32)
        order = np.argsort(ids, kind="stable")        # join order: faces keep their place
        ids, points, stale = ids[order], points[order], stale[order]
        names = [names[i] for i in order]
        key = (version, width, height, len(ids))
        if key != self._key:
            self._key = key
            self._relayout(names, width, height)
            self._label_stale = np.zeros(len(ids), dtype=bool)   # new labels start opaque
        if self.labels:
            # Touch a label only when its stale mark flips: each pyglet attribute set costs.
            for i in np.flatnonzero(stale != self._label_stale):
                self.labels[i].opacity = 110 if stale[i] else 255
            self._label_stale = stale.copy()
        shown = self.smoother.update(ids, points, dt)
        clear()
        if len(ids):
            params = self.model()(shown)
            dim = np.where(stale | (not connected), STALE_BRIGHTNESS, 1.0).astype(np.float32)
            recs = instance_data(face_geometry(params), self.layout, dim, out=self.records)
            self.renderer.draw(recs, (width, height))
        self.faces_drawn = len(ids)
        self.status_label.text = self.status()
        self.status_label.y = height - 6
        self.batch.draw()


class RateMeter:
    """Counts per second over the last second, from a monotonically growing counter."""

    def __init__(self) -> None:
        self.t0, self.c0, self.rate = time.monotonic(), 0, 0.0

    def __call__(self, count: int) -> float:
        now = time.monotonic()
        if now - self.t0 >= 1.0:
            self.rate = (count - self.c0) / (now - self.t0)
            self.t0, self.c0 = now, count
        return self.rate


def _status_fn(net: NetworkThread, room: str) -> Callable[[], str]:
    meter = RateMeter()

    def status() -> str:
        r = net.receiver
        state = "connected" if net.connected else "connecting..."
        return (f"{room}  |  {state}  |  {len(r.table)} participants  |  "
                f"{meter(r.table.updates):.0f} updates/s  |  {r.watchers} watching")
    return status


def run_headless(url: str, room: str, seconds: float, snapshot: str | None,
                 size: tuple[int, int] = (1280, 720), gif: str | None = None,
                 gif_fps: float = 8.0, token: str | None = None,
                 ssl: Any = None, mood: bool = False) -> dict[str, Any]:
    """Watch ``room`` offscreen for ``seconds``; write the last frame (and a GIF); report."""
    from ..face.capture import offscreen_window, save_png

    window = offscreen_window(*size)       # picks headless pyglet before the renderer loads
    from ..face.renderer import read_pixels

    net = NetworkThread(url, room, token=token, ssl=ssl).start()
    gif_frames: list[NDArray[np.uint8]] = []
    try:
        view = GridView(net.receiver.copy_state, lambda: net.receiver.model,
                        _status_fn(net, room))
        t0 = last = time.monotonic()
        next_gif = t0
        frames = 0
        while (now := time.monotonic()) - t0 < seconds:
            view.frame(now - last, *size, connected=net.connected)
            last = now
            frames += 1
            if gif and now >= next_gif:
                next_gif += 1.0 / gif_fps
                gif_frames.append(read_pixels(*size))
            time.sleep(max(0.0, 1.0 / FRAME_HZ - (time.monotonic() - now)))
        view.frame(1.0, *size, connected=net.connected)
        image = read_pixels(*size)
        if mood:                           # the mood overview beside the grid
            from ..mood.overview import make_overview, snapshot_beside
            image = snapshot_beside(make_overview(dims=net.receiver.model.dims), net.receiver,
                                    image)
        if snapshot:
            save_png(image, snapshot)
        if gif and gif_frames:
            save_gif(gif_frames, gif, gif_fps)
        return {"frames": frames, "faces": view.faces_drawn, "connected": net.connected,
                "participants": len(net.receiver.table), "image": image,
                "gif_frames": len(gif_frames)}
    finally:
        net.stop()
        window.close()


def save_gif(frames: list[NDArray[np.uint8]], path: str, fps: float, width: int = 480) -> None:
    """An animated GIF of RGBA frames, scaled to ``width`` pixels wide (Pillow)."""
    from PIL import Image

    images = []
    for f in frames:
        im = Image.fromarray(f, "RGBA").convert("RGB")
        im = im.resize((width, round(im.height * width / im.width)), Image.Resampling.LANCZOS)
        images.append(im.quantize(colors=64, method=Image.Quantize.MEDIANCUT))
    images[0].save(path, save_all=True, append_images=images[1:], loop=0,
                   duration=round(1000 / fps), optimize=True)


def open_grid_window(url: str, room: str, token: str | None = None,
                     ssl: Any = None, mood: bool = False) -> tuple[Any, NetworkThread]:
    """The interactive grid window (F fullscreen, S screenshot, M mood overview, Esc closes)
    and its network."""
    from ..face.capture import save_png, use_pyglet
    from ..mood.overview import draw_panel, make_overview

    pyglet = use_pyglet(headless=False)
    from pyglet.window import key

    from ..face.renderer import read_pixels

    window = pyglet.window.Window(1280, 720, caption=f"emolink - {room}", resizable=True)
    net = NetworkThread(url, room, token=token, ssl=ssl).start()
    view = GridView(net.receiver.copy_state, lambda: net.receiver.model, _status_fn(net, room))
    last = [time.monotonic()]
    overview = [make_overview(dims=net.receiver.model.dims) if mood else None]

    @window.event  # type: ignore[untyped-decorator]
    def on_draw() -> None:
        now = time.monotonic()
        w, h = window.get_framebuffer_size()
        view.frame(now - last[0], w, h, connected=net.connected)
        last[0] = now
        if overview[0] is not None:
            draw_panel(overview[0], net.receiver, w, h)

    @window.event  # type: ignore[untyped-decorator]
    def on_key_press(symbol: int, modifiers: int) -> bool:
        if symbol == key.ESCAPE:
            window.close()
            return True
        if symbol == key.F:
            window.set_fullscreen(not window.fullscreen)
        elif symbol == key.M:
            overview[0] = None if overview[0] else make_overview(dims=net.receiver.model.dims)
        elif symbol == key.S:
            w, h = window.get_framebuffer_size()
            path = time.strftime("emolink-%Y%m%d-%H%M%S.png")
            save_png(read_pixels(w, h), path)
            print(f"saved {path}", flush=True)
        return True

    window.emolink_view = view   # pyglet holds handlers weakly; keep the view alive
    return window, net


def run_window(url: str, room: str, token: str | None = None, ssl: Any = None,
               mood: bool = False) -> None:
    """Show the grid window until it is closed."""
    import pyglet

    window, net = open_grid_window(url, room, token, ssl, mood)
    pyglet.clock.schedule_interval(lambda dt: None, 1.0 / FRAME_HZ)   # redraw at 60 Hz
    try:
        pyglet.app.run()
    finally:
        net.stop()
