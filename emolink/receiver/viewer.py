"""The grid viewer: every participant of a room as a face, in a window or offscreen.

The network runs in a background thread with its own event loop (``NetworkThread``); the window's
thread takes a locked copy of the participant table each frame and does all pyglet work itself.
A large room is paged (``lecture.py``, ``pager.py``): the window shows a page of the seat order,
subscribes to it and a page either side, and PageUp/PageDown/Home/End or the wheel move it; the
overview then draws from the hub's SUMMARY.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..aio import LoopThread
from ..face.geometry import face_geometry, grid_layout, instance_data
from ..model import EmotionModel
from .client import Receiver
from .labels import (
    STATUS_SEPARATOR,
    LineBox,
    connection_words,
    fit_status,
    fit_text,
    script_label,
    ui_font,
)
from .lecture import LectureLink, lecture_overview, region_at
from .pager import PAGE_RADIUS_PX, page_layout, page_shape
from .signals import exit_on_signals as exit_on_signals  # (demo.py imports it here)
from .smoothing import Smoother

log = logging.getLogger("emolink.viewer")

STALE_BRIGHTNESS = 0.4          # stale faces, and every face while we are disconnected
STATUS_PX = 26                  # status line height
NOTICE_LINE_PX = 18             # a line of the class's notices, under the status line
NOTICE_COLOUR = (250, 200, 120, 255)
MIN_LABEL_RADIUS_PX = 14        # below this head radius, names are not drawn
# A frame of 30 faces at 1280x720 costs ~4 ms of CPU in software GL, so while faces glide the
# frame rate is what the viewer costs: at the hub's own tick rate (20 Hz, every frame that
# arrives is drawn) and a glide that ends at 1% of the map's range (a snap of under 1 degree of
# mouth angle), 3 movers a second in 30 cost 8% of a core; 30 Hz cost 10.6%, 60 Hz and 0.2%
# cost 27% (scripts/bench, "Viewer CPU").
FRAME_HZ = 20.0                 # most frames a second, while something moves
SETTLE_EPS = 0.02               # a glide this close to its point has arrived (a quantum is 0.008)
EMPTY_TEXT = "no one has joined yet"   # in the middle of a connected, empty room's grid


class NetworkThread:
    """A Receiver on its own event loop in a daemon thread."""

    def __init__(self, url: str, room: str, name: str = "viewer",
                 token: str | None = None, ssl: Any = None) -> None:
        self.lecture = LectureLink()
        self.receiver = Receiver(url, room, name=name, token=token, ssl=ssl,
                                 on_frame=self.lecture.on_frame,
                                 on_summary=self.lecture.on_summary,
                                 on_members=self.lecture.on_members,
                                 on_entered=self.lecture.on_entered)
        self.lecture.receiver = self.receiver
        self.loop: LoopThread | None = None

    def start(self) -> NetworkThread:
        self.loop = LoopThread()
        self.lecture.loop = self.loop.loop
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
    """A room's faces in the current GL context, in two steps, after pyglet's own pattern:

    ``update(dt, w, h, connected)`` reads the room, advances the smoothing and prepares the
    per-face records; it returns whether anything visible changed (a frame arrived, a face is
    still gliding, a stale mark or the connection flipped, the status text or the size changed).
    ``draw()`` only draws what ``update`` prepared. A connected room with nobody in it shows
    ``EMPTY_TEXT`` in the middle (``empty_label``). A window calls ``draw`` only when ``update``
    says so, so a still room costs almost nothing; ``frame()`` does both, for offscreen use.
    """

    def __init__(self, source: Callable[[], tuple[Any, ...]], model: Callable[[], EmotionModel],
                 status: Callable[[], str], lecture: LectureLink | None = None,
                 lang: str | None = None,
                 notices: Callable[[], list[str]] | None = None) -> None:
        import pyglet

        from ..face.renderer import FaceRenderer
        from ..i18n import translator

        self.pyglet = pyglet
        self.source, self.model, self.status = source, model, status
        self.lecture = lecture
        self.notices = notices
        t = translator(lang)
        self.empty_text = t("grid.empty")     # EMPTY_TEXT in the window's language
        self._page_key: tuple[Any, ...] = ()
        self.renderer = FaceRenderer()
        self.smoother = Smoother(model().dims)
        self.batch = pyglet.graphics.Batch()
        self.font = ui_font()
        self.labels: list[Any] = []
        self.status_label = script_label(self.font, 11, (220, 220, 230, 255), x=8, y=0,
                                         anchor_y="top", batch=self.batch)
        # The class's lines (recorded, the link expiring, removed, a host's notice) under the
        # status line; the grid starts below them (``top``).
        self.notice_box = LineBox(self.font, 11, NOTICE_COLOUR, self.batch, 8.0, 0.0, 100.0,
                                  NOTICE_LINE_PX, rtl=t.dir == "rtl")
        self.top = STATUS_PX
        self.empty_label = pyglet.text.Label("", font_name=self.font, font_size=16,
                                             anchor_x="center", anchor_y="center",
                                             color=(200, 202, 212, 255), batch=self.batch)
        self._empty_key: tuple[str, int, int] | None = None
        self._seating: tuple[list[int], list[str], int, int] | None = None
        self._order = np.zeros(0, dtype=np.intp)
        self.layout = np.zeros((0, 3), dtype=np.float32)
        self.records = np.zeros((0, 16), dtype=np.float32)
        self.size = (0, 0)
        self._grid_w = 0                  # the grid's width: the window's less ``right``
        self.faces_drawn = 0
        self.draws = 0                    # frames drawn: the measure of what a still room costs
        self.dirty = True
        self._label_stale = np.zeros(0, dtype=bool)
        self._connected: bool | None = None
        self._status_text: str | None = None

    def invalidate(self) -> None:
        """Draw again at the next chance (the window was exposed or resized)."""
        self.dirty = True

    def seat_of(self, name: str) -> tuple[float, float] | None:
        """Where ``name``'s face sits (centre, pixels), or None: for checks and tests."""
        names = self._seating[1] if self._seating else []
        if name not in names:
            return None
        # layout is in seat order; names in the table's order: seat k holds row _order[k].
        seats = np.flatnonzero(self._order == names.index(name))
        if not len(seats):                # in the table, not on the page
            return None
        x, y, _ = self.layout[int(seats[0])]
        return float(x), float(y)

    def _seat(self, ids: list[int], names: list[str], width: int, height: int) -> None:
        """Seats by name, then id: the grid reads alphabetically, and a restarted hub (new
        ids, new join order) gives everyone the seat they had."""
        pager = self.lecture.pager if self.lecture is not None else None
        self._seating = (ids, names, width, height)
        if pager is not None and pager.paged:     # a large room: the page's seats
            label_px = 18.0
            cols, rows = page_shape(width, height - self.top, PAGE_RADIUS_PX, label_px)
            pager.set_size(cols * rows, cols)
            order, slots = pager.page(ids, names)
            cells = page_layout(cols, rows, width, height, label_px, self.top)
            self.layout = cells[np.asarray(slots, dtype=np.intp)]
            self.cell_layout = cells
        else:
            order = pager.page(ids, names)[0] if pager is not None else sorted(
                range(len(ids)), key=lambda i: (names[i].casefold(), names[i], ids[i]))
            n = len(order)
            label_px = 18.0 if n and grid_layout(n, width, height, 0, self.top)[0, 2] \
                > MIN_LABEL_RADIUS_PX else 0.0
            self.layout = self.cell_layout = grid_layout(n, width, height, label_px,
                                                                  self.top)
        self._order = np.array(order, dtype=np.intp)
        self._page_key = self._page()
        if self.lecture is not None:
            self.lecture.seated()
        seated = [names[i] for i in order]
        n = len(seated)
        self.records = np.zeros((n, 16), dtype=np.float32)
        for label in self.labels:
            label.delete()
        self.labels = []
        self._label_stale = np.zeros(n, dtype=bool)   # new labels start opaque
        if not label_px:
            return
        cols = int(np.count_nonzero(self.cell_layout[:, 1] == self.cell_layout[0, 1]))
        cell_w = width / max(cols, 1) - 6.0
        size = float(np.clip(self.cell_layout[0, 2] * 0.22, 8, 14))
        for name, (x, y, r) in zip(seated, self.layout, strict=True):
            label = script_label(self.font, size, (230, 230, 235, 255), x=float(x),
                                 y=float(y - r - 4), anchor_x="center", anchor_y="top",
                                 batch=self.batch)
            fit_text(label, name, cell_w)
            self.labels.append(label)

    def update(self, dt: float, width: int, height: int, connected: bool = True,
               right: int = 0) -> bool:
        """Advance by ``dt`` seconds; return whether the window needs drawing. ``right``
        pixels at the window's right are kept free (the mood overview's panel): the grid, its
        status line and the empty room's words re-flow into the rest."""
        ids, names, points, stale, _ = self.source()
        grid_w = max(1, width - right)
        if self.notice_box.show(self.notices() if self.notices else [], top=height - STATUS_PX,
                                width=grid_w - 16.0):
            self.top = STATUS_PX + round(self.notice_box.height)
            self.dirty = True
        if self.lecture is not None and self.lecture.update(time.monotonic(), len(ids)):
            self._seating = None
        if self._seating is None or (ids, names, grid_w, height) != self._seating or \
                self._page() != self._page_key:
            self._seat(ids, names, grid_w, height)
            self.dirty = True
        order = self._order
        seated_ids = np.asarray(ids, dtype=np.int32)[order]
        points, stale = np.asarray(points)[order], np.asarray(stale)[order]
        if self.labels and (stale != self._label_stale).any():
            # Touch a label only when its stale mark flips: each pyglet attribute set costs.
            for i in np.flatnonzero(stale != self._label_stale):
                self.labels[i].opacity = 110 if stale[i] else 255
            self.dirty = True
        self._label_stale = stale.copy()
        if connected != self._connected:
            self._connected = connected
            self.dirty = True
        before = self.smoother.shown.copy() if len(self.smoother.shown) == len(ids) else None
        shown = self.smoother.update(seated_ids, points, dt)
        if self.smoother.settle(SETTLE_EPS):
            self.dirty |= before is None or not np.array_equal(before, shown)
        else:
            self.dirty = True                  # still gliding toward a new point
        text = self.status()
        if text != self._status_text or (width, height, grid_w) != (*self.size, self._grid_w):
            self._status_text, self.size, self._grid_w = text, (width, height), grid_w
            fit_status(self.status_label, text, grid_w - 16.0)
            self.status_label.y = height - 6
            self.dirty = True
        # An empty room says so (only while connected: otherwise the status line says why).
        empty = (self.empty_text if not len(seated_ids) and connected else "", grid_w, height)
        if empty != self._empty_key:
            self._empty_key = empty
            fit_text(self.empty_label, empty[0], grid_w - 16.0)
            self.empty_label.x, self.empty_label.y = grid_w / 2, (height - self.top) / 2
            self.dirty = True
        if self.dirty and len(seated_ids):
            params = self.model()(shown)
            dim = np.where(stale | (not connected), STALE_BRIGHTNESS, 1.0).astype(np.float32)
            instance_data(face_geometry(params), self.layout, dim, out=self.records)
        self.faces_drawn = len(seated_ids)
        return self.dirty

    def _page(self) -> tuple[Any, ...]:
        """What the seating depends on besides the table: the page and the window held."""
        p = self.lecture.pager if self.lecture is not None else None
        return (self.top, *((p.paged, p.offset, p.size, p.held) if p is not None else ()))

    def move_page(self, key: str, rows: int = 0) -> bool:
        """A page key or the wheel: the page moves (and is subscribed to); whether it did."""
        moved = self.lecture is not None and self.lecture.move(key, rows, time.monotonic())
        if moved:
            self.dirty = True
        return moved

    def draw(self) -> None:
        """Draw what the last ``update`` prepared; nothing else."""
        from ..face.renderer import clear

        clear()
        if self.faces_drawn:
            self.renderer.draw(self.records[:self.faces_drawn], self.size)
        self.batch.draw()
        self.dirty = False
        self.draws += 1

    def frame(self, dt: float, width: int, height: int, connected: bool = True) -> None:
        """``update`` and ``draw`` whatever changed: offscreen capture wants every frame."""
        self.update(dt, width, height, connected)
        self.draw()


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


def _status_fn(net: NetworkThread, room: str, lang: str | None = None) -> Callable[[], str]:
    """The grid's status line in ``lang`` (else the locale's): the room, the connection, how
    many take part, updates a second, how many watch."""
    from ..i18n import refusal_key, translator

    meter = RateMeter()
    t = translator(lang)

    def status() -> str:
        r = net.receiver
        if net.connected:
            state = t("state.joined")
        elif t.lang == "en":           # the hub's own words, as before
            state = connection_words(r)
        else:                          # a refusal as the pages' plain sentence
            key = refusal_key(r.state.value, r.reason or "")
            state = t("state." + r.state.value) + (f": {t(key)}" if key else "")
        people = net.lecture.words(t.lang) or t.n("report.people", len(r.table))
        return STATUS_SEPARATOR.join((room, state, people,
                                      t("grid.updates", n=f"{meter(r.table.updates):.0f}"),
                                      t.n("map.watching", r.watchers)))
    return status


def _notices_fn(net: NetworkThread, lang: str | None = None) -> Callable[[], list[str]]:
    """The class's lines of the grid window, in ``lang`` (``notices.notice_lines``)."""
    from ..i18n import translator
    from .notices import notice_lines

    t = translator(lang)
    r = net.receiver
    return lambda: notice_lines(r.board, r.state.value, r.reason, t)


def run_headless(url: str, room: str, seconds: float, snapshot: str | None,
                 size: tuple[int, int] = (1280, 720), gif: str | None = None,
                 gif_fps: float = 8.0, token: str | None = None,
                 ssl: Any = None, mood: bool = False,
                 lang: str | None = None) -> dict[str, Any]:
    """Watch ``room`` offscreen for ``seconds``; write the last frame (and a GIF); report."""
    from ..face.capture import offscreen_window, save_png

    window = offscreen_window(*size)       # picks headless pyglet before the renderer loads
    from ..face.renderer import read_pixels

    net = NetworkThread(url, room, token=token, ssl=ssl).start()
    gif_frames: list[NDArray[np.uint8]] = []
    try:
        view = GridView(net.receiver.copy_state, lambda: net.receiver.model,
                        _status_fn(net, room, lang), net.lecture, lang, _notices_fn(net, lang))
        t0 = last = time.monotonic()
        next_gif = t0
        frames = 0
        while (now := time.monotonic()) - t0 < seconds:
            if view.update(now - last, *size, connected=net.connected):
                view.draw()
                frames += 1
            last = now
            if gif and now >= next_gif:
                next_gif += 1.0 / gif_fps
                gif_frames.append(read_pixels(*size))
            time.sleep(max(0.0, 1.0 / FRAME_HZ - (time.monotonic() - now)))
        view.frame(1.0, *size, connected=net.connected)
        image = read_pixels(*size)
        if mood:                           # the mood overview beside the grid
            from .moodpanel import snapshot_beside
            shown = lecture_overview(net.receiver.model.dims, net.lecture.entries, lang=lang)
            rows = net.lecture.overview_rows(shown.tracker, net.receiver)   # a large room: none
            image = snapshot_beside(shown, net.receiver, image, rows)
            result_mood = shown.summary
        if snapshot:
            save_png(image, snapshot)
        if gif and gif_frames:
            save_gif(gif_frames, gif, gif_fps)
        return {"frames": frames, "faces": view.faces_drawn, "connected": net.connected,
                "mood": result_mood if mood else None,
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
                     ssl: Any = None, mood: bool = False,
                     lang: str | None = None) -> tuple[Any, NetworkThread]:
    """The interactive grid window (F fullscreen, S screenshot, M mood overview, Esc closes;
    a large room: PageUp, PageDown, Home, End and the wheel page it, and a click on a region of
    the overview lists its members from the hub, N and P their next and previous page) and its
    network. The class's lines (recorded, the link expiring, removed) sit under the status line.

    ``update`` runs on pyglet's clock at up to ``FRAME_HZ`` and draws the window only when it
    reports a change; run the app with ``pyglet.app.run(None)`` so pyglet adds no redraws.
    """
    from ..face.capture import save_png, use_pyglet
    from .moodpanel import TITLE_PX, panel_rect

    pyglet = use_pyglet(headless=False)
    from pyglet.window import key

    from ..face.renderer import read_pixels

    window = pyglet.window.Window(1280, 720, caption=f"emolink - {room}", resizable=True)
    net = NetworkThread(url, room, token=token, ssl=ssl).start()
    view = GridView(net.receiver.copy_state, lambda: net.receiver.model,
                    _status_fn(net, room, lang), net.lecture, lang, _notices_fn(net, lang))
    lecture = net.lecture
    overview = [lecture_overview(net.receiver.model.dims, lecture.entries, lang=lang) if mood
                else None]
    # A large room's overview lists the members of a region clicked on (MEMBERS): here, under
    # the overview's title (``listing_px`` keeps the room free).
    members_batch = pyglet.graphics.Batch()
    members_box = LineBox(view.font, 10, (225, 225, 232, 255), members_batch, 0.0, 0.0, 100.0,
                          15.0)

    def overview_rows() -> tuple[Any, Any]:
        """The overview's points: the table's, or none in a large room (its SUMMARY instead)."""
        assert overview[0] is not None
        return lecture.overview_rows(overview[0].tracker, net.receiver)

    def members_changed(w: int, h: int) -> bool:
        shown = overview[0]
        if shown is None:
            return False
        px, _, pw, ph = panel_rect(w, h)
        words = lecture.members_words(lang) if lecture.pager.paged else ""
        top = ph - TITLE_PX - 2.0                # under the overview's (two-line) title
        if not members_box.show([words] if words else [], px + 10.0, top, pw - 20.0):
            return False
        shown.listing_px = round(members_box.height) + (6 if words else 0)
        return True

    def update(dt: float) -> None:
        if window.context is None:      # closed
            return
        # Labels made in update get their GL objects in the current context: make it ours
        # (the demo has a second window).
        window.switch_to()
        w, h = window.get_framebuffer_size()
        right = panel_rect(w, h)[2] if overview[0] is not None else 0
        changed = view.update(dt, w, h, connected=net.connected, right=right)
        if overview[0] is not None:
            # The tracker runs on the clock, not on draws: a still room draws nothing, yet
            # its alert's hold must still run out and show.
            changed = overview[0].tick(*overview_rows()) or changed
            changed = members_changed(w, h) or changed
        if changed:
            window.draw(dt)             # switch_to, on_draw, flip

    @window.event  # type: ignore[untyped-decorator]
    def on_draw() -> None:
        view.draw()
        if overview[0] is not None:
            w, h = window.get_framebuffer_size()
            overview[0].draw(*overview_rows(), panel_rect(w, h), (w, h), net.receiver.model)
            members_batch.draw()

    @window.event  # type: ignore[untyped-decorator]
    def on_resize(width: int, height: int) -> None:
        view.invalidate()

    @window.event  # type: ignore[untyped-decorator]
    def on_expose() -> None:
        view.invalidate()

    def close() -> None:
        if window.context is None:
            return
        pyglet.clock.unschedule(update)
        log.info("drew %d frames in %.1f s", view.draws, time.monotonic() - started)
        window.close()

    @window.event  # type: ignore[untyped-decorator]
    def on_close() -> bool:
        close()
        return True

    @window.event  # type: ignore[untyped-decorator]
    def on_key_press(symbol: int, modifiers: int) -> bool:
        if symbol == key.ESCAPE:
            close()
            return True
        if symbol == key.F:
            window.set_fullscreen(not window.fullscreen)
        elif symbol == key.M:
            overview[0] = None if overview[0] else lecture_overview(net.receiver.model.dims,
                                                                    lecture.entries, lang=lang)
            members_box.show([])
            view.invalidate()
        elif symbol in (key.N, key.P) and overview[0] is not None:
            lecture.members_page(1 if symbol == key.N else -1)
        elif symbol in page_keys:
            view.move_page(page_keys[symbol])
        elif symbol == key.S:
            w, h = window.get_framebuffer_size()
            path = time.strftime("emolink-%Y%m%d-%H%M%S.png")
            save_png(read_pixels(w, h), path)
            print(f"saved {path}", flush=True)
        return True

    page_keys = {key.PAGEUP: "PageUp", key.PAGEDOWN: "PageDown", key.HOME: "Home",
                 key.END: "End"}

    @window.event  # type: ignore[untyped-decorator]
    def on_mouse_press(x: int, y: int, button: int, modifiers: int) -> None:
        shown = overview[0]
        if shown is not None and lecture.pager.paged:   # a region's members, from the hub
            label = region_at(shown, x, y)
            if label is not None:
                lecture.choose(None if label == lecture.chosen else label)
                log.info("members of %s asked", label)

    @window.event  # type: ignore[untyped-decorator]
    def on_mouse_scroll(x: int, y: int, scroll_x: float, scroll_y: float) -> None:
        view.move_page("", -round(scroll_y))        # a notch a row: down is negative

    started = time.monotonic()
    pyglet.clock.schedule_interval(update, 1.0 / FRAME_HZ)
    window.emolink_view = view   # pyglet holds handlers weakly; keep the view alive
    return window, net


def run_window(url: str, room: str, token: str | None = None, ssl: Any = None,
               mood: bool = False, lang: str | None = None) -> None:
    """Show the grid window until it is closed, or SIGINT or SIGTERM."""
    import pyglet

    with exit_on_signals():             # from before the window shows: no signal is lost
        window, net = open_grid_window(url, room, token, ssl, mood, lang)
        try:
            pyglet.app.run(None)        # no redraw timer: the window draws when it changed
            if window.context is not None:   # stopped by a signal: close as its X button does
                window.dispatch_event("on_close")
        finally:
            net.stop()
