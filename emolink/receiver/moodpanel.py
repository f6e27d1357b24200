"""The mood overview: the class at a glance, drawn into a rectangle of a pyglet window.

The map (``raster.map_image``: density shading, a dot per participant, stale ones hollow,
alerting regions tinted), a label per region with its count, the room's mean point drawn as a
face by the shared face renderer (none while nobody is active), a sparkline of the mean, and a
status line for alerts; the title says the room in words (``emolink.mood.words``) or "no one
has joined yet" for an empty room, every text in the class's language (``emolink.i18n``; the
regions in the teaching sets' words). All numbers come from a ``MoodTracker`` fed table
copies; GL objects are made once and re-filled. Call from the window's thread only.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..face.geometry import face_geometry, instance_data
from ..i18n import translator
from ..model import EmotionModel
from ..mood.raster import PANEL, map_image, region_map, sparkline_image
from ..mood.stats import MoodSummary
from ..mood.tracker import MoodTracker
from ..mood.words import alert_words, spread_of, title_words, word

TITLE_PX = 68                # three lines: the counts and the room in words wrap
SPARK_PX = 56
STATUS_PX = 22
PAD_PX = 10
UPDATE_S = 0.1               # recompute the statistics at most 10 times a second
LABEL_PULL = 0.62            # region labels sit this far from the centre toward their face


class MoodOverview:
    """``draw(points, stale, rect, window_size)`` each frame; ``summary`` holds the latest."""

    def __init__(self, tracker: MoodTracker | None = None, lang: str | None = None) -> None:
        import pyglet

        from ..face.renderer import FaceRenderer
        from .labels import script_label, ui_font

        self.pyglet = pyglet
        self.t = translator(lang)           # the class's language (--lang, else the locale)
        self.tracker = tracker or MoodTracker()
        self.renderer = FaceRenderer(capacity=1)
        self.renderer.background = tuple(c / 255 for c in PANEL)   # type: ignore[assignment]
        self.batch = pyglet.graphics.Batch()
        self.panel = pyglet.shapes.Rectangle(0, 0, 1, 1, color=PANEL, batch=None)
        colour = (225, 225, 232, 255)
        font = ui_font()                    # every script's glyphs (receiver.labels)
        self.title = script_label(font, 11, colour, anchor_y="top", multiline=True, width=400,
                                  batch=self.batch)
        self.status = script_label(font, 10, (255, 120, 120, 255), anchor_y="bottom",
                                   batch=self.batch)
        self.region_labels = [script_label(font, 10, colour, anchor_x="center",
                                           anchor_y="center", batch=self.batch)
                              for _ in self.tracker.regions.labels]
        self.summary: MoodSummary | None = None
        self._map_tex: Any = None
        self._spark_tex: Any = None
        self._size = (0, 0)
        self._regions_px: NDArray[np.intp] | None = None
        self._last = float("-inf")
        self._images_due = True            # the summary changed since the images were made
        self._shown_key: tuple[Any, ...] = ()
        self.map_rect = (0, 0, 0)          # x, y (bottom-left, window px), side
        # Pixels kept free under the title for the window's own lines (a region's members,
        # listed by the viewer in a large room): the map shrinks by as much.
        self.listing_px = 0

    def _textures(self, side: int, spark_w: int) -> None:
        if self._size != (side, spark_w):
            self._size = (side, spark_w)
            tex = self.pyglet.image.Texture
            self._map_tex = tex.create(side, side)
            self._spark_tex = tex.create(spark_w, SPARK_PX)
            self._regions_px = region_map(self.tracker.regions, side)
            self._last = float("-inf")

    def _upload(self, texture: Any, rgba: NDArray[np.uint8]) -> None:
        h, w = rgba.shape[:2]
        data = self.pyglet.image.ImageData(w, h, "RGBA", rgba.tobytes(), pitch=-w * 4)
        texture.blit_into(data, 0, 0, 0)

    def tick(self, points: NDArray[np.floating], stale: NDArray[np.bool_],
             now: float | None = None) -> bool:
        """Feed the tracker (at most every ``UPDATE_S``) whether or not anything is drawn, so
        an alert's hold runs out in a still room too; True when what the panel shows changed
        (counts, alerts, the mean), so the window should draw."""
        now = time.monotonic() if now is None else now
        if self.summary is not None and now - self._last < UPDATE_S:
            return False
        self._last = now
        s = self.tracker.update(points, stale, now)
        self.summary = s
        key = (tuple(s.counts), s.n_active, s.n_stale, s.alerts,
               tuple(np.round(s.mean, 2)), points.tobytes(), stale.tobytes())
        changed = key != self._shown_key
        self._shown_key = key
        self._images_due = self._images_due or changed
        return changed

    def spread(self, points: NDArray[np.floating], stale: NDArray[np.bool_],
               s: MoodSummary) -> float:
        """The room's spread: the table's points', or a large room's SUMMARY's (its standard
        deviation per axis: ``lecture.SummaryTracker.hub``)."""
        hub = getattr(self.tracker, "hub", None)
        if hub is not None:
            sd = np.frombuffer(hub.spread, np.uint8)[:2] / 254.0
            return float(np.hypot(*sd)) if s.n_active and len(sd) == 2 else 0.0
        return spread_of(points, stale, s.mean)

    def draw(self, points: NDArray[np.floating], stale: NDArray[np.bool_],
             rect: tuple[int, int, int, int], window_size: tuple[int, int],
             model: EmotionModel | None = None, now: float | None = None) -> MoodSummary:
        """Draw into ``rect`` (x, y, w, h; window px, y up) of a window of ``window_size``."""
        x, y, w, h = rect
        side = max(32, min(w - 2 * PAD_PX, h - TITLE_PX - SPARK_PX - STATUS_PX - 3 * PAD_PX
                           - self.listing_px))
        spark_w = max(16, w - 2 * PAD_PX - SPARK_PX - PAD_PX)
        if self._size != (side, spark_w):
            self._images_due = True
        self._textures(side, spark_w)
        self.tick(points, stale, now)
        fresh = self._images_due
        if fresh:
            self._images_due = False
            s = self.summary
            assert s is not None
            hl = tuple(self.tracker.regions.index(a) for a in s.alerts)
            self._upload(self._map_tex, map_image(side, points, stale, s.density,
                                                  self._regions_px, hl))
            times, means = self.tracker.history.values()
            self._upload(self._spark_tex, sparkline_image(
                spark_w, SPARK_PX, times, means, self.tracker.history.capacity
                * self.tracker.history.sample_s))
        assert self.summary is not None
        s = self.summary
        self.panel.x, self.panel.y, self.panel.width, self.panel.height = x, y, w, h
        self.panel.draw()
        mx = x + (w - side) // 2
        my = y + STATUS_PX + SPARK_PX + 2 * PAD_PX
        self.map_rect = (mx, my, side)
        self._map_tex.blit(mx, my)
        self._spark_tex.blit(x + 2 * PAD_PX + SPARK_PX, y + STATUS_PX + PAD_PX)
        if fresh:
            from .labels import set_text

            t = self.t
            self.title.width = max(16, w - 2 * PAD_PX)
            set_text(self.title, title_words(s, self.spread(points, stale, s), t))
            bad = (255, 120, 120, 255) if s.alerts else (150, 200, 150, 255)
            self.status.emolink_style = (*self.status.emolink_style[:2], bad)
            set_text(self.status, alert_words(self.tracker, t) or t("mood.no_alerts"))
            for label, name, count, share in zip(self.region_labels, s.labels, s.counts,
                                                 s.shares, strict=True):
                set_text(label, f"{word(name, t)} {t.number(int(count))} ({t.percent(share)})")
        for label, centre in zip(self.region_labels, self.tracker.regions.centres, strict=True):
            label.x = float(mx + (1 + LABEL_PULL * centre[0]) * side / 2)
            label.y = float(my + (1 + LABEL_PULL * centre[1]) * side / 2)
        self.title.x, self.title.y = x + PAD_PX, y + h - 4
        self.status.x, self.status.y = x + PAD_PX, y + 4
        self.batch.draw()
        if model is not None and s.n_active:    # the room's mean point, as a face
            params = model(s.mean[None, : model.dims].astype(np.float32))
            r = SPARK_PX / 2
            layout = np.array([[x + PAD_PX + r, y + STATUS_PX + PAD_PX + r, r]], np.float32)
            self.renderer.draw(instance_data(face_geometry(params), layout, 1.0), window_size)
        return s


# -- the viewer's hooks: a panel over the grid window, and a snapshot beside the grid ----------

PANEL_W = 460                # the overview's width in the viewer, px


def default_rules(tracker_regions: tuple[str, ...]) -> list[Any]:
    """``alerts.default_rule``: sadness at twice chance for 60 s, where the map has it."""
    from ..mood.alerts import default_rule

    rule = default_rule(tracker_regions)
    return [rule] if rule is not None else []


def make_overview(rules: list[Any] | None = None, dims: int = 2,
                  lang: str | None = None) -> MoodOverview:
    """An overview for a room of ``dims`` axes, with ``rules`` (default: ``default_rules``),
    in ``lang`` (else the locale's)."""
    from ..mood.regions import Regions

    regions = Regions.builtin("paper" if dims == 2 else "ekman3d")
    return MoodOverview(MoodTracker(regions, default_rules(regions.labels) if rules is None
                                    else rules), lang)


def panel_rect(width: int, height: int) -> tuple[int, int, int, int]:
    """The overview's rectangle at the right of a ``width`` x ``height`` window."""
    pw = min(PANEL_W, width // 2)
    return (width - pw, 0, pw, height)


def draw_panel(overview: MoodOverview, receiver: Any, width: int, height: int) -> None:
    """Draw ``receiver``'s room (a ``Receiver``) as the overview panel over a window."""
    _, _, points, stale, _ = receiver.copy_state()
    overview.draw(points, stale, panel_rect(width, height), (width, height), receiver.model)


def snapshot_beside(overview: MoodOverview, receiver: Any, grid: NDArray[np.uint8],
                    rows: tuple[Any, Any] | None = None) -> NDArray[np.uint8]:
    """The grid image ``(H, W, 4)`` with the overview drawn beside it: ``(H, W + PANEL_W, 4)``.
    ``rows``: the overview's (points, stale), else the receiver's table (a large room's
    viewer passes none and the SUMMARY in its tracker: ``LectureLink.overview_rows``).

    Draws into the current (offscreen) context, which must be at least PANEL_W x H pixels.
    """
    from ..face.renderer import clear, read_pixels

    h, w = grid.shape[:2]
    pw = min(PANEL_W, w)
    if rows is None:
        _, _, points, stale, _ = receiver.copy_state()
    else:
        points, stale = rows
    clear()
    overview.draw(points, stale, (0, 0, pw, h), (w, h), receiver.model)
    return np.concatenate([grid, read_pixels(w, h)[:, :pw]], axis=1)


def overview_picture(points: NDArray[np.float32], stale: NDArray[np.bool_], width: int,
                     height: int, rules: list[Any] | None = None, frames: int = 3,
                     lang: str | None = None) -> tuple[NDArray[np.uint8], tuple[int, int, int]]:
    """The overview of ``points`` alone, ``(height, width, 4)``, drawn ``frames`` times a
    second apart (its sparkline and alert rules see time pass) in a hidden window of its own;
    and where its map was drawn (``MoodOverview.map_rect``)."""
    from ..face.capture import offscreen_window

    window = offscreen_window(width, height)    # first: it sets pyglet up headless
    try:
        from ..face.renderer import clear, read_pixels

        overview = MoodOverview(MoodTracker(rules=rules or []), lang)
        clear()
        for k in range(frames):
            overview.draw(points, stale, (0, 0, width, height), (width, height),
                          EmotionModel.builtin(), now=k * 1.0)
        return read_pixels(width, height), overview.map_rect
    finally:
        window.close()
